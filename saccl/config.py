"""Typed-dataclass configs: build them from plain dicts (YAML/JSON), write them back, override them.

One source of defaults: the dataclass. Files and CLIs only override it, and every mistake fails loudly
with the path of the offending field (``obstacles[1].size``), what was expected and what was given.

pydantic v2 validates: a field's type hint becomes a pydantic type (``convert``), with the scalars
stricter than pydantic's lax mode. A ``float`` takes ints and the strings ``"inf"``/``".inf"``/``"-inf"``,
never NaN, a bool or another string; an ``int`` takes integral floats such as ``3.0``, never a bool; a
``bool`` takes only a bool; ``str`` and ``pathlib.Path`` take only strings. Tuples and lists take lists,
tuples and 1-D arrays; unions, ``Literal``, enums, dicts and ``Optional`` are pydantic's own.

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
from pydantic import (
    AfterValidator,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainValidator,
    TypeAdapter,
    ValidationError,
    WrapValidator,
)
from typing_extensions import TypedDict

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


# ---------------------------------------------------------------------------------------------- scalars
# pydantic's lax mode reads "1.5" as a float, True as an int and "yes" as a bool; a config refuses all three,
# so the scalars have validators of their own and pydantic does the containers, unions and literals.
def _type_name(tp: Any) -> str:
    if tp is type(None) or tp is None:
        return "None"
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:
        return _type_name(tp.__origin__)
    if origin in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in args)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is not None:
        inner = ", ".join("..." if a is Ellipsis else _type_name(a) for a in args)
        return f"{origin.__name__}[{inner}]" if args else origin.__name__
    return getattr(tp, "__name__", str(tp))


def _wrong_type(tp: Any, value: Any) -> ConfigError:
    return ConfigError(f"expected {_type_name(tp)}, got {short(value)} ({type(value).__name__})")


def _float(value: Any) -> float:
    if isinstance(value, str) and value.strip().lower() in _INF_STRINGS:
        return _INF_STRINGS[value.strip().lower()]
    if isinstance(value, (bool, np.bool_, str)) or not isinstance(value, numbers.Real):
        raise _wrong_type(float, value)
    if math.isnan(value):
        raise ConfigError("expected float, got NaN (not allowed)")
    return float(value)


def _int(value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise _wrong_type(int, value)
    if isinstance(value, numbers.Integral) or (math.isfinite(value) and float(value).is_integer()):
        return int(value)
    raise _wrong_type(int, value)


def _bool(value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise _wrong_type(bool, value)


def _str(value: Any) -> str:
    if isinstance(value, str):
        return value
    raise _wrong_type(str, value)


def _path(value: Any) -> Path:
    if isinstance(value, (str, Path)):
        return Path(value)
    raise _wrong_type(Path, value)


_SCALARS = {float: _float, int: _int, bool: _bool, str: _str, Path: _path}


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


def _checked(checks: tuple[Check, ...], value: Any) -> Any:
    if value is None:
        return value
    if isinstance(value, (tuple, list)):
        items: Iterable[Any] = value
    else:
        items = value._config_items() if hasattr(value, "_config_items") else (value,)
    if not all(c.ok(v) for c in checks for v in items):
        raise ConfigError(f"must be {' and '.join(c.text for c in checks)}, got {short(value)}")
    return value


# ---------------------------------------------------------------------------------------------- types
@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls, include_extras=True)
    except NameError as err:
        raise TypeError(
            f"cannot resolve the type hints of {cls.__qualname__} ({err}); define it at module level"
        ) from err


@functools.cache
def _init_fields(cls: type) -> tuple[dataclasses.Field, ...]:
    return tuple(f for f in dataclasses.fields(cls) if f.init)


@functools.cache
def _field_adapters(cls: type) -> tuple[tuple[str, Any, TypeAdapter], ...]:
    """(name, its ``config_coerce`` or None, its adapter) per init field: what ``check_fields`` runs for every
    object built in Python, looked up once per class."""
    hints = _hints(cls)
    return tuple(
        (f.name, f.metadata.get("config_coerce"), _adapter(hints[f.name])) for f in _init_fields(cls)
    )


_BARE_ARGS = {tuple: (Any, ...), list: (Any,), dict: (Any, Any), Mapping: (Any, Any)}


def _pydantic_type(tp: Any) -> Any:
    """``tp`` with this module's scalar rules, checks and dataclass builder, for pydantic."""
    if tp is Any or tp is object:
        return Any
    if tp in _SCALARS:
        return Annotated[Any, PlainValidator(_SCALARS[tp])]
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return Annotated[Any, PlainValidator(functools.partial(_dataclass, tp))]
    origin = get_origin(tp) or tp
    args = get_args(tp) or _BARE_ARGS.get(origin, ())  # a bare tuple, list or dict (or tuple[()]): any items
    if origin is Annotated:
        checks = tuple(m for m in tp.__metadata__ if isinstance(m, Check))
        return Annotated[_pydantic_type(tp.__origin__), AfterValidator(functools.partial(_checked, checks))]
    if origin is Literal:
        return Annotated[Any, PlainValidator(functools.partial(_literal, tp))]
    if origin in (Union, types.UnionType):
        inner = Union[tuple(_pydantic_type(a) for a in args)]  # noqa: UP007 - built from a tuple
        if len([a for a in args if a is not type(None)]) == 1:
            return inner  # Optional[X]: X's own error
        return Annotated[
            inner, Field(union_mode="left_to_right"), WrapValidator(functools.partial(_union, tp))
        ]
    if origin in (tuple, list, dict, Mapping):
        inner = (dict if origin is Mapping else origin)[
            tuple(a if a is Ellipsis else _pydantic_type(a) for a in args)
        ]
        return Annotated[inner, WrapValidator(functools.partial(_container, tp, origin, args))]
    if origin is not tp:
        raise TypeError(f"unsupported config field type {tp!r}")
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return Annotated[Any, PlainValidator(functools.partial(_enum, tp))]
    if isinstance(tp, type):
        return Annotated[Any, PlainValidator(functools.partial(_instance, tp))]
    raise TypeError(f"unsupported config field type {tp!r}")


def _literal(tp: Any, value: Any) -> Any:
    if any(type(option) is type(value) and option == value for option in get_args(tp)):
        return value  # by type too: True is not 1
    raise ConfigError(f"expected {_type_name(tp)}, got {short(value)}")


def _enum(tp: type[enum.Enum], value: Any) -> Any:
    try:
        return value if isinstance(value, tp) else tp(value)
    except ValueError:
        raise ConfigError(
            f"expected one of {', '.join(repr(m.value) for m in tp)}, got {short(value)}"
        ) from None


def _instance(tp: type, value: Any) -> Any:
    if isinstance(value, tp):
        return value
    raise _wrong_type(tp, value)


def _union(tp: Any, value: Any, handler: Any) -> Any:
    if isinstance(value, Mapping):  # a mapping can only mean a dataclass: report that member's own error
        members = [m for m in get_args(tp) if dataclasses.is_dataclass(m) or get_origin(m) is dict]
        if len(members) == 1:
            return convert(members[0], value)
    try:
        return handler(value)
    except ValidationError:
        raise _wrong_type(tp, value) from None


def _container(tp: Any, origin: type, args: tuple, value: Any, handler: Any) -> Any:
    """The container's own shape (pydantic's lax mode would take a set, a generator or a 2-D array)."""
    if origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise _wrong_type(tp, value)
        return handler(value)
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(tp, value)
    if origin is tuple and args and args[-1] is not Ellipsis and len(value) != len(args):
        raise ConfigError(
            f"expected {_type_name(tp)} ({len(args)} items), got {len(value)} items: {short(value)}"
        )
    return handler(value)


def _adapter(tp: Any) -> TypeAdapter:
    return _adapter_of(tp, repr(tp))  # by repr too: int | float == float | int, but is tried in its order


@functools.cache
def _adapter_of(tp: Any, _: str) -> TypeAdapter:
    return TypeAdapter(_pydantic_type(tp), config=ConfigDict(arbitrary_types_allowed=True))


@functools.cache
def _fields_dict(cls: type) -> Any:
    """The fields of ``cls`` as a pydantic-validated TypedDict (only the keys given, defaults left to ``cls``)."""
    hints = _hints(cls)
    fields = {}
    for f in _init_fields(cls):
        tp = _pydantic_type(hints[f.name])
        if "config_coerce" in f.metadata:
            tp = Annotated[tp, BeforeValidator(f.metadata["config_coerce"])]
        fields[f.name] = tp
    out = TypedDict(cls.__name__, fields, total=False)  # type: ignore[misc]
    out.__pydantic_config__ = ConfigDict(extra="forbid", arbitrary_types_allowed=True)
    return TypeAdapter(out)


def _dataclass(cls: type, value: Any) -> Any:
    if isinstance(value, cls):
        return value
    hook = getattr(cls, "_config_input", None)
    if hook is not None:
        value = hook(value)
        if isinstance(value, cls):
            return value
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"expected a mapping for {cls.__name__}, got {short(value)} ({type(value).__name__})"
        )
    fields = _init_fields(cls)
    names = [f.name for f in fields]
    for key in value:
        if not isinstance(key, str):
            raise ConfigError(f"keys must be strings, got {short(key)}")
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"unknown key{hint}; valid keys for {cls.__name__}: {', '.join(names)}", key)
    missing = [
        f.name
        for f in fields
        if f.name not in value
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"missing required field(s) of {cls.__name__}: {', '.join(missing)}")
    try:
        kwargs = _fields_dict(cls).validate_python(value)
    except ValidationError as err:
        raise _config_error(err) from None
    return cls(**kwargs)


def _config_error(err: ValidationError, where: str = "") -> ConfigError:
    """pydantic's first error as a ConfigError with the path of the field (``obstacles[1].size``)."""
    first = err.errors(include_url=False)[0]
    path = where
    for part in first["loc"]:
        if isinstance(part, int):
            path = f"{path}[{part}]"
        elif "[" not in part:  # "function-plain[_float()]" and the like name a union's member
            path = join_path(path, part)
    cause = first.get("ctx", {}).get("error")
    if isinstance(cause, ConfigError):
        return ConfigError(cause.message, join_path(path, cause.path))
    if isinstance(cause, ValueError):
        return ConfigError(str(cause), path)
    given = first.get("input")
    return ConfigError(
        f"{first['msg'][0].lower()}{first['msg'][1:]}, got {short(given)} ({type(given).__name__})", path
    )


# ---------------------------------------------------------------------------------------------- from_dict
def convert(tp: Any, value: Any, where: str = "") -> Any:
    """Check and convert one plain value to the type ``tp`` (the rules of ``from_dict``)."""
    try:
        return _adapter(tp).validate_python(value)
    except ValidationError as err:
        raise _config_error(err, where) from None


def check_fields(obj: Any) -> None:
    """Convert and check every init field of the dataclass instance ``obj`` in place (its types and
    ``Annotated`` constraints, as ``from_dict`` does); use as ``__post_init__ = check_fields``."""
    for name, coerce, adapter in _field_adapters(type(obj)):
        try:
            value = adapter.validate_python(
                getattr(obj, name) if coerce is None else coerce(getattr(obj, name))
            )
        except ValidationError as err:
            raise _config_error(err, name) from None
        except ConfigError as err:  # from the coerce hook
            raise err.at(name) from None
        except ValueError as err:
            raise ConfigError(str(err), name) from None
        object.__setattr__(obj, name, value)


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
    return convert(cls, data, where)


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
    raise TypeError(f"cannot convert {type(value).__name__} to a plain config value: {short(value)}")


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
            raise ConfigError(f"invalid JSON: {short(str(err), 200)}", source=source) from None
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
    if path.is_dir():
        raise ConfigError("a folder, not a file", source=str(path))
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
                raise ConfigError(f"is {short(node)}, which has no field {part!r}; set it whole", parent)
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
