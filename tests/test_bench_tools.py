"""The bench scripts' pure parts: the profile's buckets, the time-to-success reading of a run, and the wheel
bench behind the robot's sphere wheels."""

import csv
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


profile = _load("profile_train")
tts = _load("time_to_success")

TRAIN = "train (saccl/training/loop.py:520)"


RUN = "_Loop.run (saccl/training/loop.py:200)"
LEARN = ["_Loop.learn (saccl/training/loop.py:240)", "_Loop.update (saccl/training/loop.py:270)"]


@pytest.mark.parametrize(
    "below, bucket",
    [
        (
            [RUN, *LEARN, "_UpdateStep.update (saccl/agents/learner.py:134)", "Learner._step (x.py:1)"],
            "update",
        ),
        (
            [RUN, *LEARN, "TensorDictReplayBuffer.sample (torchrl/data/replay_buffers/tensordict.py:481)"],
            "replay",
        ),
        (
            [
                RUN,
                *LEARN,
                "_UpdateStep.update (saccl/agents/learner.py:136)",
                "update_priorities (replay.py:195)",
            ],
            "replay",
        ),
        (
            [
                "_ProcessLoop.run (saccl/training/loop.py:500)",
                "CollectorProcess.next (saccl/training/workers.py:1)",
                "_Worker.recv (saccl/training/workers.py:1)",
            ],
            "waiting for the collector",
        ),
        (
            [
                RUN,
                "EnvBase.step (torchrl/envs/common.py:2391)",
                "GymWrapper._step (torchrl/envs/libs/gym.py:1)",
                "RadSearchEnv.step (saccl/task/env.py:280)",
            ],
            "env: simulation",
        ),
        (
            [RUN, "EnvBase.step (torchrl/envs/common.py:2391)", "RewardSum._step (_reward.py:554)"],
            "env: TorchRL wrapper",
        ),
        ([RUN, "Module._wrapped_call_impl (torch/nn/modules/module.py:1778)"], "policy"),
        ([RUN, "_maybe_delay_init.<locals>.wrapper (torchrl/data/replay_buffers/base.py:118)"], "replay"),
        ([RUN, "_Loop.after_episode (loop.py:1)", "_Loop.validate (saccl/training/loop.py:443)"], "eval"),
        (["_Loop.finish (loop.py:1)", "_Loop.validate (saccl/training/loop.py:443)"], "eval"),
        (["_Loop.finish (loop.py:1)", "_Loop.checkpoint (saccl/training/loop.py:1)"], "checkpoint"),
        (["build (saccl/training/loop.py:80)", "make_env (saccl/training/envs.py:1)"], "setup"),
        ([RUN, "step_mdp (torchrl/envs/utils.py:491)"], "loop glue"),
        ([], "loop glue"),
    ],
)
def test_profile_buckets(below, bucket):
    assert profile.classify(["<module> (<string>:5)", TRAIN, *below]) == bucket


def test_samples_outside_train_are_not_counted(tmp_path):
    raw = tmp_path / "raw.txt"
    raw.write_text(
        "<module> (<string>:5);_find_and_load (<frozen importlib._bootstrap>:1176) 40\n"
        f"<module> (<string>:5);{TRAIN};{RUN};{';'.join(LEARN)};_UpdateStep.update (learner.py:134) 7\n"
        f"<module> (<string>:5);{TRAIN};{RUN};Module._wrapped_call_impl (torch/nn/modules/module.py:1778) 3\n"
    )
    assert dict(profile.parse_raw(raw)) == {"update": 7, "policy": 3}


def _write(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_first_reach_is_the_first_validation_at_or_above_the_level(tmp_path):
    run = tmp_path / "run"
    _write(run / "metrics" / "episodes.csv", [{"episode": e, "wall_s": 10.0 * e} for e in range(1, 301)])
    _write(
        run / "metrics" / "eval.csv",
        [
            {"episode": 100, "env_steps": 1000, "success_rate": 0.5, "eval_s": 3.0},
            {"episode": 200, "env_steps": 2000, "success_rate": 0.92, "eval_s": 3.0},
            {"episode": 300, "env_steps": 3000, "success_rate": 0.95, "eval_s": 3.0},
        ],
    )
    r90 = tts.first_reach(run, 0.90)
    assert (r90["episode"], r90["env_steps"], r90["wall_s"]) == (200, 2000, 2003.0)
    assert tts.first_reach(run, 0.95)["episode"] == 300
    assert tts.first_reach(run, 0.99) is None


def test_sphere_wheels_turn_as_rolling_predicts_and_cylinders_scrub():
    wheels = _load("bench_wheels")
    sphere = wheels.World((10.0, 10.0), obstacle_slots=0)
    cylinder = wheels.CylinderWheels((10.0, 10.0), obstacle_slots=0)
    for left, right in ((-8.0, 8.0), (4.0, 8.0)):  # a spin and an arc
        rolls = wheels.yaw_rate_ratio(sphere, left, right, seconds=1.0)
        assert abs(rolls - 1.0) < 0.02
        assert wheels.yaw_rate_ratio(cylinder, left, right, seconds=1.0) < rolls - 0.03
