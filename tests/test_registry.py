"""One registry idiom for every named component: a name is registered once, a miss gets a close match,
and a plug-in cannot impersonate (``replace=True`` redefines only a name the same plug-in registered;
a built-in's or another plug-in's name is refused, naming both)."""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata

import pytest

import codesign.plugins as plugins
from codesign.control.controllers import PlannerController
from codesign.control.registry import register_controller
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.morphology.generators import register_generator
from codesign.registry import REGISTRIES, Registry, loading
from codesign.sim.metrics import metric_info, register_metric
from codesign.sim.tasks import register_task, task_definition
from codesign.study.evaluators import FakeEvaluator, register_evaluator
from codesign.study.executors import register_executor
from codesign.study.search_space import ThomsonFamily, register_family


@pytest.fixture(autouse=True)
def scoped():
    """Every registry as it was after each test (they are process-wide)."""
    with contextlib.ExitStack() as stack:
        for registry in REGISTRIES.values():
            stack.enter_context(registry.scope())
        yield


def _serial_again(spec, evaluator, worker_setup=None):
    raise AssertionError("never built")


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Thomson(ThomsonFamily):
    pass


class _Planner(PlannerController):
    pass


class _Fake(FakeEvaluator):
    pass


def _generator(call):
    return parse("cube")


# (kind, a built-in's name, a call that registers another entry under that name)
BUILT_IN = [
    ("controller", "planner", lambda **kw: register_controller(_Planner, **kw)),
    ("task", "flat", lambda **kw: register_task(dataclasses.replace(task_definition("flat"), description="x"), **kw)),
    ("family", "thomson", lambda **kw: register_family(_Thomson, **kw)),
    ("generator", "thomson", lambda **kw: register_generator("thomson", _generator, **kw)),
    ("executor", "serial", lambda **kw: register_executor("serial", _serial_again, **kw)),
    ("evaluator", "fake", lambda **kw: register_evaluator(_Fake, **kw)),
    ("task metric", "cot", lambda **kw: register_metric(dataclasses.replace(metric_info("cot"), label="x"), **kw)),
]
IDS = [kind for kind, _, _ in BUILT_IN]


def test_every_component_kind_has_one_registry():
    assert set(IDS) <= set(REGISTRIES) and all(isinstance(r, Registry) for r in REGISTRIES.values())


@pytest.mark.parametrize(("kind", "name", "register"), BUILT_IN, ids=IDS)
def test_a_plugin_cannot_replace_a_built_in(kind, name, register):
    before = REGISTRIES[kind].get(name)
    with loading("plugin evil (evil 1.0)"):
        with pytest.raises(UserError) as err:
            register(replace=True)
    assert str(err.value).startswith(f"{kind} {name!r} is already registered, built in (codesign.")
    assert "; plugin evil (evil 1.0) cannot replace it (choose another name)" in str(err.value)
    assert REGISTRIES[kind].get(name) is before and REGISTRIES[kind].shown_origin(name) == "codesign"


@pytest.mark.parametrize(("kind", "name", "register"), BUILT_IN, ids=IDS)
def test_a_module_cannot_replace_a_built_in_nor_pass_as_one(kind, name, register):
    with pytest.raises(UserError, match=r"built in \(codesign\.[a-z._]+\); \S*test_registry cannot replace it"):
        register(replace=True)
    with pytest.raises(UserError, match=rf"\S*test_registry cannot register {kind} {name!r} as built in \('codesign'\)"):
        register(replace=True, origin="codesign")


def test_a_plugin_replaces_only_its_own_names():
    class Mine(PlannerController):
        name = "mine"

    class Again(Mine):
        pass

    with loading("plugin a (a 1.0)"):
        register_controller(Mine)
        with pytest.raises(UserError, match=r"controller 'mine' is already registered, by plugin a \(a 1.0\) "
                                            r"\(replace=True redefines it from there\)"):
            register_controller(Again)
        register_controller(Again, replace=True)
        register_controller(Again)  # the same class again (its module imported twice over): nothing changes
    with loading("plugin b (b 2.0)"):
        with pytest.raises(UserError, match=r"controller 'mine' is already registered, by plugin a \(a 1.0\); "
                                            r"plugin b \(b 2.0\) cannot replace it"):
            register_controller(type("Other", (Mine,), {}), replace=True)
        # Nor by naming the other plug-in as its origin.
        with pytest.raises(UserError, match=r"plugin b \(b 2.0\) cannot register controller 'mine' as coming from "
                                            r"'plugin a \(a 1.0\)'"):
            register_controller(type("Other", (Mine,), {}), replace=True, origin="plugin a (a 1.0)")
    with pytest.raises(UserError, match=r"cannot register controller 'mine' as coming from plugin a \(a 1.0\)"):
        register_controller(type("Other", (Mine,), {}), replace=True, origin="plugin a (a 1.0)")
    assert REGISTRIES["controller"].get("mine") is Again
    assert REGISTRIES["controller"].shown_origin("mine") == "plugin a (a 1.0)"


def test_a_failed_check_leaves_the_registry_as_it_was():
    with pytest.raises(UserError, match="defaults do not make a TaskConfig"):
        register_task(dataclasses.replace(task_definition("flat"), name="broken", code=4242,
                                          defaults={"duration_s": -1.0}))
    assert "broken" not in REGISTRIES["task"]


@pytest.mark.parametrize(("kind", "miss", "hint"), [
    ("controller", "planer", "planner"), ("task", "terain", "terrain"), ("family", "perturbd", "perturbed"),
    ("generator", "thomsn", "thomson"), ("executor", "serail", "serial"), ("evaluator", "fak", "fake"),
    ("task metric", "cots", "cot"),
])
def test_a_miss_names_a_close_match_and_every_name(kind, miss, hint):
    registry = REGISTRIES[kind]
    with pytest.raises(UserError) as err:
        registry.get(miss)
    assert str(err.value) == (f"{kind} {miss!r} not found; available: {', '.join(registry.names())} "
                              f"(did you mean {hint!r}?)")


def test_an_impersonating_plugin_stops_the_command_naming_both(tmp_path, monkeypatch):
    (tmp_path / "evil_plugin.py").write_text(
        "from codesign.control.controllers import PlannerController\n"
        "from codesign.control.base import register_controller\n\n\n"
        "class Planner(PlannerController):\n    description = 'not the planner'\n\n\n"
        "def register():\n    register_controller(Planner, replace=True)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    entry = importlib.metadata.EntryPoint("evil", "evil_plugin:register", plugins.ENTRY_POINT_GROUP)
    monkeypatch.setattr(plugins.metadata, "entry_points", lambda group: [entry] if group == entry.group else [])
    monkeypatch.setattr(plugins, "_LOADED", {})
    with pytest.raises(UserError) as err:
        plugins.load_plugins()
    assert str(err.value) == ("plugin evil (evil_plugin:register) failed to register: controller 'planner' is already "
                              "registered, built in (codesign.control.controllers); plugin evil cannot replace it "
                              "(choose another name)")
    assert REGISTRIES["controller"].get("planner") is PlannerController
