"""Test sets: the file format, strict validation, generation from scenario ranges, and exact replay."""

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from saccl.config import ConfigError
from saccl.task.catalog import load_scenario
from saccl.task.env import RadSearchEnv
from saccl.task.scenario import Case, CaseSource, Obstacle
from saccl.task.testset import (
    FORMAT,
    MULTI_TESTSETS,
    PAPER_TESTSETS,
    SHIPPED_TESTSETS,
    SITES_TESTSETS,
    SNR_BANDS,
    VERSION,
    GroupSpec,
    TestCase,
    TestSet,
    generate_testset,
    load_testset,
    replica_seed,
    save_testset,
    shipped_testset,
    shipped_testsets_dir,
)
from saccl.task.testset import testset_from_dict as parse_testset

ROOT = Path(__file__).resolve().parents[1]


def small_set(n=3, scenario="unknown", seed=5, **overrides):
    return generate_testset("small", [GroupSpec("all", n, scenario, overrides)], seed)


# ---------------------------------------------------------------------------------------------- shipped files
@pytest.mark.parametrize("name", ["free", "fixed", "unknown"])
def test_shipped_test_sets_load_and_hold_100_valid_cases(name):
    ts = load_testset(name)
    assert ts.name == name
    assert len(ts) == 100
    assert len({c.id for c in ts}) == 100
    for entry in ts:
        case = entry.case
        assert case.arena == (20.0, 20.0)
        assert case.intensity_cpm == 5520.0 and case.background_cpm == 20.0
        assert case.success_radius_m == 0.5 and case.max_steps == 150
        assert 0.0 <= case.start_xy[1] <= 5.0  # the entrance zone
        assert math.dist(case.start_xy, case.source_xy) >= 1.0
    n_known = {"free": 0, "fixed": 2, "unknown": 2}[name]
    n_unknown = {"free": 0, "fixed": 0, "unknown": 1}[name]
    assert all(len(e.case.known_obstacles) == n_known for e in ts)
    assert all(len(e.case.unknown_obstacles) == n_unknown for e in ts)


def test_every_shipped_set_regenerates_byte_for_byte(tmp_path):
    for name in SHIPPED_TESTSETS:
        out = save_testset(shipped_testset(name), tmp_path / f"{name}.json")
        assert out.read_bytes() == (shipped_testsets_dir() / f"{name}.json").read_bytes(), name


def test_shipped_files_round_trip_byte_for_byte(tmp_path):
    for name in PAPER_TESTSETS:
        src = shipped_testsets_dir() / f"{name}.json"
        out = save_testset(load_testset(src), tmp_path / f"{name}.json")
        assert out.read_bytes() == src.read_bytes(), f"{name}: load -> save changed the file"


def test_unknown_set_has_the_documented_mu_split():
    ts = load_testset("unknown")
    counts = {g: sum(e.group == g for e in ts) for g in ts.groups}
    assert counts == {"mu_0.1cm": 30, "mu_0.2cm": 50, "mu_0.1-0.2cm": 20}
    for e in ts:
        (ob,) = e.case.unknown_obstacles
        if e.group == "mu_0.1cm":
            assert ob.mu_per_m == 10.0
        elif e.group == "mu_0.2cm":
            assert ob.mu_per_m == 20.0
        else:
            assert 10.0 <= ob.mu_per_m <= 20.0
        assert not ob.known


def test_paper_sets_regenerate_identically():
    # Generation is a function of (scenario, seed); the shipped files were written by shipped_testset.
    # If this fails, scenario sampling changed: keep the shipped files (they are the fixed protocol).
    for name in PAPER_TESTSETS:
        assert shipped_testset(name) == load_testset(name), name


# ---------------------------------------------------------------------------------------------- generation
def test_generation_is_seeded_and_groups_are_independent():
    a = small_set(seed=1)
    assert a == small_set(seed=1)
    assert a != small_set(seed=2)
    two = generate_testset("g", [GroupSpec("a", 3, "free"), GroupSpec("b", 2, "fixed")], seed=9)
    more = generate_testset("g", [GroupSpec("a", 3, "free"), GroupSpec("b", 4, "fixed")], seed=9)
    assert [c.case for c in two.cases[:5]] == [c.case for c in more.cases[:5]]  # b's first two unchanged
    assert [c.id for c in two] == ["g-000", "g-001", "g-002", "g-003", "g-004"]
    assert two.groups == ("a", "b")


def test_generator_honours_scenario_ranges():
    ts = generate_testset(
        "ranges",
        [
            GroupSpec(
                "all",
                25,
                "fixed",
                {
                    "source.intensity_cpm": [3000.0, 8000.0],
                    "source.background_cpm": [10.0, 40.0],
                    "unknown_obstacles.count": [1, 3],
                    "unknown_obstacles.size": [0.5, 1.5],
                    "min_start_source_distance_m": 8.0,
                },
            )
        ],
        seed=3,
    )
    intensities = [e.case.intensity_cpm for e in ts]
    assert all(3000.0 <= v <= 8000.0 for v in intensities) and len(set(intensities)) > 1
    assert all(10.0 <= e.case.background_cpm <= 40.0 for e in ts)
    counts = {len(e.case.unknown_obstacles) for e in ts}
    assert counts <= {1, 2, 3} and len(counts) > 1
    for e in ts:
        assert math.dist(e.case.start_xy, e.case.source_xy) >= 8.0
        for ob in e.case.unknown_obstacles:
            assert all(0.5 <= s <= 1.5 for s in ob.size)


def test_replica_seeds():
    assert replica_seed(123, 0) == 123
    seeds = {replica_seed(123, r) for r in range(1, 6)}
    assert len(seeds) == 5 and 123 not in seeds
    assert replica_seed(123, 3) == replica_seed(123, 3)


# ---------------------------------------------------------------------------------------------- replay
def _rollout(env, case, seed, n=25):
    obs, info = env.reset(seed=seed, options={"case": case})
    out = [obs]
    readings = [info["reading_cpm"]]
    rng = np.random.default_rng(0)
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
        out.append(np.append(obs, r))
        readings.append(info["reading_cpm"])
        if term or trunc:
            break
    return np.concatenate(out), readings, info["pose"]


def test_a_case_from_the_file_replays_exactly(tmp_path):
    ts = small_set(2, "unknown", seed=4)
    path = save_testset(ts, tmp_path / "s.json")
    loaded = load_testset(path)
    env = RadSearchEnv("unknown")
    for original, from_file in zip(ts, loaded, strict=True):
        assert from_file == original
        a = _rollout(env, original.case, original.seed)
        b = _rollout(RadSearchEnv("free"), from_file.case.to_dict(), from_file.seed)  # dict, other env
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1] and a[2] == b[2]


def test_an_infinite_mu_block_replays_and_shields_fully(tmp_path):
    case = Case(
        arena=(20.0, 20.0),
        sources=(CaseSource((10.0, 10.0), 5520.0),),
        background_cpm=20.0,
        start_xy=(10.0, 2.0),
        start_yaw=0.0,
        success_radius_m=0.5,
        max_steps=10,
        dwell_s=1.0,
        obstacles=(Obstacle(center=(10.0, 6.0), size=(6.0, 1.0), mu_per_m=math.inf, known=False),),
    )
    ts = TestSet("block", (TestCase("block-000", "all", 1, case),))
    text = save_testset(ts, tmp_path / "b.json").read_text()
    assert '"mu_per_m": "inf"' in text
    loaded = load_testset(tmp_path / "b.json")
    assert loaded[0].case == case
    env = RadSearchEnv("free")
    env.reset(seed=1, options={"case": loaded[0].case})
    assert env.expected_cpm_at((10.0, 2.0)) == pytest.approx(20.0)  # background only behind the block


# ---------------------------------------------------------------------------------------------- validation
@pytest.fixture
def good():
    return small_set(2, "unknown", seed=8).to_dict()


def _err(data):
    with pytest.raises(ConfigError) as info:
        parse_testset(data, source="t.json")
    return str(info.value)


def test_good_dict_loads(good):
    assert len(parse_testset(good)) == 2


@pytest.mark.parametrize(
    "mutate, expect",
    [
        (
            lambda d: d["cases"][1]["case"]["obstacles"][2].update(mu_per_m=-1.0),
            ["cases[1] (id 'small-001')", "case.obstacles[2].mu_per_m", ">= 0"],
        ),
        (
            lambda d: d["cases"][1]["case"]["obstacles"][0].pop("known"),
            ["cases[1] (id 'small-001')", "case.obstacles[0]", "known"],
        ),
        (
            lambda d: d["cases"][0]["case"]["obstacles"][1].pop("mu_per_m"),
            ["cases[0]", "obstacles[1]", "mu_per_m (or mu_per_cm)"],
        ),
        (
            lambda d: d["cases"][0]["case"].pop("max_steps"),
            ["cases[0] (id 'small-000')", "case", "max_steps"],
        ),
        (
            lambda d: d["cases"][0]["case"].update(success_radius_m=0.0),
            ["cases[0]", "case.success_radius_m", "> 0"],
        ),
        (
            lambda d: d["cases"][0]["case"].update(source_xy=[25.0, 3.0]),
            ["cases[0]", "case.source_xy", "arena"],
        ),
        (
            lambda d: d["cases"][0]["case"].update(start_xy=[6.0, 10.0]),
            ["cases[0]", "case.start_xy", "inside obstacles[0]"],
        ),
        (
            lambda d: d["cases"][0]["case"].update(start_xy=[0.05, 3.0]),
            ["cases[0] (id 'small-000')", "case.start_xy", "footprint", "wall x = 0", "0.050 m"],
        ),
        (lambda d: d["cases"][0]["case"].update(intensity_cpm="lots"), ["cases[0]", "case.intensity_cpm"]),
        (lambda d: d["cases"][0]["case"].update(speed=1.0), ["cases[0]", "case.speed", "unknown key"]),
        (lambda d: d["cases"][1].update(id="small-000"), ["cases[1]", "id", "duplicate"]),
        (lambda d: d["cases"][1].update(seed=-3), ["cases[1]", "seed"]),
        (lambda d: d["cases"][1].update(seed=1.5), ["cases[1]", "seed", "integer"]),
        (lambda d: d["cases"][0].pop("group"), ["cases[0]", "group"]),
        (lambda d: d["cases"][0].update(extra=1), ["cases[0]", "unknown key", "extra"]),
        (lambda d: d.update(format="something"), ["format", FORMAT]),
        (lambda d: d.update(version=VERSION + 1), ["version", "unsupported"]),
        (lambda d: d.update(cases=[]), ["cases", "non-empty"]),
        (lambda d: d.pop("name"), ["missing", "name"]),
    ],
)
def test_malformed_test_sets_name_the_case_and_the_field(good, mutate, expect):
    data = copy.deepcopy(good)
    mutate(data)
    message = _err(data)
    assert message.startswith("t.json: ")
    for part in expect:
        assert part in message, f"{part!r} not in {message!r}"


def test_bad_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "saccl-testset", "version": 1,')
    with pytest.raises(ConfigError, match="bad.json.*invalid JSON"):
        load_testset(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_testset(tmp_path / "missing.json")
    yaml_file = tmp_path / "x.yaml"
    yaml_file.write_text("a: 1\n")
    with pytest.raises(ConfigError, match=r"\.json"):
        load_testset(yaml_file)
    d = small_set(1, "free").to_dict()
    d["cases"][0]["case"]["obstacles"] = [
        {"center": [5, 5], "size": [1, 1], "yaw": 0, "mu_per_cm": 0.2, "known": True}
    ]
    good_file = tmp_path / "g.json"
    good_file.write_text(json.dumps(d))
    assert load_testset(good_file)[0].case.obstacles[0].mu_per_m == 20.0  # mu_per_cm accepted


def test_make_testset_cli(tmp_path):
    out = tmp_path / "cli.json"
    cmd = [
        sys.executable,
        str(ROOT / "eval" / "make_testset.py"),
        "--scenario",
        "unknown",
        "--seed",
        "2",
        "--out",
        str(out),
        "--set",
        "max_steps=50",
        "--group",
        "lo:2:unknown_obstacles.mu_per_m=10",
        "--group",
        "hi:3:unknown_obstacles.mu_per_m=20",
    ]
    subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=tmp_path)
    ts = load_testset(out)
    assert ts.groups == ("lo", "hi") and len(ts) == 5
    assert all(e.case.max_steps == 50 for e in ts)
    assert {e.case.unknown_obstacles[0].mu_per_m for e in ts if e.group == "hi"} == {20.0}
    bad = subprocess.run(
        [
            sys.executable,
            str(ROOT / "eval" / "make_testset.py"),
            "--scenario",
            "fixed",
            "--out",
            str(out),
            "--set",
            "nope=1",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert bad.returncode == 2 and "nope" in bad.stderr


def test_scenario_fixture_is_the_builtin():
    assert load_scenario("unknown").unknown_obstacles.count == (1, 1)


# ---------------------------------------------------------------------------------------------- the sites' sets
def test_sites_sets_are_the_generated_ones_grouped_by_count_and_snr():
    for name in SITES_TESTSETS:
        ts = load_testset(name)
        assert ts.cases == shipped_testset(name).cases and len(ts) == 100, name  # (the generator holds "inf")
        for e in ts:
            c = e.case
            assert c.start_distance_m >= 10.0 and 600.0 <= c.background_cpm <= 3000.0
            assert 6000.0 <= c.intensity_cpm <= 60000.0
    obst = load_testset("sites_obstacles")
    assert obst.groups == ("obst_0-1", "obst_2-3", "obst_4-5", "obst_6-7")
    for e in obst:
        lo, hi = (int(v) for v in e.group.removeprefix("obst_").split("-"))
        assert lo <= len(e.case.obstacles) <= hi
    snr = load_testset("sites_snr")
    assert snr.groups == tuple(SNR_BANDS)
    for e in snr:
        lo, hi = SNR_BANDS[e.group]
        assert lo <= e.case.snr < hi


def test_snr_band_of_a_group_is_respected_and_checked():
    ts = generate_testset("b", [GroupSpec("hi", 5, "sites", snr=(0.2, math.inf))], 3)
    assert all(e.case.snr >= 0.2 for e in ts)
    assert ts.generator["groups"][0]["snr"] == [0.2, math.inf]
    with pytest.raises(ValueError, match="snr needs 0 <= lo < hi"):
        GroupSpec("bad", 5, "sites", snr=(0.3, 0.1))


def test_a_test_set_carries_every_source_and_the_evaluation_refuses_it_for_now(tmp_path):
    from saccl.evaluation.protocol import evaluate
    from saccl.task.scenario import Scenario

    scenario = Scenario.from_dict({"name": "multi", "source": {"count": [0, 3]}})
    ts = generate_testset("multi", [GroupSpec("all", 12, scenario)], seed=3)
    assert {len(c.case.sources) for c in ts} >= {0, 2, 3}
    loaded = load_testset(save_testset(ts, tmp_path / "m.json"))
    assert [c.case for c in loaded] == [c.case for c in ts]
    del_one = json.loads((tmp_path / "m.json").read_text())
    two = next(c for c in del_one["cases"] if len(c["case"]["sources"]) == 2)
    del two["case"]["sources"]
    (tmp_path / "bad.json").write_text(json.dumps(del_one))
    with pytest.raises(
        ConfigError, match=r"case: missing required field\(s\): sources \(or source_xy and intensity_cpm\)"
    ):
        load_testset(tmp_path / "bad.json")
    with pytest.raises(ConfigError, match="hold other than one source"):
        evaluate(lambda obs: np.zeros(2), ts)


def test_multi_source_sets_are_the_generated_ones_with_0_to_3_sources():
    for name in MULTI_TESTSETS:
        ts = load_testset(name)
        assert ts.cases == shipped_testset(name).cases and len(ts) == 100, name
        assert ts.groups == ("0_sources", "1_sources", "2_sources", "3_sources")
        for e in ts:
            c = e.case
            assert len(c.sources) == int(e.group[0]) and c.max_steps == 300
            assert all(2000.0 <= s.intensity_cpm <= 20000.0 for s in c.sources)
            assert all(math.dist(s.xy, c.start_xy) >= 1.0 for s in c.sources)
