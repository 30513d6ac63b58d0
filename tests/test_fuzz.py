"""Fuzz and fault suite: malformed scenario / test-set / config files, mutated checkpoints, SIGKILL + resume.

Each input ends in one of: accepted (valid, and then usable), a clear error (``ConfigError`` /
``CheckpointError``), a traceback (any other exception: a bug) or silent (accepted although broken:
a scenario that then cannot produce a case, a mutated checkpoint that loads). The bar is zero tracebacks
and zero silent failures. ``SACCL_FUZZ_REPORT=path.json`` writes the counts (docs/hardening.md).
"""

import copy
import json
import os
import random
import shutil
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_training import PY, ROOT, read_csv, small

from saccl.config import ConfigError, load_file, to_dict
from saccl.task.catalog import load_scenario
from saccl.task.testset import load_testset
from saccl.training import CheckpointError, make_config, train
from saccl.training.checkpoint import latest_checkpoint, list_checkpoints, load_checkpoint

COUNTS: dict[str, Counter] = {}
FUZZ = settings(max_examples=120, suppress_health_check=list(HealthCheck), deadline=None, derandomize=True)


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    out = os.environ.get("SACCL_FUZZ_REPORT")
    if out:
        Path(out).write_text(json.dumps({k: dict(v) for k, v in COUNTS.items()}, indent=2) + "\n")


def record(kind: str, outcome: str) -> None:
    COUNTS.setdefault(kind, Counter())[outcome] += 1
    COUNTS[kind]["tried"] += 1


# ---------------------------------------------------------------------------------------------- inputs
VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e300, -1e300, 1e-300, 0.0, -0.0, 1e18, 2**63, "inf", "-inf", ".nan", "1e300"]),
    st.text(max_size=20),
    st.sampled_from(["../../../x", "/etc/passwd", "a/b", ".hidden", "x" * 300, ""]),
    st.lists(st.floats(allow_nan=False, width=32), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)


def paths_of(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from paths_of(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from paths_of(v, (*prefix, i))


@st.composite
def mutated(draw, base: dict):
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in paths_of(data) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        node = data
        for part in path[:-1]:
            node = node[part]
        op = draw(st.sampled_from(["set", "set", "set", "delete", "add"]))
        if op == "set":
            node[path[-1]] = draw(VALUES)
        elif op == "delete" and isinstance(node, dict):
            del node[path[-1]]
        elif isinstance(node, dict):
            node[draw(st.text(min_size=1, max_size=8))] = draw(VALUES)
    return data


def hostile_texts():
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    )
    return st.one_of(
        st.just(bomb),
        st.integers(30, 3000).map(lambda n: "[" * n + "]" * n),
        st.integers(30, 200).map(
            lambda n: "a:\n" + "".join(" " * (2 * i + 2) + f"k{i}:\n" for i in range(n))
        ),
        st.integers(30, 3000).map(lambda n: '{"a": ' * n + "1" + "}" * n),
        st.binary(max_size=300).map(lambda b: b.decode("latin-1")),
        st.text(max_size=300),
    )


def write_input(tmp: Path, data, fmt: str) -> Path:
    if isinstance(data, str):
        path = tmp / f"in.{fmt}"
        path.write_text(data, encoding="utf-8", errors="surrogatepass")
        return path
    path = tmp / f"in.{fmt}"
    try:
        text = json.dumps(data) if fmt == "json" else yaml.safe_dump(data)
    except (ValueError, TypeError):
        text = repr(data)
    path.write_text(text, encoding="utf-8", errors="replace")
    return path


def classify(kind: str, fn, usable=None) -> None:
    try:
        obj = fn()
    except ConfigError as err:
        assert "Traceback" not in str(err) and len(str(err)) < 2000, str(err)[:300]
        record(kind, "clear error")
        return
    except Exception as err:  # noqa: BLE001 - this is what the suite looks for
        record(kind, "traceback")
        raise AssertionError(f"{kind}: {type(err).__name__}: {str(err)[:300]}") from err
    if usable is not None:
        try:
            usable(obj)
        except Exception as err:  # noqa: BLE001
            record(kind, "silent")
            raise AssertionError(f"{kind}: accepted but unusable: {type(err).__name__}: {err}") from err
    record(kind, "accepted")


def _scenario_usable(s) -> None:
    s.sample_case(np.random.default_rng(1))


BASE_SCENARIO = load_scenario("unknown").to_dict()


@FUZZ
@given(data=st.one_of(mutated(BASE_SCENARIO), hostile_texts()), fmt=st.sampled_from(["yaml", "json"]))
def test_fuzz_scenario_files(tmp_path_factory, data, fmt):
    tmp = tmp_path_factory.mktemp("s")
    path = write_input(tmp, data, fmt)
    classify("scenario files", lambda: load_scenario(path), _scenario_usable)


BASE_TESTSET = json.loads((ROOT / "eval" / "testsets" / "fixed.json").read_text())
BASE_TESTSET["cases"] = BASE_TESTSET["cases"][:3]


@FUZZ
@given(data=st.one_of(mutated(BASE_TESTSET), hostile_texts()))
def test_fuzz_testset_files(tmp_path_factory, data):
    tmp = tmp_path_factory.mktemp("t")
    path = write_input(tmp, data, "json")

    def usable(ts):
        from saccl.safeio import safe_name

        safe_name(ts.name)
        for c in ts:
            safe_name(c.id)

    classify("test-set files", lambda: load_testset(path), usable)


BASE_CONFIG = to_dict(make_config())


@FUZZ
@given(data=st.one_of(mutated(BASE_CONFIG), hostile_texts()), fmt=st.sampled_from(["yaml", "json"]))
def test_fuzz_config_files(tmp_path_factory, data, fmt):
    tmp = tmp_path_factory.mktemp("c")
    path = write_input(tmp, data, fmt)
    classify("config files", lambda: make_config(load_file(path)))


# ---------------------------------------------------------------------------------------------- checkpoints
@pytest.fixture(scope="module")
def one_ckpt_run(tiny, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fuzzrun")
    train(
        make_config(overrides=small(tiny, out, episodes=2, run_name="r", **{"checkpoint.every_episodes": 0}))
    )
    return out / "r"


@settings(max_examples=60, suppress_health_check=list(HealthCheck), deadline=None, derandomize=True)
@given(
    target=st.sampled_from(["state.pt", "policy.pt", "replay.pt", "manifest.json"]),
    how=st.sampled_from(["truncate", "flip", "random", "graft", "empty"]),
    where=st.floats(0.0, 1.0),
    bit=st.integers(0, 7),
)
def test_fuzz_mutated_checkpoints(one_ckpt_run, tmp_path_factory, target, how, where, bit):
    run = tmp_path_factory.mktemp("m") / "r"
    shutil.copytree(one_ckpt_run, run)
    ckpt = latest_checkpoint(run)
    f = ckpt / target
    raw = f.read_bytes()
    pos = min(int(where * len(raw)), len(raw) - 1)
    if how == "truncate":
        f.write_bytes(raw[:pos])
    elif how == "flip":
        b = bytearray(raw)
        b[pos] ^= 1 << bit
        f.write_bytes(bytes(b))
    elif how == "random":
        f.write_bytes(random.Random(pos).randbytes(len(raw)))
    elif how == "empty":
        f.write_bytes(b"")
    else:  # a TorchRL-style payload folder next to the files
        (ckpt / "replay" / "rng_state").mkdir(parents=True)
        (ckpt / "replay" / "rng_state" / "state.pkl").write_bytes(b"\x80\x04K\x01.")
    kind = "mutated checkpoints"
    try:
        load_checkpoint(run)
    except CheckpointError:
        record(kind, "clear error")
        return
    except Exception as err:  # noqa: BLE001
        record(kind, "traceback")
        raise AssertionError(f"{target}/{how}: {type(err).__name__}: {err}") from err
    if (
        how == "flip"
        and target == "manifest.json"
        and json.loads(raw) == json.loads(f.read_bytes().decode(errors="replace") or "null")
    ):
        record(kind, "accepted")  # a flip in JSON whitespace changes nothing
        return
    record(kind, "silent")
    raise AssertionError(f"{target}/{how} at {pos}: a mutated checkpoint loaded")


# ---------------------------------------------------------------------------------------------- SIGKILL
def test_sigkill_at_random_moments_then_resume_leaves_one_consistent_record(tiny, tmp_path):
    """Kill the trainer at random moments (mid-step, mid-checkpoint...), resume each time; at the end every
    episode appears exactly once in the metrics, and the run finishes its budget."""
    episodes = 8
    over = small(
        tiny,
        tmp_path,
        episodes=episodes,
        run_name="k",
        **{"checkpoint.every_episodes": 1, "log.tensorboard": False},
    )
    args = [
        PY,
        str(ROOT / "train" / "sac.py"),
        "--scenario",
        str(tiny),
        "--out",
        str(tmp_path),
        "--run-name",
        "k",
    ]
    args += ["--episodes", str(episodes), "--threads", "1"]
    for key, value in over.items():
        if key not in ("scenario", "out_dir", "run_name", "episodes", "threads"):
            args += ["--set", f"{key}={json.dumps(value)}"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)}
    run = tmp_path / "k"
    rng = random.Random(7)
    cmd = args
    for _attempt in range(2):
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

        # Wait for a newer checkpoint than the ones there (compare names: only `keep` of them are kept).
        def newest() -> str:
            return max((p.name for p in list_checkpoints(run)), default="") if run.exists() else ""

        start = newest()
        deadline = time.time() + 120
        while time.time() < deadline and newest() <= start:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            time.sleep(0.02)
        if newest() <= start:  # a starved machine: say so, not fail later on a resume with nothing to resume
            proc.kill()
            pytest.fail("no new checkpoint within 120 s of starting the trainer")
        time.sleep(rng.uniform(0.0, 0.8))  # somewhere in the next episode or checkpoint
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        COUNTS.setdefault("SIGKILL + resume", Counter())["kills"] += 1
        cmd = [PY, str(ROOT / "train" / "sac.py"), "--resume", str(run)]
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["episodes"] == episodes
    rows = [int(r["episode"]) for r in read_csv(run / "metrics" / "episodes.csv")]
    if rows == list(range(1, episodes + 1)):
        record("SIGKILL + resume", "accepted")
    else:
        record("SIGKILL + resume", "silent")
        raise AssertionError(f"duplicated or missing rows: {rows}")
    assert not list((run / "checkpoints").glob("*.tmp"))


# ---------------------------------------------------------------------------------------------- worst-case inputs
def _worst_shapes(n_bytes: int) -> dict[str, tuple[str, str]]:
    """name -> (suffix, text of about ``n_bytes``): the shapes that once made a check quadratic or unbounded."""
    k = n_bytes // 2
    laughs = "a: &a [1,1,1,1,1,1,1,1,1,1]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 10) + "]\n" for i in range(8)
    )
    return {
        "json escaped quotes, unterminated": (".json", '{"a": ["' + '\\"' * (k - 6)),
        "json escaped quotes": (".json", '{"a": "' + '\\"' * (k - 6) + '"}'),
        "json wide list": (".json", '{"a": [' + "1," * (k - 6) + "1]}"),
        "json deep": (".json", '{"a": ' + "[" * (k - 4) + "]" * (k - 4) + "}"),
        "yaml escaped quotes": (".yaml", 'a: "' + '\\"' * (k - 4) + '"\n'),
        "yaml flow list": (".yaml", "a: [" + "1," * (k - 4) + "1]\n"),
        "yaml block list": (".yaml", "a:\n" + "- 1\n" * (n_bytes // 4 - 1)),
        "yaml deep": (".yaml", "a: " + "[" * (k - 4) + "]" * (k - 4) + "\n"),
        "yaml aliases": (".yaml", laughs),
    }


def _time_load(tmp_path: Path, name: str, suffix: str, text: str) -> float:
    path = tmp_path / f"{abs(hash(name))}{suffix}"
    path.write_text(text)
    t0 = time.perf_counter()
    try:
        load_file(path)
    except ConfigError:
        pass  # refused with one line: what the worst shapes should get (or accepted, for the valid ones)
    return time.perf_counter() - t0


def test_worst_case_inputs_at_the_size_limit_end_within_seconds_and_scale_linearly(tmp_path):
    from saccl.safeio import MAX_FILE_BYTES

    limit = MAX_FILE_BYTES - 1024
    full = _worst_shapes(limit)
    quarter = _worst_shapes(limit // 4)
    for name, (suffix, text) in full.items():
        t_full = _time_load(tmp_path, name, suffix, text)
        assert t_full < 5.0, f"{name}: {t_full:.1f} s at {len(text)} bytes"
        if t_full > 0.2:  # long enough to compare: a linear check takes ~4x at 4x the size, a quadratic ~16x
            t_quarter = _time_load(tmp_path, name + "/4", suffix, quarter[name][1])
            assert t_full < 8 * max(t_quarter, 0.02), (
                f"{name}: {t_quarter:.2f} s -> {t_full:.2f} s for 4x the size"
            )
