"""Name -> factory tables: one :class:`Registry` per policy family (search policies, USV planners, charging
schedulers), so that adding a policy is one new file and one line in its family's table, or a package of
its own that declares an entry point (a plugin, ``docs/plugins.md``).

An :class:`Entry` names its factory by a ``"module:attribute"`` string that is imported only when the entry
is first built, so importing a family's table (what ``seasar --help`` and the CLI's choices need) imports
no policy code and no torch. ``docs/architecture.md`` ("Adding a policy") walks through an example.

A family declares the keyword options its callers may pass (a search policy: ``seed``, ``path``). A factory
takes any subset of them: :meth:`Registry.build` hands it those its signature names, so a seed reaches the
policies that draw random numbers and means nothing to a lawnmower. An option outside the family's set is
a ``TypeError`` (a typo fails instead of being ignored).

Plugins: a family with an entry-point ``group`` (``seasar.search``, ``seasar.planner``,
``seasar.scheduler``) also holds every installed distribution's entry point of that group, ``name =
"pkg.module:factory"``, as an :class:`Entry` whose ``source`` is the distribution's name and version. They
are read from the installed metadata (``importlib.metadata.entry_points``) the first time a name is asked
for, without importing the plugins' code; their help line is read from the factory (its ``help`` attribute,
else its docstring's first line) when asked for, which imports it. A plugin never shadows a built-in: an
entry point with a built-in's name (or a name an earlier plugin took) is left out, and :attr:`Registry.ignored`
says why in one line. A plugin that cannot be imported, fails to build, or builds something that is not a
policy of its family (the family's ``check``) raises :class:`PluginError`, one line naming the plugin and the
cause.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from importlib.metadata import EntryPoints, entry_points
from typing import Any

BUILT_IN = "built-in"
"""The :attr:`Entry.source` of the entries the package ships."""


class UnknownName(ValueError):
    """A name no entry of the family has; its message lists the known names (one line)."""


class PluginError(Exception):
    """A plugin's policy could not be had: its module does not import, its factory fails, or it built
    something that is not a policy of its family. The message is one line, ``"<who>: <cause>"``, naming the
    plugin (its family, name, distribution and factory) and the cause (:attr:`cause`)."""

    def __init__(self, who: str, cause: str) -> None:
        super().__init__(who, cause)
        self.who, self.cause = who, cause

    def __str__(self) -> str:
        return f"{self.who}: {self.cause}"


@functools.cache
def installed_entry_points() -> EntryPoints:
    """Every installed distribution's entry points, read once per process (a metadata scan of ``sys.path``,
    some 15 ms; no plugin code is imported). ``installed_entry_points.cache_clear()`` reads them again."""
    return entry_points()


def _one_line(e: BaseException) -> str:
    """``ExceptionType: message`` on one line."""
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def missing_methods(built: Any, *methods: str) -> str | None:
    """Why ``built`` is not a policy whose contract is ``methods`` (those it lacks as callables), or None:
    a family's ``check``."""
    missing = [f"{m}()" for m in methods if not callable(getattr(built, m, None))]
    return f"it has no {' or '.join(missing)} method" if missing else None


@dataclass(frozen=True)
class Entry:
    """One policy of a family: its name (what ``--search NAME`` takes), its factory, one line of help, and
    where it comes from (``source``: :data:`BUILT_IN`, or a plugin's distribution, ``"name version"``)."""

    name: str
    factory: str  # "package.module:attribute", a class or function, imported at the first build
    help: str  # a plugin's is "" until read from its factory (Registry.help)
    learned: bool = False  # built from a weights file (the CLI loads it once up front to fail early)
    source: str = BUILT_IN

    @property
    def plugin(self) -> bool:
        return self.source != BUILT_IN

    def load(self) -> Callable[..., Any]:
        """Import and return the factory (the module is imported once, by Python's module cache); the
        attribute may be dotted (``module:Class.method``)."""
        module, _, attr = self.factory.partition(":")
        return functools.reduce(getattr, attr.split(".") if attr else (), importlib.import_module(module))


def plugin_entry(ep: Any) -> Entry:
    """The :class:`Entry` of an installed entry point (``importlib.metadata.EntryPoint``)."""
    dist = getattr(ep, "dist", None)
    source = f"{dist.name} {dist.version}" if dist is not None else f"an unnamed distribution ({ep.group})"
    try:
        factory = f"{ep.module}:{ep.attr}" if ep.attr else ep.module
    except AttributeError:  # not "module:attribute": loading it fails with the cause
        factory = ep.value
    return Entry(ep.name, factory, "", source=source)


class Registry:
    """The entries of one family, in the order the CLI lists them (the built-ins, then the plugins by
    distribution), and the family's defaults: the name a mission flies when none is asked for
    (``PolicyChoice``'s field), and the one a SAR case flies (the best measured on drifting survivors; the
    command line's choice by the scenario: ``seasar.cli.args``). Both are built-ins."""

    def __init__(
        self,
        family: str,
        options: Iterable[str],
        entries: Iterable[Entry],
        default: str | None = None,
        sar_default: str | None = None,
        *,
        group: str | None = None,
        check: Callable[..., str | None] | None = None,
        probe: Callable[[], tuple[tuple, dict]] | None = None,
    ) -> None:
        """``default``: one of the entries' names (None: the first entry's); ``sar_default``: the one a SAR
        case flies when none is asked for (None: ``default``); raises ``UnknownName`` if not an entry.

        ``group``: the entry-point group of the family's plugins (None: no plugins). ``check(built, *args)``:
        why what a plugin's factory built from ``args`` is not a policy of the family, or None if it is.
        ``probe()``: the ``(args, options)`` of a trial build (:meth:`probe`)."""
        self.family = family
        self.options = frozenset(options)
        self.group = group
        self.check = check
        self._probe = probe
        self._builtin = {e.name: e for e in entries}
        self._all: dict[str, Entry] | None = None  # the built-ins and the plugins, once read
        self._ignored: list[str] = []
        self.default = self._known(default).name if default is not None else next(iter(self._builtin), "")
        self.sar_default = self._known(sar_default).name if sar_default is not None else self.default

    def _known(self, name: str) -> Entry:
        """The built-in entry of a default's ``name`` (a default is never a plugin's, nor reads them)."""
        try:
            return self._builtin[name]
        except KeyError:
            known = ", ".join(self._builtin)
            raise UnknownName(f"unknown {self.family} {name!r} (choose from {known})") from None

    @property
    def _entries(self) -> dict[str, Entry]:
        if self._all is None:
            self._all = dict(self._builtin)
            if self.group is not None:
                self._add_plugins(installed_entry_points().select(group=self.group))
        return self._all

    def _add_plugins(self, eps: Iterable[Any]) -> None:
        assert self._all is not None
        for ep in eps:
            entry = plugin_entry(ep)
            taken = self._all.get(entry.name)
            if taken is None:
                self._all[entry.name] = entry
                continue
            by = (
                f"the {self.family} plugin of {taken.source}" if taken.plugin else f"a built-in {self.family}"
            )
            self._ignored.append(
                f"{self.family} plugin {entry.name!r} of {entry.source} ignored: {by} has that name"
            )

    def refresh(self) -> None:
        """Read the installed plugins again (once a package was installed or removed in this process)."""
        installed_entry_points.cache_clear()
        self._all, self._ignored = None, []

    @property
    def ignored(self) -> tuple[str, ...]:
        """One line per plugin left out: its name was a built-in's, or an earlier plugin's."""
        _ = self._entries
        return tuple(self._ignored)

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

    @property
    def plugins(self) -> tuple[Entry, ...]:
        """The plugins' entries, in the order of :attr:`names`."""
        return tuple(e for e in self._entries.values() if e.plugin)

    def entry(self, name: str) -> Entry:
        """The entry of ``name``; raises :class:`UnknownName`."""
        try:
            return self._entries[name]
        except KeyError:
            raise UnknownName(
                f"unknown {self.family} {name!r} (choose from {', '.join(self.names)})"
            ) from None

    def _who(self, entry: Entry) -> str:
        return f"{self.family} plugin {entry.name!r} ({entry.source}, {entry.factory})"

    def load(self, name: str) -> Callable[..., Any]:
        """The factory of ``name`` (imported now); raises :class:`UnknownName`, and :class:`PluginError`
        for a plugin that does not import."""
        entry = self.entry(name)
        if not entry.plugin:
            return entry.load()
        try:
            factory = entry.load()
        except Exception as e:  # whatever its import raises: the plugin's fault, said in one line
            raise PluginError(self._who(entry), f"cannot be imported: {_one_line(e)}") from e
        if not callable(factory):
            raise PluginError(self._who(entry), f"its factory is a {type(factory).__name__}, not callable")
        return factory

    def help(self, name: str) -> str:
        """The help line of ``name``: a built-in's own; a plugin's from its factory, imported now (its
        ``help`` attribute if a string, else its docstring's first line). Raises :class:`PluginError`."""
        entry = self.entry(name)
        if not entry.plugin:
            return entry.help
        factory = self.load(name)
        text = getattr(factory, "help", None)
        if not isinstance(text, str):
            doc = factory.__doc__ if isinstance(factory.__doc__, str) else ""
            text = next((line for line in inspect.cleandoc(doc).splitlines() if line.strip()), "")
        return " ".join(text.split()) or "(no help line)"

    def build(self, name: str, *args: Any, **options: Any) -> Any:
        """Call the factory of ``name`` with ``args`` and those ``options`` its signature names.

        Raises :class:`UnknownName` for an unknown ``name`` and ``TypeError`` for an option outside the
        family's declared set; for a plugin, :class:`PluginError` when it does not import, its factory
        raises, or what it built fails the family's ``check``."""
        unknown = set(options) - self.options
        if unknown:
            raise TypeError(f"{self.family}: unknown option(s) {', '.join(sorted(unknown))}")
        entry = self.entry(name)
        factory = self.load(name)
        try:
            params = inspect.signature(factory).parameters
        except (TypeError, ValueError):  # a builtin without a signature: hand it no options
            params = {}
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            options = {k: v for k, v in options.items() if k in params}
        if not entry.plugin:
            return factory(*args, **options)
        try:
            built = factory(*args, **options)
        except Exception as e:  # the plugin's fault, in one line
            raise PluginError(self._who(entry), f"building it failed: {_one_line(e)}") from e
        why = self.check(built, *args) if self.check is not None else None
        if why:
            raise PluginError(
                self._who(entry), f"it built a {type(built).__name__}, not a {self.family}: {why}"
            )
        return built

    def probe(self, name: str) -> Any:
        """Build ``name`` once on the family's trial inputs (a planner: a tiny problem), so a plugin that
        does not import or builds no policy of the family fails here, before a mission starts, rather than
        in every agent. Raises as :meth:`build`."""
        args, options = self._probe() if self._probe is not None else ((), {})
        return self.build(name, *args, **options)

    def help_or_why(self, name: str) -> str:
        """:meth:`help`, or for a plugin that does not import, why not (``"BROKEN: <cause>"``)."""
        try:
            return self.help(name)
        except PluginError as e:
            return f"BROKEN: {e.cause}"

    def describe(self) -> str:
        """``name: help`` of every entry, one line each (for a command's help; the plugins imported)."""
        return "\n".join(f"{name}: {self.help_or_why(name)}" for name in self._entries)
