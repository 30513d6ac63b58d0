"""saccl.config: typed dataclasses from plain dicts and files, back to dicts, and dotted overrides."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from saccl.config import (
    ConfigError,
    Finite,
    Gt,
    In,
    Le,
    MuPerM,
    check_fields,
    convert,
    from_dict,
    load_file,
    override,
    parse_overrides,
    save_file,
    to_dict,
    to_json,
    write_json,
)


# ---------------------------------------------------------------------------------------------- fixtures
@dataclass(frozen=True)
class Inner:
    x: float
    n: int = 1

    def __post_init__(self) -> None:
        if self.x < 0:
            raise ConfigError(f"must be >= 0, got {self.x}", "x")


@dataclass(frozen=True)
class Span:
    lo: float
    hi: float

    @classmethod
    def _config_input(cls, value):
        return {"lo": value, "hi": value} if isinstance(value, (int, float)) else value


@dataclass(frozen=True)
class Outer:
    name: str
    rate: float = 0.5
    steps: int = 10
    flag: bool = False
    mode: Literal["a", "b"] = "a"
    limit: float | None = None
    pair: tuple[float, float] = (0.0, 1.0)
    items: tuple[Inner, ...] = ()
    inner: Inner = Inner(1.0)
    maybe_inner: Inner | None = None
    either: Inner | float = 0.0
    span: Span = Span(0.0, 0.0)
    tags: list[str] = field(default_factory=list)
    extra: dict[str, int] = field(default_factory=dict)
    path: Path = Path("runs")


@dataclass(frozen=True)
class Plain:
    value: float


@dataclass(frozen=True)
class Checked:
    a: int

    def __post_init__(self) -> None:
        if self.a > 2:
            raise ValueError("a too big")


@dataclass(frozen=True)
class Holder:
    c: Checked


FULL = {
    "name": "full",
    "rate": 0.25,
    "steps": 3,
    "flag": True,
    "mode": "b",
    "limit": "inf",
    "pair": [1.5, -2.0],
    "items": [{"x": 1.0, "n": 2}, {"x": 2.5, "n": 3}],
    "inner": {"x": 3.0, "n": 4},
    "maybe_inner": {"x": 0.0, "n": 0},
    "either": {"x": 7.0, "n": 1},
    "span": {"lo": 1.0, "hi": 2.0},
    "tags": ["p", "q"],
    "extra": {"k": 1},
    "path": "out/run",
}


def err(fn, *args) -> str:
    with pytest.raises(ConfigError) as info:
        fn(*args)
    return str(info.value)


# ---------------------------------------------------------------------------------------------- round trips
def test_round_trip_every_type():
    obj = from_dict(Outer, FULL)
    assert obj.limit == math.inf and obj.pair == (1.5, -2.0) and obj.items[1] == Inner(2.5, 3)
    assert isinstance(obj.either, Inner) and obj.path == Path("out/run")
    assert to_dict(obj) == FULL
    assert from_dict(Outer, to_dict(obj)) == obj


def test_defaults_fill_in_and_survive_a_round_trip():
    obj = from_dict(Outer, {"name": "n"})
    assert obj == Outer(name="n")
    assert from_dict(Outer, to_dict(obj)) == obj


@pytest.mark.parametrize("fmt", ["json", "yaml"])
def test_text_round_trip_with_infinity(fmt):
    obj = from_dict(Outer, {"name": "i", "limit": float("inf"), "rate": -math.inf, "pair": [0.1, 1 / 3]})
    data = to_dict(obj)
    assert data["limit"] == "inf" and data["rate"] == "-inf"
    text = json.dumps(data, allow_nan=False) if fmt == "json" else yaml.safe_dump(data)
    back = json.loads(text) if fmt == "json" else yaml.safe_load(text)
    assert from_dict(Outer, back) == obj


@given(st.floats(allow_nan=False), st.floats(allow_nan=False, allow_infinity=False))
def test_float_text_round_trip_is_exact(a, b):
    obj = Outer(name="h", rate=a, pair=(b, a))
    data = to_dict(obj)
    assert from_dict(Outer, json.loads(json.dumps(data, allow_nan=False))) == obj
    assert from_dict(Outer, yaml.safe_load(yaml.safe_dump(data))) == obj


def test_save_file_and_load_file_round_trip(tmp_path):
    obj = from_dict(Outer, FULL)
    for name in ("c.yaml", "c.yml", "c.json"):
        path = save_file(obj, tmp_path / name)
        assert from_dict(Outer, load_file(path)) == obj


# ---------------------------------------------------------------------------------------------- scalar types
@pytest.mark.parametrize(
    "value, expected",
    [
        (2, 2.0),
        (0.5, 0.5),
        ("inf", math.inf),
        (".inf", math.inf),
        ("-inf", -math.inf),
        ("-.inf", -math.inf),
        ("Infinity", math.inf),
    ],
)
def test_float_accepts(value, expected):
    assert convert(float, value) == expected and type(convert(float, value)) is float


@pytest.mark.parametrize("value", [True, "1.0", "abc", None, [1.0], float("nan")])
def test_float_rejects(value):
    msg = err(convert, float, value, "rate")
    assert msg.startswith("rate: ") and ("float" in msg)


def test_int_accepts_integral_floats_only():
    assert convert(int, 3) == 3 and convert(int, 3.0) == 3 and type(convert(int, 3.0)) is int
    for bad in (3.5, True, "3", float("inf")):
        assert "steps: expected int" in err(convert, int, bad, "steps")


def test_bool_str_literal_optional():
    assert convert(bool, False) is False
    assert "expected bool, got 1" in err(convert, bool, 1, "flag")
    assert "expected str, got 3" in err(convert, str, 3, "name")
    assert convert(Literal["a", "b"], "b") == "b"
    msg = err(convert, Literal["a", "b"], "c", "mode")
    assert "mode" in msg and "'a'" in msg and "'b'" in msg and "'c'" in msg
    assert "expected one of 1" in err(convert, Literal[1, 2], True)  # bool is not the int literal 1
    assert convert(float | None, None) is None and convert(float | None, 1) == 1.0


def test_tuples():
    assert convert(tuple[float, float], [1, 2]) == (1.0, 2.0)
    msg = err(convert, tuple[float, float], [1, 2, 3], "pair")
    assert msg.startswith("pair: ") and "2 items" in msg and "3 items" in msg
    assert convert(tuple[int, ...], [1, 2, 3]) == (1, 2, 3)
    assert "pair[1]: expected float, got 'x'" in err(convert, tuple[float, float], [1, "x"], "pair")
    assert "expected tuple[float, float]" in err(convert, tuple[float, float], "ab", "pair")


def test_union_of_dataclass_and_number():
    assert from_dict(Outer, {"name": "u", "either": 2}).either == 2.0
    assert from_dict(Outer, {"name": "u", "either": {"x": 2}}).either == Inner(2.0)
    # a mapping goes to the dataclass member, and its own precise error is reported
    assert "either.y: unknown key" in err(from_dict, Outer, {"name": "u", "either": {"x": 1, "y": 2}})
    assert "either: expected Inner | float" in err(from_dict, Outer, {"name": "u", "either": "big"})


def test_config_input_hook():
    assert from_dict(Outer, {"name": "s", "span": 3}).span == Span(3.0, 3.0)
    assert from_dict(Outer, {"name": "s", "span": {"lo": 1, "hi": 2}}).span == Span(1.0, 2.0)


# ---------------------------------------------------------------------------------------------- errors
def test_unknown_key_names_full_path_and_valid_keys():
    data = dict(FULL, items=[{"x": 1.0}, {"x": 2.0, "nn": 3}])
    msg = err(from_dict, Outer, data)
    assert msg.startswith("items[1].nn: unknown key") and "did you mean 'n'" in msg
    assert "valid keys for Inner: x, n" in msg


def test_unknown_top_level_key():
    msg = err(from_dict, Outer, {"name": "n", "rte": 1.0})
    assert msg.startswith("rte: unknown key (did you mean 'rate'?)") and "name, rate, steps" in msg


def test_missing_required_fields_are_named():
    assert "missing required field(s) of Outer: name" in err(from_dict, Outer, {})
    assert err(from_dict, Outer, {"name": "n", "items": [{"n": 1}]}).startswith(
        "items[0]: missing required field(s) of Inner: x"
    )


def test_wrong_type_names_path_expected_and_value():
    msg = err(from_dict, Outer, {"name": "n", "inner": {"x": "three"}})
    assert msg == "inner.x: expected float, got 'three' (str)"
    msg = err(from_dict, Outer, {"name": "n", "items": {"x": 1}})
    assert msg.startswith("items: expected tuple[Inner, ...]")
    assert "inner: expected a mapping for Inner, got 5 (int)" in err(
        from_dict, Outer, {"name": "n", "inner": 5}
    )


def test_post_init_error_gets_path_prefix():
    msg = err(from_dict, Outer, {"name": "n", "items": [{"x": 1.0}, {"x": -1.0}]})
    assert msg == "items[1].x: must be >= 0, got -1.0"
    assert err(from_dict, Outer, {"name": "n", "inner": {"x": -2}}, "cfg").startswith(
        "cfg.inner.x: must be >= 0"
    )


def test_plain_value_error_in_post_init_is_wrapped():
    with pytest.raises(ConfigError, match=r"^c: a too big$"):
        from_dict(Holder, {"c": {"a": 3}})


def test_from_dict_needs_a_dataclass_and_a_mapping():
    with pytest.raises(TypeError):
        from_dict(int, {})
    assert "expected a mapping for Plain" in err(from_dict, Plain, [1.0])
    with pytest.raises(TypeError):
        to_dict({"a": 1})


def test_config_error_is_a_value_error_with_parts():
    e = ConfigError("bad", "a.b", "f.yaml")
    assert isinstance(e, ValueError) and str(e) == "f.yaml: a.b: bad"
    assert str(e.at("top")) == "f.yaml: top.a.b: bad" and str(ConfigError("x", "[1]").at("l")) == "l[1]: x"


# ---------------------------------------------------------------------------------------------- files
def test_load_file_missing(tmp_path):
    path = tmp_path / "nope.yaml"
    assert err(load_file, path) == f"{path}: no such file"


def test_load_file_malformed_yaml_names_file_and_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nrate: [1, 2\nsteps: 3\n")
    msg = err(load_file, path)
    assert msg.startswith(f"{path}: line ") and "invalid YAML" in msg


def test_load_file_malformed_json_names_file_and_line(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{\n  "name": "x",\n  "rate": ,\n}\n')
    assert err(load_file, path).startswith(f"{path}: line 3, column 11: invalid JSON")


@pytest.mark.parametrize("suffix, text", [(".yaml", "a: 1\na: 2\n"), (".json", '{"a": 1, "a": 2}')])
def test_load_file_rejects_duplicate_keys(tmp_path, suffix, text):
    path = tmp_path / f"dup{suffix}"
    path.write_text(text)
    msg = err(load_file, path)
    assert str(path) in msg and "duplicate key 'a'" in msg


@pytest.mark.parametrize("text, what", [("- 1\n- 2\n", "list"), ("3\n", "int"), ("", "empty")])
def test_load_file_top_level_must_be_a_mapping(tmp_path, text, what):
    path = tmp_path / "top.yaml"
    path.write_text(text)
    msg = err(load_file, path)
    assert msg.startswith(str(path)) and "mapping" in msg and what in msg


def test_load_file_unsupported_suffix(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("a = 1")
    assert "unsupported file type '.toml'" in err(load_file, path)


def test_yaml_reads_exponent_floats_as_floats(tmp_path):
    path = tmp_path / "e.yaml"
    path.write_text("a: 1e-3\nb: 2E5\nc: .inf\nd: 10\ne: 1.5\n")
    assert load_file(path) == {"a": 1e-3, "b": 2e5, "c": math.inf, "d": 10, "e": 1.5}


# ---------------------------------------------------------------------------------------------- overrides
def test_override_nested_and_indexed():
    obj = from_dict(Outer, FULL)
    new = override(obj, {"rate": 1e-3, "inner.n": 9, "items[1].x": 4.0, "items.0.n": 7, "pair": (3, 4)})
    assert new.rate == 1e-3 and new.inner.n == 9 and new.items[1].x == 4.0 and new.items[0].n == 7
    assert new.pair == (3.0, 4.0)
    assert obj == from_dict(Outer, FULL)  # unchanged


def test_override_whole_sub_config_with_instance():
    new = override(Outer(name="n"), {"inner": Inner(5.0, 2), "maybe_inner": {"x": 1.0}})
    assert new.inner == Inner(5.0, 2) and new.maybe_inner == Inner(1.0)


def test_override_errors_name_the_path():
    obj = Outer(name="n")
    msg = err(override, obj, {"inner.m": 1})
    assert msg.startswith("inner.m: unknown key") and "x, n" in msg
    assert err(override, obj, {"inner.x": -1.0}).startswith("inner.x: must be >= 0")
    assert err(override, obj, {"steps": 2.5}).startswith("steps: expected int")
    assert "expected an index" in err(override, from_dict(Outer, FULL), {"items[5].x": 1.0})
    assert err(override, obj, {"maybe_inner.x": 1.0}).startswith("maybe_inner: is None")
    assert "malformed override key" in err(override, obj, {"a..b": 1})


def test_parse_overrides():
    parsed = parse_overrides(
        ["rate=1e-3", "name=run1", "pair=[1, 2]", "flag=true", "limit=inf", "maybe_inner=null"]
    )
    assert parsed == {
        "rate": 1e-3,
        "name": "run1",
        "pair": [1, 2],
        "flag": True,
        "limit": math.inf,
        "maybe_inner": None,
    }
    new = override(Outer(name="n"), parsed)
    assert new.rate == 1e-3 and new.name == "run1" and new.pair == (1.0, 2.0) and new.flag is True
    assert "expected KEY=VALUE" in err(parse_overrides, ["rate"])


# ---------------------------------------------------------------------------------------------- constraints
@dataclass(frozen=True)
class Bounded:
    rate: Annotated[float, Gt(0), Le(100)] = 1.0
    mu: MuPerM = 0.0
    sides: Annotated[tuple[float, float], Gt(0), Finite] = (1.0, 1.0)
    mode: Annotated[str, In("a", "b")] = "a"

    __post_init__ = check_fields


@dataclass(frozen=True)
class HoldsBounded:
    items: tuple[Bounded, ...] = ()


def test_constraint_is_enforced_from_a_file_and_from_python(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("items:\n  - {rate: 5}\n  - {rate: 500}\n")
    with pytest.raises(ConfigError) as info:
        from_dict(HoldsBounded, load_file(path))
    assert info.value.path == "items[1].rate"
    assert str(info.value) == "items[1].rate: must be > 0 and <= 100, got 500.0"
    with pytest.raises(ConfigError, match=r"^rate: must be > 0 and <= 100, got 500"):
        Bounded(rate=500)
    with pytest.raises(ConfigError, match=r"^mu: must be >= 0, got -1.0"):
        Bounded(mu=-1)
    assert Bounded(mu="inf").mu == math.inf  # MuPerM allows a full block
    with pytest.raises(ConfigError, match=r"^sides: must be > 0 and finite"):
        Bounded(sides=(1.0, math.inf))
    with pytest.raises(ConfigError, match=r"^mode: must be one of 'a', 'b', got 'c'"):
        from_dict(Bounded, {"mode": "c"})
    assert Bounded(rate=3, sides=[2, 3]) == Bounded(rate=3.0, sides=(2.0, 3.0))  # normalised


def test_json_writer_round_trips_inf_and_writes_nan_as_null(tmp_path):
    text = to_json({"a": math.inf, "b": -math.inf, "c": math.nan, "d": (1, 2.5)})
    assert json.loads(text) == {"a": "inf", "b": "-inf", "c": None, "d": [1, 2.5]}
    path = write_json(Bounded(mu=math.inf), tmp_path / "b.json")
    assert from_dict(Bounded, load_file(path)) == Bounded(mu=math.inf)
    assert path.read_text().endswith("}\n") and "Infinity" not in path.read_text()


def test_what_pydantic_lax_mode_would_take_is_refused():
    """pydantic validates, but its lax coercions are not let through (a differential check against the
    converter before pydantic found each of these)."""
    import numpy as np

    for tp, value in [
        (float, "1.5"),
        (int, True),
        (int, "3"),
        (bool, "yes"),
        (bool, 1),
        (str, 3),
        (tuple[float, float], {1.0, 2.0}),  # a set has no order
        (tuple[float, ...], (x for x in [1.0])),
        (tuple[tuple[float, float], ...], np.array([[0.0, 1.0], [0.0, 0.5]])),
        (list[int], range(3)),
    ]:
        assert "expected" in err(convert, tp, value, "f"), (tp, value)
    assert convert(int, np.float32(3.0)) == 3 and type(convert(int, np.float32(3.0))) is int
    assert convert(tuple[float, float], np.array([1, 2])) == (1.0, 2.0)
    assert "2 items), got 1 items" in err(convert, tuple[float, float], [0.0], "f")


def test_a_union_is_tried_in_its_own_order_whatever_was_converted_before():
    assert type(convert(float | int, 0)) is float
    assert type(convert(int | float, 0)) is int  # int | float == float | int, but not the same adapter


def _even(value):
    if value % 2:
        raise ValueError("must be even")
    return value


@dataclass(frozen=True)
class _Coerced:
    n: int = field(default=0, metadata={"config_coerce": _even})
    __post_init__ = check_fields


def test_a_coerce_hook_error_names_the_field_built_in_python_or_from_a_dict():
    assert _Coerced(4).n == 4
    assert err(_Coerced, 3) == "n: must be even"
    assert "n: must be even" in err(from_dict, _Coerced, {"n": 3})
    assert type(_Coerced(4.0).n) is int  # the type check runs after the hook
