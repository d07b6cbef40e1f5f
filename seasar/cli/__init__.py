"""The ``seasar`` command line.

Each subcommand is a module in this package that defines ``NAME`` (the subcommand), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. A module may also set ``GROUP`` (``"eval"``,
``"train"``) to appear as ``seasar GROUP NAME``. Modules are discovered, so adding a command touches no
shared file. Heavy imports belong inside ``run`` to keep ``seasar --help`` fast.

Errors a user can fix (bad flags, malformed files) are printed as one line ``seasar: error: ...`` with exit
code 2, never a traceback; so is a plugin policy that cannot be built (a
:class:`~seasar.autonomy.registry.PluginError`, ``docs/plugins.md``; ``seasar policies`` lists every
family's policies, built in and from plugins). What several commands share (the
:class:`~seasar.cli.args.UsageError` type, argument types, output-path checks, the scenario, policy and
Zenoh flags) is :mod:`seasar.cli.args`; an existing log is moved aside, not overwritten, by
:func:`seasar.bridges.recorder.move_aside` where the file is created.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from types import ModuleType

from seasar.autonomy.registry import PluginError
from seasar.cli.args import UsageError
from seasar.sitl.configlib import ConfigError

GROUPS = {
    "eval": "reproduce the paper's figures and tables (search, planning, charging; search flown in the SITL)",
    "train": "train the learned policies (ACS and MADDPG search, SCS and IDDPG charging)",
    "keys": "make and list a deployment's keys (MAVLink 2 signing, TLS certificates for Zenoh)",
}
"""One-line descriptions of the command groups (``seasar GROUP WHAT``)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage too by default)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _commands() -> list[ModuleType]:
    mods = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return sorted(mods, key=lambda m: (getattr(m, "GROUP", ""), m.NAME))


def _chosen(argv: Sequence[str]) -> tuple[str, ...]:
    """The command words of ``argv`` (``("sitl",)``, ``("eval", "drift")``): the first word that is not a
    flag, and the next one too if the first names a group."""
    words = [a for a in argv if not a.startswith("-")]
    return tuple(words[:2]) if words and words[0] in GROUPS else tuple(words[:1])


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; given ``argv``, only the command it names gets its arguments (the others keep
    their one-line help), so a command imports only what its own flags need: an agent process, say, no
    evaluation's torch."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("seasar")
    except PackageNotFoundError:
        ver = "unknown"
    parser = _Parser(prog="seasar", description="Software-in-the-loop maritime search and rescue.")
    parser.add_argument("--version", action="version", version=f"seasar {ver}")
    # Not required=True: argparse would then report a missing COMMAND before an unknown flag (``seasar --bogus``);
    # main() reports a missing command itself, after the unknown flags.
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    parser.set_defaults(_missing=(parser, "COMMAND"))
    groups: dict[str, argparse._SubParsersAction] = {}
    chosen = None if argv is None else _chosen(argv)
    for mod in _commands():
        group = getattr(mod, "GROUP", None)
        target = sub
        if group:
            if group not in groups:
                text = GROUPS.get(group, f"{group} commands")
                gp = sub.add_parser(group, help=text, description=text)
                gp.set_defaults(_missing=(gp, "WHAT"))
                groups[group] = gp.add_subparsers(dest="what", metavar="WHAT", parser_class=_Parser)
            target = groups[group]
        p = target.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        words = (group, mod.NAME) if group else (mod.NAME,)
        if chosen is None or chosen == words:
            mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``seasar`` on ``argv`` (default ``sys.argv[1:]``) and return the exit code; argparse's own exits
    (``--help``: 0, a bad flag or value: 2, after its one line on stderr) are returned too, not raised."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
        if not hasattr(args, "_run"):
            where, what = args._missing
            where.error(f"the following arguments are required: {what}")
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 0 if e.code is None else 2
    try:
        return int(args._run(args) or 0)
    except (UsageError, ConfigError, PluginError) as e:  # a plugin policy built by a command (eval search)
        print(f"seasar: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("seasar: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
