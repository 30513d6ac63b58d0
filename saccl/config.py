"""Typed-dataclass configs: build them from plain dicts (YAML/JSON), write them back, override them.

One source of defaults: the dataclass. Files and CLIs only override it, and every mistake fails loudly
with the path of the offending field (``obstacles[1].size``), what was expected and what was given.

Supported field types: ``float`` (ints accepted, and the strings ``"inf"``/``".inf"``/``"-inf"``; NaN is
rejected), ``int`` (integral floats such as ``3.0`` accepted; bools and fractional floats rejected),
``bool``, ``str``, ``pathlib.Path``, ``Literal[...]``, ``Optional[X]``/``X | None``, other unions (tried
in order; a mapping goes to the dataclass member), ``tuple[X, Y]``, ``tuple[X, ...]``, ``list[X]``,
``dict[K, V]``, enums (by value), ``Any``, and nested dataclasses.

Hooks a dataclass may define:

* ``@classmethod _config_input(cls, value) -> Mapping``: called on the raw input before anything else,
  e.g. to accept a shorthand (a scalar for a range) or to translate alternative keys. Raise
  ``ConfigError``/``ValueError`` for bad input.
* ``__post_init__`` validation: raise ``ConfigError(message, path="field")`` (or a plain ``ValueError``);
  ``from_dict`` re-raises it with the full path prefixed.

A field may carry ``metadata={"config_coerce": fn}``: ``fn(raw_value)`` runs before the type check.

Constraints are written once, next to the field, as ``typing.Annotated`` markers:
``size: Annotated[tuple[float, float], Gt(0), Finite]`` (or a shared alias such as ``PositiveFloat``).
``convert``/``from_dict`` check them after the type; a dataclass built in Python gets the same checks
from ``__post_init__ = check_fields`` (or by calling ``check_fields(self)`` first in its own). A marker
applies to a number, to every item of a tuple/list, and to both ends of a value with ``_config_items()``
(a ``Range``). Cross-field checks stay in ``__post_init__``.

``to_dict``/``to_json``/``write_json`` are the one plain-JSON writer: infinities become the strings
``"inf"``/``"-inf"`` (which strict JSON, YAML and ``from_dict`` all accept, so a round trip is exact) and
NaN becomes ``null`` (read back as "no value"). Floats keep ``repr`` precision.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import functools
import json
import math
import numbers
import re
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

import numpy as np

from saccl.errors import ConfigError, UserError, join_path
from saccl.safeio import (
    MAX_FILE_BYTES,
    atomic_write_text,
    parse_json_bounded,
    read_text_bounded,
    short,
)

__all__ = [
    "Check",
    "ConfigError",
    "Finite",
    "FiniteFloat",
    "Ge",
    "Gt",
    "In",
    "Le",
    "MuPerM",
    "NonEmpty",
    "NonNegativeFloat",
    "PositiveFloat",
    "check_fields",
    "field_doc",
    "field_docs",
    "UserError",
    "convert",
    "from_dict",
    "load_file",
    "override",
    "required_in_files",
    "parse_overrides",
    "save_file",
    "to_dict",
    "to_json",
    "to_plain",
    "write_json",
]

T = TypeVar("T")

_SUFFIXES = (".yaml", ".yml", ".json")
_INF_STRINGS = {
    "inf": math.inf,
    ".inf": math.inf,
    "+inf": math.inf,
    "+.inf": math.inf,
    "infinity": math.inf,
    "-inf": -math.inf,
    "-.inf": -math.inf,
    "-infinity": -math.inf,
}


# ---------------------------------------------------------------------------------------------- errors
# ConfigError, UserError and join_path live in saccl.errors (below saccl.safeio, which raises them too).


def _short_repr(value: Any, limit: int = 80) -> str:
    """A bounded repr (never renders the whole value: a huge or alias-expanded one would take minutes)."""

    return short(value, limit)


def _type_name(tp: Any) -> str:
    if tp is type(None) or tp is None:
        return "None"
    if tp is Any:
        return "Any"
    origin = get_origin(tp)
    args = get_args(tp)
    if origin is Annotated:
        return _type_name(tp.__origin__)
    if origin in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in args)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is not None:
        name = getattr(origin, "__name__", str(origin))
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            return f"tuple[{_type_name(args[0])}, ...]"
        return f"{name}[{', '.join(_type_name(a) for a in args)}]" if args else name
    return getattr(tp, "__name__", str(tp))


def _wrong_type(tp: Any, value: Any, path: str) -> ConfigError:
    return ConfigError(f"expected {_type_name(tp)}, got {_short_repr(value)} ({type(value).__name__})", path)


# ---------------------------------------------------------------------------------------------- constraints
class Check:
    """A constraint marker for ``Annotated[T, ...]``: ``ok(item)`` must hold for every item of the value;
    ``text`` completes "must be ..." in the error message."""

    __slots__ = ("ok", "text")

    def __init__(self, ok: Any, text: str) -> None:
        self.ok = ok
        self.text = text

    def __repr__(self) -> str:
        return f"Check({self.text!r})"


def Ge(limit: float) -> Check:  # noqa: N802 - reads as a type-level marker
    return Check(lambda v: v >= limit, f">= {limit:g}")


def Gt(limit: float) -> Check:  # noqa: N802
    return Check(lambda v: v > limit, f"> {limit:g}")


def Le(limit: float) -> Check:  # noqa: N802
    return Check(lambda v: v <= limit, f"<= {limit:g}")


def In(*values: Any) -> Check:  # noqa: N802
    """One of ``values``."""
    return Check(lambda v: v in values, "one of " + ", ".join(repr(v) for v in values))


Finite = Check(math.isfinite, "finite")
NonEmpty = Check(lambda v: bool(v.strip()), "non-empty")

FiniteFloat = Annotated[float, Finite]
PositiveFloat = Annotated[float, Gt(0), Finite]
NonNegativeFloat = Annotated[float, Ge(0), Finite]
UnitInterval = Annotated[float, Ge(0), Le(1)]
MuPerM = Annotated[float, Ge(0)]
"""A linear attenuation coefficient, m^-1; ``inf`` blocks fully."""


def _items(value: Any) -> Iterable[Any]:
    if isinstance(value, (tuple, list)):
        return value
    items = getattr(value, "_config_items", None)
    return items() if items is not None else (value,)


def _apply_checks(checks: tuple[Check, ...], value: Any, where: str) -> None:
    items = _items(value)
    if not all(c.ok(v) for c in checks for v in items):
        text = " and ".join(c.text for c in checks)
        raise ConfigError(f"must be {text}, got {_short_repr(value)}", where)


def check_fields(obj: Any) -> None:
    """Convert and check every init field of the dataclass instance ``obj`` in place (its types and
    ``Annotated`` constraints, as ``from_dict`` does); use as ``__post_init__ = check_fields``."""
    for f, tp in _field_types(type(obj)):
        object.__setattr__(obj, f.name, convert(tp, _coerced(f, getattr(obj, f.name), f.name), f.name))


@functools.cache
def _field_types(cls: type) -> tuple[tuple[dataclasses.Field, Any], ...]:
    hints = _hints(cls)
    return tuple((f, hints[f.name]) for f in _init_fields(cls))


@functools.cache
def _annotated(tp: Any) -> tuple[Any, tuple[Check, ...]]:
    return tp.__origin__, tuple(m for m in tp.__metadata__ if isinstance(m, Check))


@functools.cache
def _all_float(tp: Any) -> bool:
    return all(a is float for a in get_args(tp))


def _coerced(f: dataclasses.Field, raw: Any, path: str) -> Any:
    coerce = f.metadata.get("config_coerce")
    if coerce is None:
        return raw
    try:
        return coerce(raw)
    except ConfigError as err:
        raise err.at(path) from None
    except ValueError as err:
        raise ConfigError(str(err), path) from err


# ---------------------------------------------------------------------------------------------- from_dict
@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls, include_extras=True)
    except NameError as err:
        raise TypeError(
            f"cannot resolve the type hints of {cls.__qualname__} ({err}); define it at module level"
        ) from err


def _init_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.init]


def convert(tp: Any, value: Any, where: str = "") -> Any:
    """Check and convert one plain value to the type ``tp`` (the rules of ``from_dict``)."""
    if tp is float and type(value) is float and value == value:
        return value  # fast path: sampling builds many objects
    if tp is Any or tp is object:
        return value
    if tp is type(None) or tp is None:
        if value is None:
            return None
        raise _wrong_type(None, value, where)
    origin = get_origin(tp)
    if origin is Annotated:
        base, checks = _annotated(tp)
        out = convert(base, value, where)
        if out is not None:
            _apply_checks(checks, out, where)
        return out
    if origin in (Union, types.UnionType):
        return _convert_union(tp, value, where)
    if origin is Literal:
        for option in get_args(tp):
            if type(option) is type(value) and option == value:
                return value
        raise ConfigError(f"expected {_type_name(tp)}, got {_short_repr(value)}", where)
    if origin is tuple:
        return _convert_tuple(tp, value, where)
    if origin is list:
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = value.tolist()
        if isinstance(value, (list, tuple)):
            (item_tp,) = get_args(tp) or (Any,)
            return [convert(item_tp, v, f"{where}[{i}]") for i, v in enumerate(value)]
        raise _wrong_type(tp, value, where)
    if origin is dict:
        if isinstance(value, Mapping):
            key_tp, val_tp = get_args(tp) or (Any, Any)
            return {
                convert(key_tp, k, where): convert(val_tp, v, join_path(where, str(k)))
                for k, v in value.items()
            }
        raise _wrong_type(tp, value, where)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _convert_dataclass(tp, value, where)
    if tp is bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise _wrong_type(tp, value, where)
    if tp is int:
        return _convert_int(value, where)
    if tp is float:
        return _convert_float(value, where)
    if tp is str:
        if isinstance(value, str):
            return value
        raise _wrong_type(tp, value, where)
    if tp is Path:
        if isinstance(value, (str, Path)):
            return Path(value)
        raise _wrong_type(tp, value, where)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        if isinstance(value, tp):
            return value
        try:
            return tp(value)
        except ValueError:
            valid = ", ".join(repr(m.value) for m in tp)
            raise ConfigError(f"expected one of {valid}, got {_short_repr(value)}", where) from None
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise _wrong_type(tp, value, where)
    raise TypeError(f"{where or 'config'}: unsupported field type {tp!r}")


def _convert_int(value: Any, where: str) -> int:
    if isinstance(value, (bool, np.bool_)):
        raise _wrong_type(int, value, where)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
        return int(value)
    raise _wrong_type(int, value, where)


def _convert_float(value: Any, where: str) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise _wrong_type(float, value, where)
    if isinstance(value, str):
        key = value.strip().lower()
        if key in _INF_STRINGS:
            return _INF_STRINGS[key]
        raise _wrong_type(float, value, where)
    if isinstance(value, numbers.Real):
        out = float(value)
        if math.isnan(out):
            raise ConfigError("expected float, got NaN (not allowed)", where)
        return out
    raise _wrong_type(float, value, where)


def _convert_tuple(tp: Any, value: Any, where: str) -> tuple:
    if type(value) is tuple and _all_float(tp) and len(value) == len(get_args(tp)):
        if all(type(v) is float and v == v for v in value):
            return value  # fast path: a tuple of plain floats
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(tp, value, where)
    args = get_args(tp)
    if not args:
        return tuple(value)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(
            f"expected {_type_name(tp)} ({len(args)} items), got {len(value)} items: {_short_repr(value)}",
            where,
        )
    return tuple(convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))


def _convert_union(tp: Any, value: Any, where: str) -> Any:
    members = get_args(tp)
    if value is None:
        if type(None) in members:
            return None
        raise _wrong_type(tp, value, where)
    members = tuple(m for m in members if m is not type(None))
    if len(members) == 1:
        return convert(members[0], value, where)
    if isinstance(value, Mapping):
        # A mapping can only mean a dataclass (or a dict): report that member's own, precise error.
        mapping_members = [m for m in members if dataclasses.is_dataclass(m) or get_origin(m) is dict]
        if len(mapping_members) == 1:
            return convert(mapping_members[0], value, where)
    for member in members:
        try:
            return convert(member, value, where)
        except ConfigError:
            continue
    raise _wrong_type(tp, value, where)


def _convert_dataclass(cls: type, value: Any, where: str) -> Any:
    if isinstance(value, cls):
        return value
    hook = getattr(cls, "_config_input", None)
    if hook is not None:
        try:
            value = hook(value)
        except ConfigError as err:
            raise err.at(where) from None
        except ValueError as err:
            raise ConfigError(str(err), where) from err
        if isinstance(value, cls):
            return value
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"expected a mapping for {cls.__name__}, got {_short_repr(value)} ({type(value).__name__})", where
        )
    return _build(cls, value, where)


def _build(cls: type, data: Mapping, where: str) -> Any:
    fields = _init_fields(cls)
    names = [f.name for f in fields]
    for key in data:
        if not isinstance(key, str):
            raise ConfigError(f"keys must be strings, got {_short_repr(key)}", where)
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(
                f"unknown key{hint}; valid keys for {cls.__name__}: {', '.join(names)}", join_path(where, key)
            )
    missing = [
        f.name
        for f in fields
        if f.name not in data
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"missing required field(s) of {cls.__name__}: {', '.join(missing)}", where)
    hints = _hints(cls)
    kwargs = {}
    for f in fields:
        if f.name not in data:
            continue
        path = join_path(where, f.name)
        kwargs[f.name] = convert(hints[f.name], _coerced(f, data[f.name], path), path)
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise err.at(where) from None
    except ValueError as err:
        raise ConfigError(str(err), where) from err


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (the string literal on the line after it), one line."""
    import ast
    import inspect
    import textwrap

    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    out = {}
    for node, after in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(after, ast.Expr) and isinstance(getattr(after, "value", None), ast.Constant):
                if isinstance(after.value.value, str):
                    out[node.target.id] = " ".join(after.value.value.split())
    return out


def field_doc(cls: type, dotted: str) -> str:
    """The docstring of the field ``dotted`` (``"eval.target_success"``) of the nested dataclass ``cls``."""
    *parents, last = dotted.split(".")
    for part in parents:
        cls = type(getattr(cls(), part))
    return field_docs(cls).get(last, "")


def required_in_files(cls: type) -> tuple[str, ...]:
    """The init fields of ``cls`` a file that replays it exactly must state: all but those marked
    ``field(..., metadata={"optional_in_files": True})`` (provenance, labels)."""
    return tuple(f.name for f in _init_fields(cls) if not f.metadata.get("optional_in_files"))


def from_dict(cls: type[T], data: Mapping[str, Any], where: str = "") -> T:
    """Build the dataclass ``cls`` (nested, usually frozen) from a plain mapping, checking every field.

    Args:
        cls: a dataclass type.
        data: the plain mapping (as loaded from YAML/JSON).
        where: path prefix for error messages (e.g. ``"env"`` when ``data`` is a sub-section).

    Raises:
        ConfigError: unknown key, missing field, wrong type, or a failed ``__post_init__`` check; the
            message names the full path of the field.
    """
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"from_dict needs a dataclass type, got {cls!r}")
    return _convert_dataclass(cls, data, where)


# ---------------------------------------------------------------------------------------------- to_dict
def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in _init_fields(type(value))}
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, enum.Enum):
        return _plain(value.value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        out = float(value)
        if math.isinf(out):
            return "inf" if out > 0 else "-inf"
        return None if math.isnan(out) else out
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and getattr(value, "ndim", None) == 0:  # a 0-d tensor
        return _plain(value.item())
    raise TypeError(f"cannot convert {type(value).__name__} to a plain config value: {_short_repr(value)}")


def to_json(obj: Any, indent: int | None = 2, **dumps_kwargs: Any) -> str:
    """``obj`` (a dataclass, mapping, list, number...) as strict JSON text: the one writer of plain JSON.

    Infinities become ``"inf"``/``"-inf"`` (read back by ``from_dict`` and ``convert(float, ...)``), NaN
    becomes ``null``, tuples and arrays lists, numpy scalars and 0-d tensors numbers, paths strings.
    """
    return json.dumps(_plain(obj), indent=indent, allow_nan=False, **dumps_kwargs)


def write_json(obj: Any, path: str | Path, indent: int | None = 2) -> Path:
    """Write ``to_json(obj)`` (plus a newline) to ``path`` atomically; the parent folder is created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, to_json(obj, indent) + "\n")
    return path


def to_dict(obj: Any) -> dict[str, Any]:
    """A dataclass instance as a plain dict: tuples become lists, infinities the strings ``"inf"``/``"-inf"``.

    The result is safe for strict JSON and YAML, and ``from_dict(type(obj), to_dict(obj)) == obj``.
    """
    if not (dataclasses.is_dataclass(obj) and not isinstance(obj, type)):
        raise TypeError(f"to_dict needs a dataclass instance, got {type(obj).__name__}")
    return _plain(obj)


def to_plain(value: Any) -> Any:
    """Any config-like value as plain JSON/YAML data, by the rules of ``to_json``."""
    return _plain(value)


# ---------------------------------------------------------------------------------------------- files
def _json_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _parse_text(text: str, suffix: str, source: str) -> Any:
    if suffix == ".json":
        try:
            return parse_json_bounded(text, source, object_pairs_hook=_json_pairs)
        except ConfigError:
            raise
        except ValueError as err:  # pragma: no cover - parse_json_bounded maps these
            raise ConfigError(f"invalid JSON: {_short_repr(str(err), 200)}", source=source) from None
    from saccl import yamlio

    return yamlio.parse_bounded(text, source)


def load_file(path: str | Path, max_bytes: int | None = None) -> dict[str, Any]:
    """Read a ``.yaml``/``.yml``/``.json`` file whose top level is a mapping.

    The file is bounded before it is parsed (``saccl.safeio``): at most ``max_bytes`` (default
    ``MAX_FILE_BYTES``), ``MAX_DEPTH`` levels of nesting, and ``MAX_NODES`` values after YAML aliases.

    Raises:
        ConfigError: naming the file (and the line, where the parser gives one) if it is missing,
            unreadable, malformed, has duplicate keys, or its top level is not a mapping.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        raise ConfigError(
            f"unsupported file type {path.suffix!r}; use one of {', '.join(_SUFFIXES)}", source=str(path)
        )
    text = read_text_bounded(path, MAX_FILE_BYTES if max_bytes is None else max_bytes)
    data = _parse_text(text, suffix, str(path))
    if data is None:
        raise ConfigError("empty file; the top level must be a mapping", source=str(path))
    if not isinstance(data, dict):
        raise ConfigError(f"the top level must be a mapping, got {type(data).__name__}", source=str(path))
    return data


def save_file(obj: Any, path: str | Path) -> Path:
    """Write a dataclass instance (via ``to_dict``) or a plain mapping as YAML or JSON, by suffix."""
    path = Path(path)
    data = to_dict(obj) if dataclasses.is_dataclass(obj) else _plain(obj)
    suffix = path.suffix.lower()
    if suffix == ".json":
        text = to_json(data) + "\n"
    elif suffix in (".yaml", ".yml"):
        from saccl import yamlio

        text = yamlio.dump(data)
    else:
        raise ConfigError(
            f"unsupported file type {path.suffix!r}; use one of {', '.join(_SUFFIXES)}", source=str(path)
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)  # a temporary sibling and a rename: never a half-written file
    return path


# ---------------------------------------------------------------------------------------------- overrides
_PART_RE = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _split_dotted(key: str) -> list[str | int]:
    """``"obstacles[1].size"`` and ``"obstacles.1.size"`` -> ``["obstacles", 1, "size"]``."""
    parts: list[str | int] = []
    pos = 0
    for m in _PART_RE.finditer(key):
        gap = key[pos : m.start()]
        if gap not in ("", "."):
            raise ConfigError(f"malformed override key {key!r}")
        name, index = m.groups()
        parts.append(int(index) if index is not None else (int(name) if name.isdigit() else name))
        pos = m.end()
    if not parts or key[pos:] != "":
        raise ConfigError(f"malformed override key {key!r}")
    return parts


def _fmt_parts(parts: Iterable[str | int]) -> str:
    out = ""
    for p in parts:
        out = f"{out}[{p}]" if isinstance(p, int) else join_path(out, p)
    return out


def override(obj: T, dotted: Mapping[str, Any]) -> T:
    """A copy of the dataclass ``obj`` with dotted-path overrides, validated like ``from_dict``.

    ``override(cfg, {"sac.lr": 1e-3, "obstacles[0].mu_per_m": 20.0})``; list items are addressed as
    ``name[i]`` or ``name.i``. Values may be plain values or dataclass instances. ``obj`` is unchanged.

    Raises:
        ConfigError: an unknown key anywhere on the path (listing the valid keys), an index out of
            range, or a value that fails validation.
    """
    data = to_dict(obj)
    for key, value in dotted.items():
        if _holds_nan(value):  # plain data writes NaN as null: say what was given
            raise ConfigError("expected a number, got NaN (not allowed)", key)
        parts = _split_dotted(key)
        node: Any = data
        for depth, part in enumerate(parts):
            here = _fmt_parts(parts[: depth + 1])
            last = depth == len(parts) - 1
            if isinstance(node, dict):
                if part not in node:
                    raise ConfigError(f"unknown key; valid keys: {', '.join(node)}", here)
                if last:
                    node[part] = _plain(value)
                else:
                    node = node[part]
            elif isinstance(node, list):
                if not isinstance(part, int) or not 0 <= part < len(node):
                    raise ConfigError(f"expected an index in [0, {len(node)}), got {part!r}", here)
                if last:
                    node[part] = _plain(value)
                else:
                    node = node[part]
            else:
                parent = _fmt_parts(parts[:depth])
                raise ConfigError(
                    f"is {_short_repr(node)}, which has no field {part!r}; set it whole", parent
                )
    return from_dict(type(obj), data)


def _holds_nan(value: Any) -> bool:
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return math.isnan(float(value))
    if isinstance(value, (list, tuple)):
        return any(_holds_nan(v) for v in value)
    if isinstance(value, Mapping):
        return any(_holds_nan(v) for v in value.values())
    return False


def _parse_override_value(text: str) -> Any:
    from saccl import yamlio

    try:
        return yamlio.parse_bounded(text, "--set")
    except ConfigError as err:
        if "invalid YAML" in err.message:
            return text  # not YAML: the value is the string itself
        raise


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Parse CLI overrides ``["sac.lr=1e-3", "name=run1", "arena=[10, 10]"]`` into a dict for ``override``.

    Values are read as YAML (so ``[1, 2]``, ``true``, ``null`` and ``inf`` work); a value that YAML
    leaves a string but ``float()`` reads (``1e-3``) becomes a float.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"expected KEY=VALUE, got {item!r}")
        value = _parse_override_value(text) if text.strip() else ""
        if isinstance(value, str):
            key_l = value.strip().lower()
            if key_l in _INF_STRINGS:
                value = _INF_STRINGS[key_l]
            else:
                try:
                    value = float(value)
                except ValueError:
                    pass
        out[key.strip()] = value
    return out
