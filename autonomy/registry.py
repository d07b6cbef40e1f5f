"""Name -> factory tables: one :class:`Registry` per policy family (search policies, USV planners, charging
schedulers), so that adding a policy is one new file and one line in its family's table.

An :class:`Entry` names its factory by a ``"module:attribute"`` string that is imported only when the entry
is first built, so importing a family's table (what ``seasar --help`` and the CLI's choices need) imports
no policy code and no torch. ``docs/architecture.md`` ("Adding a policy") walks through an example.

A family declares the keyword options its callers may pass (a search policy: ``seed``, ``path``). A factory
takes any subset of them: :meth:`Registry.build` hands it those its signature names, so a seed reaches the
policies that draw random numbers and means nothing to a lawnmower. An option outside the family's set is
a ``TypeError`` (a typo fails instead of being ignored).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any


class UnknownName(ValueError):
    """A name no entry of the family has; its message lists the known names (one line)."""


@dataclass(frozen=True)
class Entry:
    """One policy of a family: its name (what ``--search NAME`` takes), its factory, one line of help."""

    name: str
    factory: str  # "package.module:attribute", a class or function, imported at the first build
    help: str
    learned: bool = False  # built from a weights file (the CLI loads it once up front to fail early)

    def load(self) -> Callable[..., Any]:
        """Import and return the factory (the module is imported once, by Python's module cache)."""
        module, _, attr = self.factory.partition(":")
        return getattr(importlib.import_module(module), attr)


class Registry:
    """The entries of one family, in the order the CLI lists them, and the family's defaults: the name a
    mission flies when none is asked for (``PolicyChoice``'s field), and the one a SAR case flies (the best
    measured on drifting survivors; the command line's choice by the scenario: ``seasar.cli.args``)."""

    def __init__(
        self,
        family: str,
        options: Iterable[str],
        entries: Iterable[Entry],
        default: str | None = None,
        sar_default: str | None = None,
    ) -> None:
        """``default``: one of the entries' names (None: the first entry's); ``sar_default``: the one a SAR
        case flies when none is asked for (None: ``default``); raises ``UnknownName`` if not an entry."""
        self.family = family
        self.options = frozenset(options)
        self._entries = {e.name: e for e in entries}
        self.default = self.entry(default).name if default is not None else next(iter(self._entries), "")
        self.sar_default = self.entry(sar_default).name if sar_default is not None else self.default

    def default_for(self, sar: bool) -> str:
        """The name a mission flies when none is asked for: on a SAR case (drifting survivors) or not."""
        return self.sar_default if sar else self.default

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def entry(self, name: str) -> Entry:
        """The entry of ``name``; raises :class:`UnknownName`."""
        try:
            return self._entries[name]
        except KeyError:
            raise UnknownName(
                f"unknown {self.family} {name!r} (choose from {', '.join(self.names)})"
            ) from None

    def load(self, name: str) -> Callable[..., Any]:
        """The factory of ``name`` (imported now); raises :class:`UnknownName`."""
        return self.entry(name).load()

    def build(self, name: str, *args: Any, **options: Any) -> Any:
        """Call the factory of ``name`` with ``args`` and those ``options`` its signature names.

        Raises :class:`UnknownName` for an unknown ``name`` and ``TypeError`` for an option outside the
        family's declared set."""
        unknown = set(options) - self.options
        if unknown:
            raise TypeError(f"{self.family}: unknown option(s) {', '.join(sorted(unknown))}")
        factory = self.load(name)
        params = inspect.signature(factory).parameters
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            options = {k: v for k, v in options.items() if k in params}
        return factory(*args, **options)

    def describe(self) -> str:
        """``name: help`` of every entry, one line each (for a command's help)."""
        return "\n".join(f"{e.name}: {e.help}" for e in self._entries.values())
