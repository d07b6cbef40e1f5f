"""The ``seasar`` command line.

Each subcommand is a module in this package that defines ``NAME`` (the subcommand), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. A module may also set ``GROUP`` (``"eval"``,
``"train"``) to appear as ``seasar GROUP NAME``. Modules are discovered, so adding a command touches no
shared file. Heavy imports belong inside ``run`` to keep ``seasar --help`` fast.

Errors a user can fix (bad flags, malformed files) are printed as one line ``seasar: error: ...`` with exit
code 2, never a traceback. The argument types (:func:`positive_float`, :func:`port`, ...) and the checks on
output paths (:func:`check_output_path`) that several commands share live here; an existing log is moved aside,
not overwritten, by :func:`bridges.recorder.move_aside` where the file is created.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import pkgutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

from seasar.sitl.configlib import ConfigError

# The policy names the commands accept (kept here rather than imported from ``autonomy``, which pulls in torch
# and would slow ``seasar --help``; a unit test keeps them equal to ``autonomy.search.POLICY_NAMES``,
# ``autonomy.plan.PLANNERS`` and ``autonomy.charging.SCHEDULERS``).
SEARCH_POLICIES = ("lma", "partitioned", "greedy_ig", "random", "acs", "maddpg")
PLANNERS = ("greedy", "kmeans", "sfs")
SCHEDULERS = ("assign", "auction", "scs", "iddpg")


GROUPS = {
    "eval": "reproduce the paper's figures and tables (search, planning, charging; search flown in the SITL)",
    "train": "train the learned policies (ACS and MADDPG search, SCS and IDDPG charging)",
}
"""One-line descriptions of the command groups (``seasar GROUP WHAT``)."""


class UsageError(Exception):
    """A user error (bad input file, impossible option); printed as one line, exit code 2."""


# Argument types: argparse prints an ArgumentTypeError as one line naming the flag, exit code 2 ---------------


def finite_float(text: str) -> float:
    """A finite number (``nan`` and ``inf`` are refused)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number: {text!r}")
    return v


def nonneg_float(text: str) -> float:
    """A finite number >= 0."""
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0."""
    v = finite_float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return v


def _int(text: str, noun: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {noun}: {text!r}") from None


def nonneg_int(text: str) -> int:
    """An integer >= 0 (counts, seeds)."""
    v = _int(text, "an integer")
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return v


def port(text: str) -> int:
    """A UDP/TCP port number, 0-65535."""
    v = _int(text, "a port number")
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"a port must lie in 0-65535: {text!r}")
    return v


def check_endpoint(endpoint: str) -> str:
    """A Zenoh locator ``<proto>/<host>:<port>`` (:func:`bridges.zenoh.config.check_endpoint`); returns it,
    or raises :class:`UsageError`."""
    from seasar.bridges.zenoh.config import EndpointError
    from seasar.bridges.zenoh.config import check_endpoint as check

    try:
        return check(endpoint)
    except EndpointError as e:
        raise UsageError(str(e)) from None


def zenoh_endpoint(text: str) -> str:
    """Argument type of :func:`check_endpoint`."""
    try:
        return check_endpoint(text)
    except UsageError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


# Output paths ----------------------------------------------------------------------------------------------


def check_output_path(path: str | os.PathLike, flag: str, *, parents: bool = True) -> Path:
    """Fail early, with a :class:`UsageError`, when a file cannot be written at ``path``.

    The folder it goes into must exist (``parents=False``), or its nearest existing ancestor must (``parents=True``,
    for writers that create missing folders); that folder must accept a new file, which is tried by creating
    and removing a scratch file (permission bits say nothing for root or for ``/proc``).
    """
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {p}: is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parents and not parent.is_dir():
        raise UsageError(f"{flag} {p}: no such directory {parent}")
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{flag} {p}: {parent} is not a directory")
    try:
        with tempfile.NamedTemporaryFile(dir=parent, prefix=".seasar-probe-"):
            pass
    except OSError as e:
        raise UsageError(f"{flag} {p}: cannot write into {parent} ({e.strerror or e})") from None
    return p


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


def build_parser() -> argparse.ArgumentParser:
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
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``seasar`` on ``argv`` (default ``sys.argv[1:]``) and return the exit code; argparse's own exits
    (``--help``: 0, a bad flag or value: 2, after its one line on stderr) are returned too, not raised."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not hasattr(args, "_run"):
            where, what = args._missing
            where.error(f"the following arguments are required: {what}")
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 0 if e.code is None else 2
    try:
        return int(args._run(args) or 0)
    except (UsageError, ConfigError) as e:
        print(f"seasar: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("seasar: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
