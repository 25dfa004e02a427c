"""``codesign plugins``: every registered component (controllers, tasks, families, generators, ...) and its origin."""

from __future__ import annotations

import argparse

from codesign.fileio import strict_json
from codesign.registry import REGISTRIES


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plugins", help="list every registered controller, task, family, morphology generator, "
                                       "executor, evaluator and task metric with its origin",
                       description="Every registered component by kind, each with its origin: [codesign] for a "
                                   "built-in, [plugin NAME (DIST VERSION)] for a plug-in's, or the module that "
                                   "registered it.")
    p.add_argument("--json", action="store_true", help="one JSON list")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from codesign.plugins import describe, loaded_plugins, registered

    items = [describe(r) for r in registered()]
    if args.json:
        print(strict_json({"plugins": loaded_plugins(), "registered": items}))
        return 0
    width = max(len(i["name"]) for i in items)
    origin_width = max(len(i["origin"]) for i in items) + 2
    for kind in dict.fromkeys(i["kind"] for i in items):
        print(f"{REGISTRIES[kind].plural}:")
        for i in items:
            if i["kind"] == kind:
                note = f"  {i['description']}" if i.get("description") else ""
                print(f"  {i['name']:<{width}}  {'[' + i['origin'] + ']':<{origin_width}}{note}".rstrip())
    plugins = loaded_plugins()
    print("plug-ins loaded: " + (", ".join(f"{k} ({v})" for k, v in plugins.items()) if plugins else "none"))
    return 0
