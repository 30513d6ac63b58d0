"""Checkpoints that cannot run code, detect corruption, fall back, survive a full disk, and one writer per run."""

import errno
import json
import os
import pickle
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_training import PY, ROOT, _cli, read_csv, reseal, small

from saccl.config import ConfigError
from saccl.safeio import RunLock
from saccl.training import CheckpointError, load_policy, load_run_config, make_config, train
from saccl.training import checkpoint as ckpt_mod
from saccl.training.checkpoint import list_checkpoints, load_checkpoint, load_state, save_checkpoint


class Evil:
    """Unpickling this creates ``marker``: proof that loading ran code."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture(scope="module")
def base_run(tiny, tmp_path_factory) -> Path:
    """A tiny PER run with two checkpoints (episodes 2 and 4)."""
    out = tmp_path_factory.mktemp("runs")
    train(
        make_config(
            overrides=small(
                tiny,
                out,
                episodes=4,
                run_name="base",
                **{"checkpoint.every_episodes": 2, "checkpoint.keep": 3, "log.tensorboard": False},
            )
        )
    )
    return out / "base"


@pytest.fixture
def run(base_run, tmp_path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(base_run, copy)
    return copy


def newest(run: Path) -> Path:
    return list_checkpoints(run)[-1]


# ---------------------------------------------------------------------------------------------- no code runs
@pytest.mark.parametrize(
    "folder", ["replay/storage/evil", "replay/rng_state", "replay/sampler", "replay/writer"]
)
def test_grafted_torchrl_payloads_are_refused_and_never_run(run, tmp_path, folder):
    """The payloads TorchRL's ``loads`` would unpickle (a NonTensorData storage entry, the rng state, sampler
    and writer files), grafted into every checkpoint: refused, and the marker is never created."""
    marker = tmp_path / "ran"
    for ckpt in list_checkpoints(run):
        target = ckpt / folder
        target.mkdir(parents=True)
        (target / "meta.json").write_text(json.dumps({"_type": "NonTensorData", "is_batched": False}))
        (target / "pickle.pkl").write_bytes(pickle.dumps(Evil(marker)))
    with pytest.raises(CheckpointError, match="unexpected entry replay"):
        load_checkpoint(run)
    assert _cli().main(["--resume", str(run)]) == 2
    assert not marker.exists()


@pytest.mark.parametrize("name", ["state.pt", "policy.pt", "replay.pt"])
def test_a_pickled_object_in_any_file_is_refused_even_with_a_matching_manifest(run, tmp_path, name):
    marker = tmp_path / "ran"
    ckpt = newest(run)
    original = torch.load(ckpt / name, weights_only=True)
    original["graft"] = Evil(marker)  # inside an otherwise valid file...
    torch.save(original, ckpt / name)
    reseal(ckpt)  # ...whose checksum matches
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        ckpt_mod.load_one(ckpt) if name != "policy.pt" else load_policy(ckpt)
    torch.save(Evil(marker), ckpt / name)  # ...and as the whole file
    reseal(ckpt)
    with pytest.raises(CheckpointError):
        load_state(ckpt / name) if name != "replay.pt" else ckpt_mod.load_one(ckpt)
    assert not marker.exists()


def test_a_replay_file_outside_the_schema_is_refused(run):
    ckpt = newest(run)
    replay = torch.load(ckpt / "replay.pt", weights_only=True)
    replay["entries"][0]["tensor"] = replay["entries"][0]["tensor"][:-1]  # one row short
    torch.save(replay, ckpt / "replay.pt")
    reseal(ckpt)
    with pytest.raises(CheckpointError, match="has shape"):
        ckpt_mod.load_one(ckpt)
    replay = torch.load(list_checkpoints(run)[0] / "replay.pt", weights_only=True)
    replay["sampler"]["sum_tree"][0] = float("nan")
    torch.save(replay, ckpt / "replay.pt")
    reseal(ckpt)
    with pytest.raises(CheckpointError, match="non-finite or negative priorities"):
        ckpt_mod.load_one(ckpt)


def test_a_v1_checkpoint_is_refused_saying_why(run):
    for ckpt in list_checkpoints(run):
        (ckpt / "manifest.json").unlink()
        (ckpt / "replay").mkdir()
    with pytest.raises(CheckpointError, match="old format.*can run code"):
        load_checkpoint(run)


# ---------------------------------------------------------------------------------------------- corruption
def test_a_corrupt_newest_checkpoint_falls_back_to_the_previous_one(run, capsys):
    first, second = list_checkpoints(run)[-2:]
    data = bytearray((second / "replay.pt").read_bytes())
    data[len(data) // 3] ^= 0x01  # one bit
    (second / "replay.pt").write_bytes(bytes(data))
    loaded = load_checkpoint(run, say=print)
    assert loaded.path == first and "checksum mismatch" in loaded.skipped[0]
    assert "falling back to the previous checkpoint" in capsys.readouterr().out
    resumed = train(load_run_config(run, {"episodes": 6}), resume=run)
    assert resumed["episodes"] == 6
    assert [int(r["episode"]) for r in read_csv(run / "metrics" / "episodes.csv")] == list(range(1, 7))
    # The resumed run saved episode 4 again: it replaced the corrupt folder instead of keeping it (it would
    # shadow the good one, and the next resume would fall back again).
    assert second in list_checkpoints(run)
    for ckpt in list_checkpoints(run):
        ckpt_mod.load_one(ckpt)


def test_every_checkpoint_corrupt_is_one_clear_error(run, capsys):
    for ckpt in list_checkpoints(run):
        (ckpt / "state.pt").write_bytes((ckpt / "state.pt").read_bytes()[:100])
    assert _cli().main(["--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "no usable checkpoint" in err and "Traceback" not in err


@pytest.mark.parametrize("what", ["nan_weights", "negative_counter"])
def test_nonsense_values_are_refused_at_load(run, what):
    ckpt = newest(run)
    state = torch.load(ckpt / "state.pt", weights_only=True)
    if what == "nan_weights":
        next(v for v in state["learner"]["actor"].values() if v.is_floating_point()).fill_(float("nan"))
        match = "non-finite values in learner"
    else:
        state["counters"]["episodes"] = -5
        match = "counter episodes = -5"
    torch.save(state, ckpt / "state.pt")
    reseal(ckpt)
    with pytest.raises(CheckpointError, match=match):
        ckpt_mod.load_one(ckpt)
    assert load_checkpoint(run).path == list_checkpoints(run)[-2]  # and the previous one is used


def test_random_bytes_as_a_policy_file_is_a_clear_error(tmp_path, capsys):
    import hashlib

    bad = tmp_path / "policy.pt"
    data = os.urandom(5000)
    bad.write_bytes(data)
    with pytest.raises(CheckpointError, match="no checksum"):
        load_policy(bad)
    # with a matching checksum (the file is what was written, and still not a policy)
    (tmp_path / "policy.pt.sha256").write_text(f"{hashlib.sha256(data).hexdigest()}  {len(data)}\n")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_policy(bad)


# ---------------------------------------------------------------------------------------------- failed writes
def test_a_failed_write_keeps_the_previous_checkpoint_and_removes_its_partial_folder(run, monkeypatch):
    before = list_checkpoints(run)
    state = load_state(before[-1])

    def full_disk(obj, f):
        f.write(b"partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(ckpt_mod.torch, "save", full_disk)
    with pytest.raises(CheckpointError, match="ENOSPC.*previous checkpoint is intact"):
        save_checkpoint(run, 99, state)
    monkeypatch.undo()
    assert list_checkpoints(run) == before and not list((run / "checkpoints").glob("*.tmp"))
    assert load_checkpoint(run).path == before[-1]


def test_not_enough_free_space_is_refused_before_writing(run, monkeypatch):
    state = load_state(newest(run))
    monkeypatch.setattr(ckpt_mod.shutil, "disk_usage", lambda _p: shutil._ntuple_diskusage(10, 10, 1000))
    with pytest.raises(CheckpointError, match="not enough free disk space"):
        save_checkpoint(run, 99, state)
    assert not list((run / "checkpoints").glob("*.tmp"))


def _file_size_limit(limit: int):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit then fail with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_a_real_write_failure_in_training_ends_with_one_line_and_the_run_resumes(run):
    """The kernel refuses the write (RLIMIT_FSIZE, as a full disk would): exit 2, one line, nothing partial."""
    ckpts = list_checkpoints(run)
    limit = max(p.stat().st_size for c in ckpts for p in c.iterdir()) - 1  # the next replay.pt is larger
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [PY, str(ROOT / "train" / "sac.py"), "--resume", str(run), "--episodes", "8"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_file_size_limit(limit),
    )
    assert out.returncode == 2, out.stderr[-2000:]
    lines = out.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and "EFBIG" in lines[-1] and "Traceback" not in out.stderr
    assert list_checkpoints(run) == ckpts and not list((run / "checkpoints").glob("*.tmp"))
    resumed = train(load_run_config(run, {"episodes": 6}), resume=run)
    assert resumed["episodes"] == 6


def test_a_full_tmpfs_during_a_checkpoint(run, tmp_path, monkeypatch):
    mnt = tmp_path / "small"
    mnt.mkdir()
    try:
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
            check=True,
            capture_output=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        pytest.skip("cannot mount a small tmpfs here (needs root and CAP_SYS_ADMIN)")
    try:
        state = load_state(newest(run))
        state["pad"] = torch.zeros(200_000)  # 800 kB: more than the filesystem holds
        monkeypatch.setattr(ckpt_mod, "check_free_space", lambda folder, need: None)  # hit the real ENOSPC
        with pytest.raises(CheckpointError, match="ENOSPC"):
            save_checkpoint(mnt, 5, state)
        assert not any((mnt / "checkpoints").iterdir())
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False, timeout=10)


# ---------------------------------------------------------------------------------------------- one writer
def test_a_second_resume_of_a_run_in_use_fails_at_once_with_the_holders_pid(run, capsys):
    with RunLock(run):
        assert _cli().main(["--resume", str(run), "--episodes", "6"]) == 2
        err = capsys.readouterr().err
        assert f"in use by another training process (pid {os.getpid()}" in err
    assert train(load_run_config(run, {"episodes": 6}), resume=run)["episodes"] == 6  # released


def test_a_lower_episode_budget_than_done_is_refused_and_config_yaml_is_untouched(run, capsys):
    before = (run / "config.yaml").read_bytes()
    assert _cli().main(["--resume", str(run), "--episodes", "3"]) == 2
    err = capsys.readouterr().err
    assert "episodes: 3 is below the 4 episodes the run has done" in err
    assert (run / "config.yaml").read_bytes() == before
    with pytest.raises(ConfigError):
        train(load_run_config(run, {"episodes": 2}), resume=run)


def test_checkpoint_size_follows_the_content(base_run):
    replay = newest(base_run) / "replay.pt"
    n = torch.load(replay, weights_only=True)["len"]
    assert replay.stat().st_size < 2000 * n + 100_000  # the capacity is 5000; a few hundred rows are stored


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))


def _flip(path: Path, bit: int) -> None:
    data = bytearray(path.read_bytes())
    data[bit // 8] ^= 1 << (bit % 8)
    path.write_bytes(bytes(data))


def _policy_kinds(run: Path, tmp_path: Path) -> dict[str, Path]:
    """Every kind of weight file a user loads: shipped, a run's final policy, a snapshot, a checkpoint."""
    from saccl import paths

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    for suffix in (".pt", ".pt.sha256"):
        shutil.copy(paths.policies_dir() / f"saccl-fixed{suffix}", shipped / f"saccl-fixed{suffix}")
    snapshots = sorted((run / "snapshots").glob("*.pt"))
    assert snapshots, "the run wrote no snapshot"
    return {
        "shipped": shipped / "saccl-fixed.pt",
        "run": run / "policy.pt",
        "snapshot": snapshots[0],
        "checkpoint": newest(run) / "policy.pt",
    }


@pytest.mark.parametrize("kind", ["shipped", "run", "snapshot", "checkpoint"])
def test_no_weight_file_loads_with_a_flipped_bit(run, tmp_path, kind):
    import random

    from saccl.evaluation.policy_file import read_policy

    file = _policy_kinds(run, tmp_path)[kind]
    target = file.parent if kind == "checkpoint" else file  # evaluate.py takes the checkpoint folder
    read_policy(target)  # intact: loads
    original = file.read_bytes()
    rng = random.Random(kind)
    for bit in rng.sample(range(8 * len(original)), 50):
        _flip(file, bit)
        with pytest.raises(CheckpointError):
            read_policy(target)
        file.write_bytes(original)


@pytest.mark.parametrize("kind", ["shipped", "run", "snapshot"])
def test_a_policy_without_its_checksum_is_not_loaded(run, tmp_path, kind):
    from saccl.evaluation.policy_file import read_policy

    file = _policy_kinds(run, tmp_path)[kind]
    file.with_name(file.name + ".sha256").unlink()
    with pytest.raises(CheckpointError, match="no checksum"):
        read_policy(file)


def test_a_full_disk_during_evaluation_outputs_is_one_line_and_leaves_no_partial_file(tmp_path):
    """Videos, recordings and the report are written through temporary files: a write the kernel refuses
    (RLIMIT_FSIZE, as a full disk would) ends in one line naming the file, and no 0-byte or partial file."""
    out, video, record = tmp_path / "out", tmp_path / "video", tmp_path / "record"
    cmd = [PY, str(ROOT / "eval" / "evaluate.py"), "gradient", "free", "--limit", "1", "--no-progress"]
    cmd += ["--out", str(out), "--video", str(video), "--video-cases", "0", "--record", str(record)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        cmd,
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_file_size_limit(20_000),
    )
    assert done.returncode == 2, done.stderr[-2000:]
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "too large" in last and str(tmp_path) in last, last
    assert "Traceback" not in done.stderr
    written = [p for d in (out, video, record) if d.exists() for p in d.iterdir()]
    assert all(p.stat().st_size > 0 and ".tmp" not in p.name for p in written), written


def test_a_full_disk_for_the_metrics_is_one_line_naming_the_file(tiny, tmp_path):
    """The metrics CSVs and TensorBoard events fill up first (RLIMIT_FSIZE 4 kB, no checkpoints): one line
    that names the file, and no traceback from TensorBoard's writer thread."""
    out = tmp_path / "runs"
    cmd = [PY, str(ROOT / "train" / "sac.py"), "--scenario", str(tiny), "--episodes", "30", "--out", str(out)]
    cmd += [
        "--set",
        "checkpoint.every_episodes=0",
        "--set",
        "log.update_every=1",
        "--set",
        "log.progress=false",
    ]
    cmd += ["--set", "agent.hidden_sizes=[16,16]", "--set", "sac.batch_size=32", "--set", "eval.n_cases=2"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300, preexec_fn=_file_size_limit(4096)
    )
    assert done.returncode == 2, done.stderr[-2000:]
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "too large" in last and str(out) in last, last
    assert "Traceback" not in done.stderr, done.stderr[-2000:]
