"""``codesign plugins``: every registry by kind, each entry with its origin."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Literal

from codesign.cli.main import main
from codesign.morphology import parse
from codesign.morphology.generators import GENERATORS, register_generator
from codesign.registry import loading
from codesign.study.search_space import FAMILIES, ThomsonFamily, register_family


def test_every_registry_is_listed_with_each_entry_s_origin(capsys):
    assert main(["plugins"]) == 0
    lines = capsys.readouterr().out.splitlines()
    headings = [line for line in lines if not line.startswith(" ")]
    assert headings[:-1] == ["controllers:", "tasks:", "families:", "morphology generators:", "executors:",
                             "evaluators:", "task metrics:"]
    assert headings[-1].startswith("plug-ins loaded: ")
    entries = [line.split() for line in lines if line.startswith(" ")]
    # Built in, or an installed plug-in's (where the machine has one).
    assert all(words[1] == "[codesign]" or words[1] == "[plugin" for words in entries)
    assert ["planner", "[codesign]"] == entries[3][:2] and ["serial", "[codesign]"] in [w[:2] for w in entries]


def test_a_plugin_s_and_a_module_s_entries_show_where_they_came_from(capsys):
    @dataclass(frozen=True, kw_only=True)
    class Mine(ThomsonFamily):
        type: Literal["mine"] = "mine"
        name: str = "mine"

    with FAMILIES.scope(), GENERATORS.scope():
        with loading("plugin cubes (cubes 0.3)"):
            register_generator("cubes", lambda call: parse("cube"), description="always a cube")
        register_family(Mine)
        assert main(["plugins"]) == 0
        out = capsys.readouterr().out
        assert "  cubes  " in out and "[plugin cubes (cubes 0.3)]  always a cube" in out
        line = next(line for line in out.splitlines() if line.split()[0] == "mine")
        assert line.split()[1].startswith("[") and "test_plugins_cli]" in line
        assert main(["plugins", "--json"]) == 0
        rows = json.loads(capsys.readouterr().out)["registered"]
        assert {"kind": "generator", "name": "cubes", "origin": "plugin cubes (cubes 0.3)",
                "description": "always a cube"} in rows
