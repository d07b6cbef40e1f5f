"""``seasar policies``: every policy family's names, where each comes from (built in, or the distribution
and version of the plugin that brings it) and its help line.

A plugin's help line is read from its factory, so listing imports each plugin's module (nothing is built);
one that does not import is listed with ``BROKEN:`` and the cause in place of its help, and the command
still exits 0. A plugin left out because a built-in (or an earlier plugin) has its name is one line on
stderr. ``docs/plugins.md`` says how to write one.
"""

from __future__ import annotations

import argparse
import sys

NAME = "policies"
HELP = "list the search policies, planners and charging schedulers: built in and from installed plugins"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--json", action="store_true", help="print one JSON document (family -> entries) instead of a table"
    )


def listing() -> list[dict]:
    """Per family, in the flags' order: its flag, name, entry-point group, entries (name, source, help,
    ``default`` / ``sar_default``) and the lines of the plugins it left out."""
    from seasar.autonomy.choice import PolicyChoice

    out = []
    for field, reg, _what in PolicyChoice.families():
        entries = [
            {
                "name": name,
                "source": reg.entry(name).source,
                "help": reg.help_or_why(name),
                "default": name == reg.default,
                "sar_default": name == reg.sar_default,
            }
            for name in reg.names
        ]
        out.append(
            {"flag": f"--{field}", "family": reg.family, "group": reg.group, "entries": entries,
             "ignored": list(reg.ignored)}
        )  # fmt: skip
    return out


def _marks(e: dict) -> str:
    marks = [m for m, on in (("default", e["default"]), ("SAR default", e["sar_default"])) if on]
    return f" [{', '.join(marks)}]" if marks else ""


def run(args: argparse.Namespace) -> int:
    families = listing()
    for fam in families:
        for line in fam["ignored"]:
            print(f"seasar policies: {line}", file=sys.stderr)
    if args.json:
        import json

        print(json.dumps({fam["flag"].lstrip("-"): fam for fam in families}, indent=2))
        return 0
    width = max(len(e["name"]) for fam in families for e in fam["entries"])
    src = max(len(e["source"]) for fam in families for e in fam["entries"])
    for i, fam in enumerate(families):
        if i:
            print()
        print(f"{fam['family']} ({fam['flag']} NAME; plugins: entry points of the group {fam['group']})")
        for e in fam["entries"]:
            print(f"  {e['name']:<{width}}  {e['source']:<{src}}  {e['help']}{_marks(e)}")
    return 0
