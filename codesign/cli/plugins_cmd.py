"""``codesign plugins``: what is registered (controllers, tasks, families) and where it came from."""

from __future__ import annotations

import argparse

from codesign.fileio import strict_json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plugins", help="list the registered controllers, tasks and families and their origin")
    p.add_argument("--json", action="store_true", help="one JSON list")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from codesign.plugins import describe, loaded_plugins, registered

    items = [describe(r) for r in registered()]
    if args.json:
        print(strict_json({"plugins": loaded_plugins(), "registered": items}))
        return 0
    width = max(len(i["name"]) for i in items)
    for kind in ("controller", "task", "family"):
        print({"controller": "controllers:", "task": "tasks:", "family": "families:"}[kind])
        for i in items:
            if i["kind"] == kind:
                note = f"  {i['description']}" if i.get("description") else ""
                print(f"  {i['name']:<{width}}  [{i['origin']}]{note}")
    plugins = loaded_plugins()
    print("plug-ins loaded: " + (", ".join(f"{k} ({v})" for k, v in plugins.items()) if plugins else "none"))
    return 0
