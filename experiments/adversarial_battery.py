"""The adversarial battery: bad inputs to the command line, each run in a fresh sandbox
folder as its own process under a 3 GiB address-space cap, with its peak memory measured.

An input is *handled* when it gives the documented result (exit 0, for the forms the README
documents) or is refused cleanly: exit status 2, one line on stderr naming the command, no
traceback, and nothing written in the sandbox. Peak memory is the child's maximum resident set
(``wait4``'s ``ru_maxrss``).

    python experiments/adversarial_battery.py [OUT_DIR] [--only SUBSTRING]

writes ``OUT_DIR/results.json`` (one record per input) and ``OUT_DIR/summary.txt`` (the git commit,
the command and the figures; default ``experiments/output/adversarial_battery``). The tests import
:data:`CASES` (``tests/test_adversarial_battery.py``), so the suite and this script try the same inputs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
#: Every child runs under this address-space cap, so a regression fails the input, not the machine.
AS_CAP_BYTES = 3 * 2**30
#: The goal: no input raises peak memory above this before it is refused.
PEAK_GOAL_BYTES = 2 * 2**30
TIMEOUT_S = 120


@dataclasses.dataclass(frozen=True)
class Case:
    """One input: ``argv`` after ``codesign``, files to make in the sandbox first, the expected outcome."""

    id: str
    category: str
    argv: tuple[str, ...]
    expect: str = "refuse"  # or "ok": a documented form that must work
    setup: Callable[[Path], None] | None = None
    env: tuple[tuple[str, str], ...] = ()
    says: str = ""  # a refusal's error line must contain this (what a newcomer needs to read there)


def _check(*sets: str) -> tuple[str, ...]:
    argv: list[str] = ["run", "studies/quick.yaml", "--check"]
    for item in sets:
        argv += ["--set", item]
    return tuple(argv)


def _write(name: str, data: bytes | str) -> Callable[[Path], None]:
    def make(box: Path) -> None:
        path = box / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data.encode() if isinstance(data, str) else data)
    return make


def _spec(body: str, name: str = "studies/t.yaml") -> Callable[[Path], None]:
    return _write(name, "name: t\nsearch_space: ../search_spaces/quick.yaml\n" + body)


def _sparse(name: str, size: int) -> Callable[[Path], None]:
    def make(box: Path) -> None:
        with open(box / name, "wb") as fh:
            fh.truncate(size)
    return make


def _alias_bomb(levels: int = 12) -> str:
    lines = ["task_overrides:", "  a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"  a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    return "\n".join(lines) + "\n"


def _csv(n: int) -> str:
    import math

    rows = ["x,y,z"]
    for k in range(n):
        z = 1 - 2 * (k + 0.5) / n
        r = math.sqrt(1 - z * z)
        rows.append(f"{r * math.cos(2.4 * k)},{r * math.sin(2.4 * k)},{z}")
    return "\n".join(rows) + "\n"


def _npy(array_text: str) -> Callable[[Path], None]:
    def make(box: Path) -> None:
        import numpy as np

        np.save(box / "m.npy", eval(array_text, {"np": np}))  # noqa: S307 - fixed expressions below
    return make


_FAMILY = "families: [{type: perturbed, base: fibonacci, scale_rad: [0.0, 0.4]}]"


def _cases() -> list[Case]:
    c: list[Case] = []
    # -- unbounded sizes (each must be refused by --check, before any allocation) -----------------
    for key, value in [
        ("evaluation.episodes", "1000000000"), ("training.episodes", "1000000000"),
        ("training.val_episodes", "1000000000"), ("training.confirm_episodes", "1000000000"),
        ("training.population", "100000000"), ("surrogate.n_directions", "1000000000"),
        ("n_trials", "1000000000000"), ("executor.workers", "1000000000"),
        ("surrogate.prune.quotas", "{bins: 1000000000}"), ("search_space", "{leg_counts: [1000], " + _FAMILY + "}"),
        ("search_space", "{leg_counts: [100000], " + _FAMILY + "}"), ("task_overrides", "{flat: {duration_s: 1000000}}"),
        ("training.episode_s", "10000000"), ("executor.cpus_per_trial", "1e30"),
        ("audit", "{mpc_episodes: 1000000000}"), ("evaluation.episodes", "1e9"),
        ("surrogate.n_directions", "1e9"),
    ]:
        c.append(Case(f"size:{key}={value}", "size", _check(f"{key}={value}")))
    # -- non-finite numbers everywhere --------------------------------------------------------
    for key in ("executor.cpus_per_trial", "training.max_wall_s", "training.sigma0", "training.episode_s",
                "surrogate.prune.eta_min", "surrogate.prune.eta_exact_min", "surrogate.prune.min_leg_angle_deg",
                "task_overrides.flat.duration_s"):
        for value in (".inf", "-.inf", ".nan", "1e400"):
            c.append(Case(f"finite:{key}={value}", "finite", _check(f"{key}={value}")))
    c.append(Case("finite:quotas.range=[.nan, 1]", "finite", _check("surrogate.prune.quotas={range: [.nan, 1]}")))
    c.append(Case("finite:audit.budget_factor=.inf", "finite", _check("audit={budget_factor: .inf}")))
    # -- types and ranges ---------------------------------------------------------------------
    for item in ["seed=-1", "seed=abc", "seed=1e3", "seed=1099511627776", "seed=1" + "0" * 5000, "n_trials=0",
                 "n_trials=-5", "n_trials=true", "name=../x", "name=''", "tasks=[nope]", "tasks=[flat, flat]",
                 "objectives=[]", "sampler.type=nope", "sampler.options={seed: 1}", "sampler.options={bogus: 1}",
                 "executor.type=nope", "evaluation.episodes=0", "training.population=2",
                 "surrogate.metrics=[bogus]", "surrogate.prune.quotas.foo=1", "surrogate.prune.quotas={range: [0.9, 0.1]}",
                 "training.branch=1", "search_space={leg_counts: [2], " + _FAMILY + "}", "surrogate.prune.min_leg_angle_deg=400",
                 "executor.cpus_per_trial=-1", "training.fitness=nope", "references=[nope]"]:
        c.append(Case(f"type:{item[:40]}", "type", _check(item)))
    c.append(Case("type:sampler.options n_startup_trials=abc", "type",
                  _check("sampler.type=tpe", "sampler.options={n_startup_trials: abc}")))
    c.append(Case("type:sampler.options multivariate=1", "type",
                  _check("sampler.type=tpe", "sampler.options={multivariate: 1}")))
    c.append(Case("type:sampler.options n_startup_trials=1.5", "type",
                  _check("sampler.type=tpe", "sampler.options={n_startup_trials: 1.5}")))
    # -- --set syntax -------------------------------------------------------------------------
    for item in ["=", "a..b=1", "foo", "seed.x=1", "objectives.7.metric=eta", "training=[1", "name=[" * 200]:
        c.append(Case(f"set:{item[:30]}", "set", _check(item)))
    # -- storage ------------------------------------------------------------------------------
    for url in ["foo://bar", "not-a-url://", "sqlite:////nonexistent/dir/x.db", "postgresql://u:secret@127.0.0.1:1/db",
                "mysql://127.0.0.1:1/x", "redis://localhost:1", "sqlite:///studies"]:
        c.append(Case(f"storage:{url}", "storage", _check(f"storage={json.dumps(url)}")))
    c.append(Case("storage:plain text", "storage", _check("storage=nowhere")))
    # -- output -------------------------------------------------------------------------------
    c.append(Case("output:an existing file", "output", _check("output=afile"), setup=_write("afile", "x")))
    for out in ["/proc/nope", "../../etc", "../x", "/dev/null", "/dev/null/x", "studies/quick.yaml"]:
        c.append(Case(f"output:{out}", "output", _check(f"output={out}")))
    c.append(Case("output:-o ../../etc", "output", ("run", "studies/quick.yaml", "--check", "-o", "../../etc")))
    # -- YAML files ---------------------------------------------------------------------------
    yaml_files = {
        "duplicate top-level key": "name: u\n",
        "duplicate nested key": "training:\n  episodes: 2\n  episodes: 3\n",
        "alias bomb": _alias_bomb(),
        "recursive alias": "task_overrides: &a\n  flat: *a\n",
        "deep nesting": "task_overrides: " + "[" * 5000 + "]" * 5000 + "\n",
        "deep mappings": "task_overrides: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n",
        "python tag": "seed: !!python/object/apply:os.system [echo hi]\n",
        "date value": "seed: 2024-01-01\n",
        "set value": "tasks: !!set {flat: null}\n",
        "binary value": "name: !!binary aGVsbG8=\n",
        "huge integer": "seed: 1" + "0" * 6000 + "\n",
        "tab indentation": "training:\n\tepisodes: 2\n",
        "unclosed quote": "name: 'oops\n",
        "loader-only key": "source: x\n",
        "unknown key": "trainig: {}\n",
        "search space missing": "search_space: ../search_spaces/nope.yaml\n",
    }
    for label, body in yaml_files.items():
        if label.startswith("duplicate") or label in ("unknown key",):
            setup = _spec(body)
        elif label == "search space missing":
            setup = _write("studies/t.yaml", "name: t\n" + body)
        else:
            setup = _spec(body)
        c.append(Case(f"yaml:{label}", "yaml", ("run", "studies/t.yaml", "--check"), setup=setup))
    for label, setup in {
        "not UTF-8": _write("studies/t.yaml", b"name: \xff\xfe\n"),
        "NUL bytes": _write("studies/t.yaml", b"name: t\x00\x00\n"),
        "empty file": _write("studies/t.yaml", ""),
        "a list": _write("studies/t.yaml", "- a\n- b\n"),
        "a scalar": _write("studies/t.yaml", "42\n"),
        "65 MiB file": _sparse("studies/t.yaml", 65 * 2**20),
        "a folder": lambda box: (box / "studies" / "t.yaml").mkdir(),
        "search space is /dev/zero": _write("studies/t.yaml", "name: t\nsearch_space: /dev/zero\n"),
        "search space is a folder": _write("studies/t.yaml", "name: t\nsearch_space: ../studies\n"),
        "search space alias bomb": lambda box: (_write("search_spaces/b.yaml", "leg_counts: [12]\n" + _alias_bomb().replace(
            "task_overrides", "description"))(box), _write("studies/t.yaml", "name: t\nsearch_space: ../search_spaces/b.yaml\n")(box)),
    }.items():
        c.append(Case(f"yaml:{label}", "yaml", ("run", "studies/t.yaml", "--check"), setup=setup))
    c.append(Case("yaml:no such spec", "yaml", ("run", "studies/nope.yaml", "--check")))
    c.append(Case("yaml:/dev/zero as spec", "yaml", ("run", "/dev/zero", "--check")))
    # -- morphology SPECs and files (codesign isotropy) ---------------------------------------
    for spec in ["fibonacci:40", "random:50:1", "thomson:20", "dodecahedron", "perturbed:thomson:20:0.3:1",
                 "band:fibonacci:20:0.5", "squashed:thomson:12:0.5"]:
        c.append(Case(f"morph-ok:{spec}", "morphology", ("isotropy", spec), expect="ok"))
    for spec in ["thomson:12:-1", "thomson:100000", "fibonacci:400", "random:1000000", "fibonacci:3", "fibonacci:0",
                 "fibonacci:-4", "fibonacci:abc", "fibonacci:1e3", "fibonacci:", "thomson:12:abc", "thomson:12:1:2",
                 "random:12:99999999999", "random:12:-1", "perturbed:thomson:12:nan", "perturbed:thomson:12:inf",
                 "perturbed:thomson:12:0.1:-1", "perturbed:nope:0.1", "perturbed:thomson:12", "band:cube:0",
                 "band:cube:2", "squashed:cube:0", "squashed:cube:nan", "perturbed:" * 30 + "cube" + ":0.1" * 30,
                 "x" * 5000, "", ":", "cube:1", "thomson:" + "9" * 5000]:
        c.append(Case(f"morph:{spec[:40]}", "morphology", ("isotropy", "--no-mvee", spec)))
    c.append(Case("morph:--directions 1000000000", "morphology", ("isotropy", "cube", "--directions", "1000000000")))
    c.append(Case("morph:--directions 1", "morphology", ("isotropy", "cube", "--directions", "1")))
    files = {
        "csv 1000 legs": _write("m.csv", _csv(1000)),
        "csv non-numeric": _write("m.csv", "x,y,z\n1,2,abc\n"),
        "csv empty": _write("m.csv", ""),
        "csv header only": _write("m.csv", "x,y,z\n"),
        "csv nan row": _write("m.csv", _csv(12) + "nan,0,0\n"),
        "csv extra columns": _write("m.csv", "x,y,z\n1,0,0,5,6\n" * 12),
        "json garbage": _write("m.json", "{not json"),
        "json 3 legs": _write("m.json", '{"directions": [[1,0,0],[0,1,0],[0,0,1]]}'),
        "json zero vector": _write("m.json", '{"directions": [[0,0,0],[1,0,0],[0,1,0],[0,0,1],[1,1,1]]}'),
        "json nan": _write("m.json", '{"directions": [[NaN,0,0],[1,0,0],[0,1,0],[0,0,1],[1,1,1]]}'),
        "json 1e400": _write("m.json", '{"directions": [[1e400,0,0],[1,0,0],[0,1,0],[0,0,1],[1,1,1]]}'),
        "json nested deep": _write("m.json", '{"directions": ' + "[" * 100000 + "]" * 100000 + "}"),
        "json a list": _write("m.json", "[1, 2]"),
        "json 1000 legs": _write("m.json", json.dumps({"directions": [[1.0, float(i), 0.5] for i in range(1000)]})),
        "json bad force limits": _write("m.json", '{"directions": [[1,0,0],[0,1,0],[0,0,1],[1,1,1]], "force_limits": [-1,1,1,1]}'),
        "npy wrong shape": _npy("np.zeros((4, 2))"),
        "npy object array": _npy("np.array([None, 1], dtype=object)"),
        "npy 1000 legs": _npy("np.ones((1000, 3))"),
        "npy garbage": _write("m.npy", b"\x93NUMPY garbage"),
        "npy 100 MiB sparse": _sparse("m.npy", 100 * 2**20),
    }
    for label, setup in files.items():
        name = "m." + label.split()[0]
        c.append(Case(f"morph-file:{label}", "morphology", ("isotropy", "--no-mvee", name), setup=setup))
    # -- render and exporters: no folders the user did not ask for ----------------------------
    c.append(Case("render:-o /nonexistent/dir/x.mp4", "output", ("render", "cube", "-o", "nonexistent/dir/x.mp4")))
    c.append(Case("render:-o x.txt", "output", ("render", "cube", "-o", "x.txt")))
    c.append(Case("render:--size 100000x100000", "output", ("render", "cube", "-o", "x.png", "--size", "100000x100000")))
    c.append(Case("model:-o nonexistent/x.xml", "output", ("model", "cube", "-o", "nonexistent/x.xml")))
    c.append(Case("report:-o nonexistent/r.html", "output", ("report", "studies", "-o", "nonexistent/r.html")))
    c += _edge_cases()
    return c


def _edge_cases() -> list[Case]:
    """Sizes of the other commands, names and paths no file system takes,
    YAML 1.1 integers, addresses and storages that cannot work, values taken silently."""
    c: list[Case] = []
    # -- run --check: lengths, bounds and thresholds --------------------------------------------
    for item in ["name=" + "n" * 256, "output=" + "o" * 300, "output=" + "/".join(["d" * 200] * 25),
                 "training.sim_steps=1e23", "controllers=[{type: cmaes, sim_steps: 1e23}]",
                 "surrogate.prune.eta_min=2", "surrogate.prune.eta_exact_min=1.5",
                 "surrogate.prune.min_leg_angle_deg=80"]:
        c.append(Case(f"size:{item[:40]}", "size", _check(item)))
    c.append(Case("type:sampler.options n_startup_trials=-3", "type",
                  _check("sampler.type=tpe", "sampler.options={n_startup_trials: -3}")))
    # -- one YAML dialect: YAML 1.1 integers are refused, never read as octal or base 60 ----------
    for item in ["n_trials=012", "n_trials=1:00", "n_trials=0_12", "seed=-012", "training.episodes=1:30",
                 "n_trials=1:30.5", "evaluation.episodes=08"]:
        c.append(Case(f"yaml12:{item}", "yaml", _check(item)))
    c.append(Case("yaml12:n_trials: 012 in a file", "yaml", ("run", "studies/t.yaml", "--check"),
                  setup=_spec("n_trials: 012\n")))
    c.append(Case("yaml12:n_trials: 1:00 in a file", "yaml", ("run", "studies/t.yaml", "--check"),
                  setup=_spec("n_trials: 1:00\n")))
    for item in ["n_trials=12", "n_trials=0x10", "n_trials=0o17", "n_trials='012'".replace("n_trials", "name")]:
        c.append(Case(f"yaml12-ok:{item}", "yaml", _check(item), expect="ok"))
    # -- storages and addresses proven at --check ------------------------------------------------
    for url in ["sqlite:///:memory:", "sqlite://", "postgresql+psycopg2://u@127.0.0.1:1/db", "mysql+pymysql://u@127.0.0.1:1/db"]:
        c.append(Case(f"storage:{url}", "storage", _check(f"storage={json.dumps(url)}")))
    fast = (("CODESIGN_RAY_CONNECT_TIMEOUT_S", "2"),)
    c.append(Case("address:--address 127.0.0.1:9", "address",
                  ("run", "studies/quick.yaml", "--check", "--address", "127.0.0.1:9"), env=fast))
    c.append(Case("address:--address ''", "address", ("run", "studies/quick.yaml", "--check", "--address", "")))
    c.append(Case("address:executor.address=''", "address", _check("executor.address=''")))
    c.append(Case("address:executor.address=' '", "address", _check("executor.address=' '")))
    c.append(Case("address:CODESIGN_RAY_CONNECT_TIMEOUT_S=abc", "address",
                  _check("executor.address=127.0.0.1:9"), env=(("CODESIGN_RAY_CONNECT_TIMEOUT_S", "abc"),)))
    # -- the other commands: sizes and seeds through the same limits as run ----------------------
    for argv in [("evaluate", "dodecahedron", "--controller", "prior", "--episodes", "16385"),
                 ("evaluate", "dodecahedron", "--policy", "prior", "--episodes", "16385"),
                 ("evaluate", "cube", "--controller", "prior", "--episodes", "0"),
                 ("evaluate", "cube", "--controller", "prior", "--seed", "-1"),
                 ("evaluate", "cube", "--policy", "prior", "--seed", "-1"),
                 ("evaluate", "cube", "--controller", "planner", "--setting", "samples=abc"),
                 ("evaluate", "cube", "--controller", "prior", "--setting", "scale=abc"),
                 ("evaluate", "cube", "--controller", "cmaes", "--setting", "sim_steps=1e23"),
                 ("train", "cube", "--seed", "-1", "-o", "p.npz"),
                 ("train", "cube", "--eval-seed", "-1", "-o", "p.npz"),
                 ("train", "cube", "--sim-steps", "100000000000", "-o", "p.npz"),
                 ("train", "cube", "--eval-episodes", "16385", "-o", "p.npz"),
                 ("render", "cube", "-o", "x.png", "--frames", "1000000"),
                 ("render", "cube", "-o", "x.png", "--frames", "0"),
                 ("render", "cube", "-o", "x.png", "--seed", "-1"),
                 ("render", "cube", "-o", "x.png", "--episode", "-1"),
                 ("bench", "sim", "cube", "--episodes", "16385"),
                 ("bench", "sim", "cube", "--episodes", "0"),
                 ("bench", "sim", "cube", "--seed", "-1"),
                 ("isotropy", "cube", "--episode", "0", "-o", "t.parquet", "--figure", "t.png", "--instants", "1000000"),
                 ("isotropy", "cube", "--episode", "0", "-o", "t.parquet", "--figure", "t.png", "--instants", "0"),
                 ("isotropy", "cube", "--episode", "0", "-o", "missing/t.parquet"),
                 ("isotropy", "cube", "--episode", "0", "-o", "t.parquet", "--figure", "missing/t.png")]:
        c.append(Case(f"command:{' '.join(argv)[:60]}", "command", argv))
    # A complex-valued trajectory: its imaginary part would be dropped without a word.
    c.append(Case("command:isotropy --trajectory complex.npy", "command",
                  ("isotropy", "m.xml", "--trajectory", "q.npy", "-o", "q.parquet"),
                  setup=lambda box: (_model_xml(box), _npy_at(box, "q.npy", "np.ones((3, 7)) * (1 + 1j)"))))
    c += _containment_cases()
    # Newcomer items: the model forms in the morphology error, MuJoCo's whole error without its WARNING
    # lines (a WARNING line would be a second line on stderr), the spec-relative search space.
    c.append(Case("command:isotropy gymnasium:Ant-v5", "command", ("isotropy", "gymnasium:Ant-v5"),
                  says="or a MuJoCo model: dm_control:quadruped, dm_control:humanoid, gymnasium:ant"))
    c.append(Case("command:isotropy garbage.mjb", "command", ("isotropy", "g.mjb"), setup=_write("g.mjb", "garbage"),
                  says="(MuJoCo warned: Model file has an incomplete header)"))
    c.append(Case("command:isotropy broken.xml", "command", ("isotropy", "b.xml"), says="Line number=4",
                  setup=_write("b.xml", "<mujoco>\n<worldbody>\n<body>\n<geom size='1'\n</body></worldbody></mujoco>\n")))
    c.append(Case("yaml:search space relative to the spec", "yaml", ("run", "copied/elsewhere/t.yaml", "--check"),
                  setup=_write("copied/elsewhere/t.yaml", "name: t\nsearch_space: ../search_spaces/quick.yaml\n"),
                  says="a relative path is read from the spec's folder (copied/elsewhere)"))
    c.append(Case("command:isotropy --trajectory -o missing/q.parquet", "command",
                  ("isotropy", "m.xml", "--trajectory", "q.npy", "-o", "missing/q.parquet"),
                  setup=lambda box: (_model_xml(box), _npy_at(box, "q.npy", "np.zeros((3, 7))"))))
    return c


def _results(box: Path) -> None:
    """A small committed results folder as ``res`` (38 rows): what figures, analyze and power read."""
    shutil.copytree(ROOT / "results" / "codesign-40", box / "res")


def _containment_cases() -> list[Case]:
    """No command creates a parent folder its user did not name: ``-o a/b/c`` with no ``a/b`` is refused."""
    c: list[Case] = []
    for argv in [("figures", "res", "-o", "missing/deeper/figs"),
                 ("analyze", "res", "--output", "missing/deeper/tables"),
                 ("power", "res", "--write-quotas", "-o", "missing/deeper/q.yaml"),
                 ("figures", "isotropy-gallery", "cube", "-o", "missing/deeper/g.png"),
                 ("plot", "cloud", "cube", "-o", "missing/deeper/c.png"),
                 ("plot", "eta-legs", "-o", "missing/deeper/e.png"),
                 ("train", "cube", "-o", "missing/deeper/p.npz"),
                 ("conclusions", "--redundancy", "res", "-o", "missing/deeper/c.md"),
                 ("run", "studies/quick.yaml", "--check", "-o", "missing/deeper/out"),
                 ("run", "studies/quick.yaml", "--check", "--set", "output=missing/deeper/out")]:
        c.append(Case(f"contain:{' '.join(argv)[:60]}", "command", argv, setup=_results))
    # A named output folder inside an existing one is fine (made by the run, not by --check).
    c.append(Case("contain-ok:run --check -o newdir", "command", ("run", "studies/quick.yaml", "--check", "-o", "newdir"),
                  expect="ok"))
    return c


def _model_xml(box: Path) -> None:
    """A small MJCF model (one free body): enough for ``isotropy MODEL --trajectory``."""
    (box / "m.xml").write_text('<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody>'
                               '<actuator/></mujoco>')


def _npy_at(box: Path, name: str, array_text: str) -> None:
    import numpy as np

    np.save(box / name, eval(array_text, {"np": np}))  # noqa: S307 - fixed expressions above


CASES: list[Case] = _cases()


def sandbox(box: Path, case: Case) -> None:
    """A working folder with the quick study (and its search space), then the case's own files."""
    (box / "studies").mkdir()
    (box / "search_spaces").mkdir()
    shutil.copy(ROOT / "studies" / "quick.yaml", box / "studies" / "quick.yaml")
    shutil.copy(ROOT / "search_spaces" / "quick.yaml", box / "search_spaces" / "quick.yaml")
    if case.setup is not None:
        case.setup(box)


def listing(box: Path) -> dict[str, float]:
    out = {}
    for root, dirs, files in os.walk(box):
        for name in dirs + files:
            path = Path(root) / name
            out[str(path.relative_to(box))] = path.lstat().st_mtime
    return out


def judge(case: Case, rc: int, stderr: str, wrote: list[str]) -> tuple[bool, str]:
    """(handled, why not) by the rules of the module docs."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    if "Traceback" in stderr:
        return False, "traceback"
    if case.expect == "ok":
        return (rc == 0, "" if rc == 0 else f"exit {rc}")
    if rc != 2:
        return False, f"exit {rc}"
    errors = [line for line in lines if ": error: " in line]
    if len(errors) != 1 or not errors[0].startswith(f"codesign {case.argv[0]}: error: "):
        return False, f"{len(errors)} error lines"
    if case.says and case.says not in errors[0]:
        return False, f"the error line does not say {case.says!r}"
    if wrote:
        return False, f"wrote {wrote[:3]}"
    return True, ""


def run_case(case: Case) -> dict:
    with tempfile.TemporaryDirectory(prefix="codesign-battery-") as tmp:
        box = Path(tmp)
        sandbox(box, case)
        before = listing(box)
        env = {**os.environ, "PYTHONPATH": str(ROOT), **dict(case.env)}

        def cap() -> None:
            resource.setrlimit(resource.RLIMIT_AS, (AS_CAP_BYTES, AS_CAP_BYTES))

        start = time.monotonic()
        proc = subprocess.Popen([sys.executable, "-m", "codesign.cli.main", *case.argv], cwd=box, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, preexec_fn=cap)
        try:
            _, err = proc.communicate(timeout=TIMEOUT_S)
            timed_out = False
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            timed_out = True
        # communicate() reaped the child: its peak is the largest of the children's rusage so far,
        # so each case runs alone and the maximum is taken relative to the ones before (below).
        wall = time.monotonic() - start
        after = listing(box)
        wrote = sorted(set(after) - set(before)) + sorted(k for k in before if k in after and after[k] != before[k]
                                                           and not Path(box / k).is_dir())
        stderr = err.decode("utf-8", "replace")
        handled, why = judge(case, proc.returncode, stderr, wrote)
        if timed_out:
            handled, why = False, f"timeout after {TIMEOUT_S} s"
        first = next((line for line in stderr.splitlines() if ": error: " in line), stderr.strip()[-200:])
        return {"id": case.id, "category": case.category, "expect": case.expect, "rc": proc.returncode,
                "handled": handled, "why": why, "wall_s": round(wall, 2), "stderr": first[:300]}


def _peak_of_child(case: Case) -> dict:
    """Run ``case`` in a fresh helper process so that its RUSAGE_CHILDREN peak is this case's alone."""
    code = ("import json, resource, sys; sys.path.insert(0, %r); import adversarial_battery as b; "
            "case = next(c for c in b.CASES if c.id == sys.argv[1]); r = b.run_case(case); "
            "r['peak_mib'] = round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1); "
            "print(json.dumps(r))") % str(Path(__file__).parent)
    out = subprocess.run([sys.executable, "-c", code, case.id], capture_output=True, text=True, timeout=TIMEOUT_S + 60)
    if out.returncode != 0:
        return {"id": case.id, "category": case.category, "handled": False, "why": out.stderr[-300:], "peak_mib": None}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> int:
    from concurrent.futures import ThreadPoolExecutor

    only = None
    if "--only" in argv:
        i = argv.index("--only")
        only = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    out_dir = Path(argv[0]) if argv else ROOT / "experiments" / "output" / "adversarial_battery"
    cases = [c for c in CASES if only is None or only in c.id]
    with ThreadPoolExecutor(max_workers=2) as pool:  # a 2-core machine: one case per core
        results = list(pool.map(_peak_of_child, cases))
    handled = sum(r["handled"] for r in results)
    peaks = [r["peak_mib"] for r in results if r.get("peak_mib") is not None]
    top = max(results, key=lambda r: r.get("peak_mib") or 0)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()
    lines = [f"commit {commit}{' (with uncommitted changes)' if dirty else ''}",
             f"command: python experiments/adversarial_battery.py {' '.join(sys.argv[1:])}".rstrip(),
             f"handled {handled}/{len(results)}",
             f"peak memory: max {max(peaks):.0f} MiB ({top['id']}), median {sorted(peaks)[len(peaks) // 2]:.0f} MiB; "
             f"goal: none above {PEAK_GOAL_BYTES / 2**20:.0f} MiB"]
    by_cat: dict[str, list[int]] = {}
    for r in results:
        by_cat.setdefault(r["category"], [0, 0])
        by_cat[r["category"]][0] += r["handled"]
        by_cat[r["category"]][1] += 1
    lines += [f"  {cat}: {h}/{n}" for cat, (h, n) in sorted(by_cat.items())]
    lines += [f"NOT HANDLED {r['id']}: {r['why']} | {r.get('stderr', '')}" for r in results if not r["handled"]]
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    (out_dir / "summary.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if handled == len(results) and max(peaks) * 2**20 <= PEAK_GOAL_BYTES else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
