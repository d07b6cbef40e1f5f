"""Strict loading of frozen dataclasses from TOML tables.

Every config in the project is a frozen, typed dataclass. :func:`from_dict` builds one from a parsed TOML
table and rejects unknown keys, wrong types and impossible values with a :class:`ConfigError` whose message
names the dotted key (``fleet.uavs: expected int, got str``), so a CLI can print it as one line. A float field
never takes TOML's ``nan`` or ``inf``: no field means either, and both slip past range checks (``nan``
fails every comparison) to fail later as tracebacks.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file or table is malformed; the message is one line naming the offending key."""


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp)).replace("typing.", "")


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, key)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(
            f"{key}: expected {' or '.join(_type_name(a) for a in args)}, got {type(value).__name__}"
        )
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{key}: expected one of {', '.join(repr(a) for a in args)}, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{key}: expected {len(args)} items, got {len(value)}")
            return tuple(
                _convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
            )
        inner = args[0] if args else Any
        out = [_convert(inner, v, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {type(value).__name__}")
        return from_dict(tp, value, prefix=key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            raise ConfigError(
                f"{key}: expected one of {', '.join(repr(m.value) for m in tp)}, got {value!r}"
            ) from None
    if tp is Any:
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected float, got {type(value).__name__}")
        try:
            v = float(value)
        except OverflowError:  # an integer too large for a float
            raise ConfigError(f"{key}: number out of range") from None
        if not math.isfinite(v):  # TOML has nan and inf; no config field means either
            raise ConfigError(f"{key}: must be a finite number, got {value}")
        return v
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected int, got {type(value).__name__}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected bool, got {type(value).__name__}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected str, got {type(value).__name__}")
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise ConfigError(f"{key}: expected {_type_name(tp)}, got {type(value).__name__}")
    return value


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def from_dict(cls: type[T], data: dict[str, Any], prefix: str = "", base: Any = None) -> T:
    """Build dataclass ``cls`` from ``data``; missing keys take the defaults, unknown keys raise.

    A nested table only overrides the keys it names: the rest come from the enclosing field's own default
    (``base``; e.g. a training config whose default env differs from the env class's defaults), not from the
    nested class's defaults.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for k in data:
        if k not in fields:
            full = f"{prefix}.{k}" if prefix else k
            raise ConfigError(f"{full}: unknown key (allowed: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, value in data.items():
        full = f"{prefix}.{name}" if prefix else name
        sub = None
        if isinstance(value, dict):  # a nested table: overlay it on the enclosing field's default
            sub = getattr(base, name) if base is not None else _field_default(fields[name])
        if sub is not None and dataclasses.is_dataclass(sub) and dataclasses.is_dataclass(hints[name]):
            kwargs[name] = from_dict(hints[name], value, prefix=full, base=sub)
        else:
            kwargs[name] = _convert(hints[name], value, full)
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except ConfigError as e:  # raised by a __post_init__ check, which names its key locally
        raise ConfigError(f"{prefix}.{e}" if prefix else str(e)) from None
    except (TypeError, ValueError) as e:  # a __post_init__ check without a key name
        raise ConfigError(f"{prefix or cls.__name__}: {e}") from None


def replace_nested(obj: T, path: str, value: Any) -> T:
    """Return a copy of dataclass ``obj`` with the dotted field ``path`` set to ``value`` (re-validated)."""
    head, _, rest = path.partition(".")
    if not rest:
        return dataclasses.replace(obj, **{head: value})
    return dataclasses.replace(obj, **{head: replace_nested(getattr(obj, head), rest, value)})


def to_dict(obj: Any) -> dict[str, Any]:
    """Plain-dict form of a config dataclass (enums as values), suitable for TOML/JSON."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        return v

    return conv(obj)


def dumps_toml(obj: Any) -> str:
    """TOML text of a config dataclass that :func:`from_dict` reads back to an equal object (floats are
    written exactly; a field that is None is left out, which reads back as its default)."""
    import tomli_w

    def drop_none(d: Any) -> Any:
        if isinstance(d, dict):
            return {k: drop_none(v) for k, v in d.items() if v is not None}
        return d

    return tomli_w.dumps(drop_none(to_dict(obj)))


def load_toml(cls: type[T], path: str | Path) -> T:
    """Parse the TOML file at ``path`` into ``cls``; every failure is a one-line :class:`ConfigError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: cannot read ({e.__class__.__name__})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: malformed TOML ({e})") from None
    try:
        return from_dict(cls, data)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None


def documented(default: Any, help: str) -> Any:  # noqa: A002 - "help" reads best in the declarations
    """A dataclass field with its help text in ``metadata["help"]`` (every config field carries one).

    A dataclass default (a nested config) becomes a ``default_factory`` so frozen configs can nest.
    """
    if dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: default, metadata={"help": help})
    return dataclasses.field(default=default, metadata={"help": help})


def check(cond: bool, key: str, msg: str) -> None:
    """Raise a ConfigError naming ``key`` unless ``cond`` holds (for ``__post_init__`` validation)."""
    if not cond:
        raise ConfigError(f"{key}: {msg}")
