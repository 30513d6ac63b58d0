"""Training end to end on a tiny scenario: learning, variants, metrics, resume (also after a kill), errors."""

import csv
import hashlib
import importlib.util
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from saccl.config import ConfigError
from saccl.task.env import BELIEF_SIZE, EnvConfig
from saccl.training import (
    VARIANTS,
    CheckpointError,
    load_policy,
    load_run_config,
    make_config,
    train,
)
from saccl.training.checkpoint import latest_checkpoint, list_checkpoints, load_state

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def small(tiny: Path, out: Path, **extra) -> dict:
    """Overrides for quick runs: small nets and batch, short phases, no progress bar."""
    return {
        "scenario": str(tiny),
        "out_dir": str(out),
        "threads": 1,
        "agent.hidden_sizes": [16, 16],
        "sac.batch_size": 32,
        "sac.random_steps": 20,
        "sac.learning_starts": 20,
        "replay.capacity": 5000,
        "eval.n_cases": 3,
        "eval.every_episodes": 4,
        "log.progress": False,
        "checkpoint.every_episodes": 4,
        "curriculum.episodes_per_region": 3,
        "eval.target_success": None,  # runs spend their budgets (the belief solves tiny cases at once)
        **extra,
    }


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------------------------------- learning
def test_saccl_clearly_beats_a_random_policy_and_stops_at_the_target(tiny, tmp_path):
    over = small(
        tiny,
        tmp_path,
        seed=0,
        episodes=10_000,
        max_env_steps=3000,
        run_name="learn",
        **{
            "agent.hidden_sizes": [64, 64],
            "sac.batch_size": 64,
            "sac.random_steps": 300,
            "sac.learning_starts": 300,
            "sac.alpha_init": 0.1,
            "sac.actor_lr": 1e-3,
            "sac.critic_lr": 1e-3,
            "sac.alpha_lr": 1e-3,
            "eval.n_cases": 40,
            "eval.every_episodes": 25,
            "eval.target_success": 0.8,
            "checkpoint.every_episodes": 0,
            "replay.save_in_checkpoint": False,
            "curriculum.episodes_per_region": 20,
            "log.tensorboard": False,
        },
    )
    cfg = make_config(overrides=over)
    summary = train(cfg)
    trained = summary["final_eval"]
    assert summary["stop_reason"] == "target_success" and summary["reached_target"]
    assert summary["env_steps"] < 3000

    # validation is the test-set protocol on the run's saccl-testset file: evaluating the run's policy on
    # that file again gives the printed number, and a random policy does much worse on it
    from saccl.evaluation.protocol import EvalConfig, evaluate
    from saccl.evaluation.protocol import load_policy as load_for_eval
    from saccl.task.testset import load_testset

    validation = load_testset(tmp_path / "learn" / "validation.json")
    quiet = EvalConfig(observer=False, progress=False)
    random_result = evaluate(load_for_eval("random"), validation, quiet, env_config=cfg.env).summary()[0]
    assert random_result.success_rate < 0.3
    assert trained["success_rate"] >= 0.8
    assert trained["success_rate"] >= random_result.success_rate + 0.4
    assert trained["mean_error_m"] < random_result.mean_error_m
    again = evaluate(load_for_eval(tmp_path / "learn"), validation, quiet).summary()[0]
    for key in ("success_rate", "mean_error_m", "median_error_m", "mean_steps", "mean_path_length_m"):
        assert again.row()[key] == trained[key], key


# ---------------------------------------------------------------------------------------------- variants
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_variant_trains_through_the_same_loop(tiny, tmp_path, variant):
    extra = {"agent.lstm_slice_len": 8} if variant == "sac_lstm" else {}
    cfg = make_config(overrides=small(tiny, tmp_path, episodes=5, run_name=variant, **extra), variant=variant)
    for key, value in VARIANTS[variant].items():
        node = cfg
        for part in key.split("."):
            node = getattr(node, part)
        assert node == value
    summary = train(cfg)
    assert summary["episodes"] == 5 and summary["updates"] > 0
    from saccl.provenance import machine_description

    assert summary["machine"] == machine_description()  # where it trained: seeds repeat per machine only
    assert (tmp_path / variant / "policy.pt").exists()
    saved = load_run_config(tmp_path / variant)
    assert saved == cfg
    from saccl.training import make_env

    obs_dim = make_env(str(tiny), cfg.env).observation_spec["observation"].shape[-1]
    belief = BELIEF_SIZE if cfg.env.observation.belief else 0
    assert obs_dim == 13 + 3 * cfg.env.observation.history_steps + belief
    # reward, budgets and networks identical across variants
    ref = make_config(overrides=small(tiny, tmp_path, episodes=5, run_name=variant, **extra))
    assert (cfg.env.reward, cfg.agent.hidden_sizes, cfg.episodes, cfg.curriculum.regions) == (
        ref.env.reward,
        ref.agent.hidden_sizes,
        ref.episodes,
        ref.curriculum.regions,
    )


def test_metrics_curriculum_region_and_run_layout(tiny, tmp_path):
    cfg = make_config(overrides=small(tiny, tmp_path, episodes=8, run_name="m", **{"log.update_every": 5}))
    summary = train(cfg)
    run = tmp_path / "m"
    for name in ("config.yaml", "validation.json", "policy.pt", "summary.json"):
        assert (run / name).exists(), name
    assert json.loads((run / "summary.json").read_text())["episodes"] == 8
    episodes = read_csv(run / "metrics" / "episodes.csv")
    assert [int(r["episode"]) for r in episodes] == list(range(1, 9))
    assert [r["region"] for r in episodes] == ["U1"] * 3 + ["U2"] * 3 + ["U3"] * 2
    for col in (
        "episode_reward",
        "final_error_m",
        "success",
        "steps",
        "alpha",
        "loss_qvalue",
        "loss_actor",
        "reward/time",
    ):
        assert col in episodes[0]
    updates = read_csv(run / "metrics" / "updates.csv")
    assert updates and {"loss_qvalue", "loss_actor", "loss_alpha", "alpha", "td_error", "beta"} <= set(
        updates[0]
    )
    evals = read_csv(run / "metrics" / "eval.csv")
    assert [int(r["episode"]) for r in evals] == [4, 8]
    assert summary["curriculum"]["stage"] == "U3"
    assert list((run / "tb").glob("events.out.tfevents.*"))
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags = EventAccumulator(str(run / "tb")).Reload().Tags()["scalars"]
    for tag in (
        "train/episode_reward",
        "train/success_rate",
        "train/stage",
        "train/loss_qvalue",
        "eval/success_rate",
        "time/env_steps_per_s",
        "reward/success",
    ):
        assert tag in tags, tag


def test_a_mid_episode_stop_keeps_every_transition(tiny, tmp_path):
    over = small(tiny, tmp_path, episodes=50, max_env_steps=57, run_name="n")
    summary = train(make_config(overrides=over))
    assert summary["stop_reason"] == "max_env_steps" and summary["env_steps"] == 57
    state = load_state(latest_checkpoint(tmp_path / "n"))
    assert state["replay"]["len"] == 57  # the cut episode's transitions are stored


def test_wall_clock_limit_stops_and_is_recorded(tiny, tmp_path):
    cfg = make_config(overrides=small(tiny, tmp_path, episodes=50, run_name="w", max_wall_clock_s=1e-3))
    summary = train(cfg)
    assert summary["stop_reason"] == "wall_clock" and summary["episodes"] == 1 and summary["early_stopped"]
    assert summary["max_wall_clock_s"] == pytest.approx(1e-3)
    assert summary["final_eval"]["episode"] == 1  # a final validation is always run


# ---------------------------------------------------------------------------------------------- resume
def _assert_same(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            if k in ("run_name", "elapsed_s", "eval_s", "done_wall_s"):
                continue
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), path
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b), path
    else:
        assert a == b, path


def test_resume_continues_with_identical_state(tiny, tmp_path):
    base = small(tiny, tmp_path, **{"log.update_every": 7})  # an updates.csv row then spans the resume
    train(make_config(overrides={**base, "episodes": 8, "run_name": "straight"}))
    train(make_config(overrides={**base, "episodes": 4, "run_name": "split"}))
    first = load_state(latest_checkpoint(tmp_path / "split"))
    assert first["counters"]["updates"] > 0 and first["curriculum"]["stage"] == 1 and first["replay"]["saved"]
    resumed = train(load_run_config(tmp_path / "split", {"episodes": 8}), resume=tmp_path / "split")
    assert resumed["episodes"] == 8
    a = load_state(latest_checkpoint(tmp_path / "straight"))
    b = load_state(latest_checkpoint(tmp_path / "split"))
    # weights, target nets, log-alpha, optimisers, curriculum, counters, RNG states, statistics: all equal
    _assert_same(a, b)
    # and the replay buffer: the filled rows, the cursor, the PER tree leaves and max priority
    ra, rb = (
        torch.load(latest_checkpoint(tmp_path / r) / "replay.pt", weights_only=True)
        for r in ("straight", "split")
    )
    _assert_same(ra, rb)
    assert 0 < ra["len"] == a["counters"]["env_steps"] < 5000  # sized to its content, not the capacity
    # one consistent metrics record
    eps = read_csv(tmp_path / "split" / "metrics" / "episodes.csv")
    assert [int(r["episode"]) for r in eps] == list(range(1, 9))
    # and the update means, the row across the resume too (its interval sums are checkpointed)
    ua, ub = (read_csv(tmp_path / r / "metrics" / "updates.csv") for r in ("straight", "split"))
    assert len(ua) > 2 and ua == ub


def test_killed_run_can_be_resumed(tiny, tmp_path):
    over = small(
        tiny,
        tmp_path,
        episodes=14,
        run_name="killed",
        **{"checkpoint.every_episodes": 2, "eval.every_episodes": 7, "log.tensorboard": False},
    )
    args = [
        PY,
        str(ROOT / "train" / "sac.py"),
        "--scenario",
        str(tiny),
        "--out",
        str(tmp_path),
        "--run-name",
        "killed",
        "--episodes",
        "14",
        "--threads",
        "1",
    ]
    for key, value in over.items():
        if key not in ("scenario", "out_dir", "run_name", "episodes", "threads"):
            args += ["--set", f"{key}={json.dumps(value)}"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    run = tmp_path / "killed"
    deadline = time.time() + 120
    while time.time() < deadline and len(list_checkpoints(run)) < 2:
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = int(latest_checkpoint(run).name.split("_")[1])
    assert 2 <= done < 14
    out = subprocess.run(
        [PY, str(ROOT / "train" / "sac.py"), "--resume", str(run)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"resumed from ckpt_{done:08d}" in out.stdout + out.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["episodes"] == 14 and summary["stop_reason"] == "budget"
    assert [int(r["episode"]) for r in read_csv(run / "metrics" / "episodes.csv")] == list(range(1, 15))


# ---------------------------------------------------------------------------------------------- errors
def reseal(ckpt: Path) -> None:
    """Rewrite a checkpoint's manifest to match its files as they are now (to test what lies past it)."""
    manifest = json.loads((ckpt / "manifest.json").read_text())
    for name in list(manifest["files"]):
        data = (ckpt / name).read_bytes()
        manifest["files"][name] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    (ckpt / "manifest.json").write_text(json.dumps(manifest))


def load_state_dict_config(raw: bytes, tmp_path: Path) -> dict:
    import torch

    return torch.load(io.BytesIO(raw), weights_only=True)[
        "config"
    ]  # the test's own bytes: no checksum to check


def _cli():
    spec = importlib.util.spec_from_file_location("train_sac", ROOT / "train" / "sac.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--set", "sac.lrr=1e-3"], "sac.lrr: unknown key"),
        (["--set", "sac.batch_siz=3"], "valid keys: batch_size"),
        (["--set", "sac.gamma=1.5"], "sac.gamma: must be >= 0 and <= 1"),
        (["--episodes", "0"], "episodes: must be >= 1"),
        (["--variant", "sacc"], "unknown variant 'sacc'"),
        (["--variant", "sac", "--set", "replay.prioritized=true"], "contradicts variant 'sac'"),
        (["--scenario", "nowhere"], "unknown scenario 'nowhere'"),
        (["--set", "notakey"], "expected KEY=VALUE"),
    ],
)
def test_bad_configs_give_one_clear_line(argv, message, capsys, tmp_path):
    code = _cli().main([*argv, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err and err.startswith("error: ")
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_scenario_of_several_sources_is_refused_before_anything_is_written(tmp_path, capsys):
    scenario = tmp_path / "multi.yaml"
    scenario.write_text("name: multi\nsource: {count: [1, 2]}\n")
    out = tmp_path / "runs"
    assert _cli().main(["--scenario", str(scenario), "--episodes", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: source.count: scenario ") and "needs env.observation.found" in err
    assert not out.exists()


def test_config_file_errors_name_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sac:\n  actor_lr: -1\n")
    assert _cli().main(["--config", str(bad), "--print-config"]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "sac.actor_lr" in err


@pytest.mark.parametrize("name", ["paper", "sites", "world"])
def test_shipped_configs_resolve_with_nothing_dropped(name):
    """train/configs/*.yaml load as they stand: no removed option silently dropped, and paper.yaml is the
    paper's method (no belief), not the default variant."""
    from saccl.config import load_file
    from saccl.training.config import refuse_removed

    data = load_file(ROOT / "train" / "configs" / f"{name}.yaml")
    assert refuse_removed(data) == data
    cfg = make_config(data)
    if name == "paper":
        assert cfg.variant == "saccl" and not cfg.env.observation.belief
        assert (cfg.episodes, cfg.curriculum.mode, cfg.curriculum.episodes_per_region) == (
            8000,
            "partition",
            500,
        )
    if name == "world":  # the any-site recipe: metric frame, belief with its sectors
        obs = cfg.env.observation
        assert (obs.frame, obs.belief, obs.sectors) == ("metric", True, 8)


def test_missing_corrupt_and_foreign_checkpoints_are_clear_errors(tiny, tmp_path, capsys):
    cli = _cli()
    # no such run / no checkpoint
    assert cli.main(["--resume", str(tmp_path / "nope")]) == 2
    assert "no such run directory" in capsys.readouterr().err
    train(
        make_config(
            overrides=small(tiny, tmp_path, episodes=2, run_name="r", **{"checkpoint.every_episodes": 0})
        )
    )
    run = tmp_path / "r"
    ckpt = latest_checkpoint(run)
    state = ckpt / "state.pt"
    original = state.read_bytes()
    # truncated / corrupt: the manifest's size and checksum catch it before anything is parsed
    state.write_bytes(original[: len(original) // 2])
    with pytest.raises(CheckpointError, match="truncated or padded"):
        train(load_run_config(run), resume=run)
    flipped = bytearray(original)
    flipped[len(flipped) // 2] ^= 0x10
    state.write_bytes(bytes(flipped))
    assert cli.main(["--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert "checksum mismatch" in err and "Traceback" not in err
    # files that match their (re-sealed) manifest but are not readable checkpoints
    state.write_bytes(b"garbage" * 100)
    reseal(ckpt)
    assert cli.main(["--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert "not a readable checkpoint" in err and "Traceback" not in err
    # foreign: another format, or a pickled object that weights_only refuses
    torch.save({"format": "something-else"}, state)
    reseal(ckpt)
    with pytest.raises(CheckpointError, match="not a saccl-checkpoint-v1 file"):
        train(load_run_config(run), resume=run)
    torch.save({"format": "saccl-checkpoint-v1", "x": EnvConfig()}, state)
    reseal(ckpt)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        train(load_run_config(run), resume=run)
    # the right format but a part missing
    torch.save({"format": "saccl-checkpoint-v1", "config": load_state_dict_config(original, tmp_path)}, state)
    reseal(ckpt)
    with pytest.raises(CheckpointError, match="incomplete checkpoint|incomplete or incompatible checkpoint"):
        train(load_run_config(run), resume=run)
    # a checkpoint of another configuration
    state.write_bytes(original)
    reseal(ckpt)
    other = make_config(
        overrides=small(tiny, tmp_path, episodes=2, run_name="r", **{"agent.hidden_sizes": [8]})
    )
    with pytest.raises(CheckpointError, match="different run configuration.*agent.hidden_sizes"):
        train(other, resume=run)
    # a resume may change budgets, not the method
    with pytest.raises(ConfigError, match="cannot change 'sac.actor_lr'"):
        load_run_config(run, {"sac.actor_lr": 1.0})
    when = {"eval.every_episodes": 3000, "eval.min_train_success": 0.0}  # when to validate: a resume may
    assert load_run_config(run, when).eval.every_episodes == 3000
    assert cli.main(["--resume", str(run), "--seed", "3"]) == 2
    assert "cannot be combined with --resume" in capsys.readouterr().err
    # a fresh run never overwrites an existing run directory
    with pytest.raises(ConfigError, match="exists and is not empty"):
        train(make_config(overrides=small(tiny, tmp_path, episodes=2, run_name="r")))


def test_record_every_writes_training_episodes_and_resume_continues_the_numbering(tiny, tmp_path):
    from saccl.review.recording import entity_row_counts

    cfg = make_config(overrides=small(tiny, tmp_path, episodes=5, run_name="rec", **{"log.record_every": 2}))
    summary = train(cfg)
    run_dir = Path(summary["run_dir"])
    episodes = read_csv(run_dir / "metrics" / "episodes.csv")
    files = sorted(p.name for p in (run_dir / "recordings").glob("*.rrd"))
    assert files == ["episode_000001.rrd", "episode_000003.rrd", "episode_000005.rrd"]
    for name in files:
        n = int(name[8:14])
        steps = int(episodes[n - 1]["steps"])
        # One pose row per env step plus the reset: the recording is of that very training episode.
        assert entity_row_counts(run_dir / "recordings" / name, static=False)["/world/robot"] == steps + 1
    resumed = train(load_run_config(run_dir, {"episodes": 7}), resume=run_dir)
    assert resumed["episodes"] == 7
    files = sorted(p.name for p in (run_dir / "recordings").glob("*.rrd"))
    assert files[-1] == "episode_000007.rrd" and len(files) == 4  # continues at 6, 7: records the 7th


def test_no_recorder_is_built_when_recording_is_off(tiny, tmp_path):
    summary = train(make_config(overrides=small(tiny, tmp_path, episodes=2, run_name="norec")))
    assert not (Path(summary["run_dir"]) / "recordings").exists()


def test_a_checkpoint_directory_loads_as_the_policy_of_that_episode(tiny, tmp_path):
    summary = train(make_config(overrides=small(tiny, tmp_path, episodes=8, run_name="ck")))
    run_dir = Path(summary["run_dir"])
    final_actor, _ = load_policy(run_dir)
    ckpts = list_checkpoints(run_dir)
    last_actor, cfg = load_policy(ckpts[-1])  # the end-of-run checkpoint holds the final policy
    for a, b in zip(final_actor.state_dict().values(), last_actor.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    earlier, _ = load_policy(ckpts[0])  # an earlier one differs: it is that episode's policy
    assert any(
        not torch.equal(a, b)
        for a, b in zip(earlier.state_dict().values(), final_actor.state_dict().values(), strict=True)
    )
    assert cfg.scenario == str(tiny)


def test_sigterm_stops_cleanly_with_a_checkpoint_and_the_run_resumes(tiny, tmp_path):
    over = small(
        tiny,
        tmp_path,
        **{"checkpoint.every_episodes": 1000, "eval.every_episodes": 1000, "log.tensorboard": False},
    )
    args = [
        PY,
        str(ROOT / "train" / "sac.py"),
        "--scenario",
        str(tiny),
        "--out",
        str(tmp_path),
        "--run-name",
        "term",
        "--episodes",
        "100000",
        "--threads",
        "1",
    ]
    for key, value in over.items():
        if key not in ("scenario", "out_dir", "run_name", "threads"):
            args += ["--set", f"{key}={json.dumps(value)}"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    run = tmp_path / "term"
    episodes_csv = run / "metrics" / "episodes.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not episodes_csv.exists() or len(read_csv(episodes_csv)) < 3):
        assert proc.poll() is None, proc.stdout.read()[-2000:]
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out[-2000:]
    assert "SIGTERM: stopping at the end of this episode" in out
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stop_reason"] == "signal SIGTERM" and 3 <= summary["episodes"] < 100000
    # no periodic checkpoint was due: this one was written because of the signal, with the policy
    ckpt = latest_checkpoint(run)
    assert ckpt is not None and int(ckpt.name.split("_")[1]) == summary["episodes"]
    assert (ckpt / "policy.pt").exists() and (run / "policy.pt").exists()
    resumed = train(load_run_config(run, {"episodes": summary["episodes"] + 2}), resume=run)
    assert resumed["episodes"] == summary["episodes"] + 2


def test_a_run_asked_to_stop_does_not_wait_for_a_background_validation():
    """A validation of several sources can take minutes; a stop signal leaves it to the checkpoint."""
    from types import SimpleNamespace

    from saccl.training.loop import _Loop

    class Busy:  # a validation still running
        def ready(self):
            return False

        def next(self):
            raise AssertionError("waited for the validation")

    pending = [{"episode": 200}]
    loop = SimpleNamespace(validator=Busy(), _arrived=[], s=SimpleNamespace(pending_evals=pending))
    assert _Loop.read_validations(loop, 400, wait=False) is False
    assert pending == [{"episode": 200}]  # still pending: the checkpoint keeps it
    with pytest.raises(AssertionError, match="waited"):
        _Loop.read_validations(loop, 400)
    # After an episode with the signal received, the due validation is not waited for; the resumed run's
    # start reads it, waiting, where the run would have read it.
    cfg = SimpleNamespace(
        eval=SimpleNamespace(every_episodes=200), checkpoint=SimpleNamespace(every_episodes=200)
    )
    counters = SimpleNamespace(episodes=401)
    loop.s.counters, loop.cfg = counters, cfg
    loop.budget_spent = lambda start=False: None
    loop.stop_signal = SimpleNamespace(received="SIGTERM")
    loop.read_validations = lambda up_to, wait=True: _Loop.read_validations(loop, up_to, wait=wait)
    assert _Loop.after_episode(loop) == "signal SIGTERM" and pending == [{"episode": 200}]
    with pytest.raises(AssertionError, match="waited"):
        _Loop.start(loop)


def test_a_run_from_before_the_removed_options_is_refused_naming_the_commit_that_reads_it(tiny, tmp_path):
    """Options deleted for measuring no gain: an old run's config.yaml, checkpoint or policy that holds one,
    at any value, gets one line naming the option and the last commit that reads it."""
    import yaml

    from saccl.evaluation.policy_file import READS_OLD_FILES

    base = small(tiny, tmp_path)
    train(make_config(overrides={**base, "episodes": 4, "run_name": "old"}))
    config_file = tmp_path / "old" / "config.yaml"
    for dotted, value in (("env.reward.approach", 0.0), ("replay.n_step", 1), ("guide", {"policy": "none"})):
        old = yaml.safe_load(config_file.read_text())
        *parents, last = dotted.split(".")
        node = old
        for part in parents:
            node = node[part]
        node[last] = value
        bad = tmp_path / dotted / "config.yaml"
        bad.parent.mkdir()
        bad.write_text(yaml.safe_dump(old))
        with pytest.raises(
            ConfigError, match=rf"{dotted}: option removed.*commit {READS_OLD_FILES} still reads it"
        ):
            make_config(yaml.safe_load(bad.read_text()))


def test_retired_options_read_at_their_one_value_and_are_refused_at_any_other():
    """``sac.compile``, ``drive.allow_reverse``, ``reward.obstacle_range_m`` and ``declare_below_p`` are gone:
    every committed run's config holds them at the value saccl now always uses, or not at all, and still
    loads (the shipped policies too); any other value is one line naming the option and the last commit
    that has it."""
    import yaml

    from saccl.evaluation.policy_file import read_policy

    path = ROOT / "results" / "world" / "world_s0" / "config.yaml"
    before = path.read_bytes()
    committed = yaml.safe_load(before)
    assert committed["sac"]["compile"] is False and committed["env"]["drive"]["allow_reverse"] is True
    assert not hasattr(make_config(committed).sac, "compile")
    assert path.read_bytes() == before  # read, not rewritten
    shipped = read_policy(ROOT / "assets" / "policies" / "saccl-fixed.pt")  # its config holds all three
    assert not hasattr(shipped.env.drive, "allow_reverse")
    gated = yaml.safe_load((ROOT / "results" / "several" / "several_gate_s0" / "config.yaml").read_text())
    assert gated["env"]["declare_below_p"] == 0.05 and make_config(gated).env.declare
    retired = (  # the option, a value it no longer takes, the last commit that has it
        ("sac.compile", True, "51eb230"),
        ("env.drive.allow_reverse", False, "51eb230"),
        ("env.reward.obstacle_range_m", 2.0, "51eb230"),
        ("env.declare_below_p", None, "9466903"),
    )
    for dotted, value, commit in retired:
        bad = yaml.safe_load(before)
        *parents, last = dotted.split(".")
        node = bad
        for part in parents:
            node = node[part]
        node[last] = value
        with pytest.raises(ConfigError, match=rf"{dotted}: option removed.*commit {commit} still reads"):
            make_config(bad)


def test_the_config_reference_tables_are_made_from_the_fields():
    """docs/training.md's field tables are regenerated from TrainConfig (docs/tools/config_tables.py): a
    page that has drifted from the fields is rewritten to them, and the committed page already is."""
    import runpy

    tool = runpy.run_path(str(ROOT / "docs" / "tools" / "config_tables.py"))
    page = (ROOT / "docs" / "training.md").read_text()
    assert tool["render"](page) == page, "python docs/tools/config_tables.py"
    stale = page.replace("| `sac.gamma` | `0.99` |", "| `sac.gamma` | `0.9` |")
    assert stale != page and tool["render"](stale) == page
    assert "collector.kind" in page and "curriculum.regions" in page


def test_a_curriculum_over_the_number_of_sources_trains_and_is_checked(tmp_path, capsys):
    from saccl.task.catalog import save_scenario
    from saccl.task.scenario import Scenario, SourceSpec

    multi = Scenario(
        name="tiny_multi",
        arena=(6.0, 6.0),
        success_radius_m=1.0,
        max_steps=20,
        source=SourceSpec(count=(0, 2), min_separation_m=2.5),
    )
    path = save_scenario(multi, tmp_path / "multi.yaml")
    extra = {"env.declare": True, "env.observation.found": True, "curriculum.source_counts": [1]}
    cfg = make_config(overrides=small(path, tmp_path, episodes=5, run_name="counts", **extra))
    summary = train(cfg)
    assert [h["stage"] for h in summary["curriculum"]["history"]] == [0, 1]
    regions = [r["region"] for r in read_csv(tmp_path / "counts" / "metrics" / "episodes.csv")]
    assert regions == ["K<=1"] * 3 + ["all"] * 2
    argv = ["--scenario", str(path), "--episodes", "2", "--out", str(tmp_path / "bad")]
    argv += ["--set", "env.declare=true", "--set", "env.observation.found=true"]
    assert _cli().main([*argv, "--set", "curriculum.source_counts=[2]"]) == 2
    assert "curriculum.source_counts: needs a scenario of several sources" in capsys.readouterr().err
