"""The ablation sweep: job order and command (the default subprocess engine), and the Ray engine: each job a
Ray task, and a task whose worker is SIGKILLed in the middle is retried and resumes from its checkpoint."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import pytest

from saccl.config import ConfigError
from saccl.experiments.jobs import Job, SweepConfig, command, job_state, plan
from saccl.training.checkpoint import list_checkpoints


def test_default_engine_command_and_order_are_unchanged():
    cfg = SweepConfig(scenarios=("fixed",), seeds={"saccl": 1, "saccl_belief": 1})
    assert cfg.engine == "subprocess"
    assert [j.name for j in plan(cfg)] == ["fixed__saccl_belief__0", "fixed__saccl__0"]
    cmd = command(cfg, Job("fixed", "saccl", 0), "new")
    assert cmd[cmd.index("--threads") + 1] == "1"
    assert cmd[-2:] == ["--set", "checkpoint.every_episodes=100"]
    assert command(cfg, Job("fixed", "saccl", 0), "partial")[-2:] == [
        "--resume",
        str(cfg.runs_dir / "fixed__saccl__0"),
    ]
    resume = command(SweepConfig(num_cpus=2), Job("fixed", "saccl", 0), "partial")
    assert resume[resume.index("--threads") + 1] == "2"  # a resumed run gets the engine's threads too


def test_the_subprocess_engine_gives_each_job_num_cpus_threads(tmp_path, monkeypatch):
    import saccl.experiments.sweep as sweep

    started = []

    class FakeTraining:
        returncode = 0

        def __init__(self, argv, env, **_kw):
            started.append((argv, env))

        def poll(self):
            return 0

    monkeypatch.setattr(sweep.subprocess, "Popen", FakeTraining)
    monkeypatch.setattr(sweep.time, "sleep", lambda _s: None)
    cfg = SweepConfig(scenarios=("fixed",), seeds={"saccl": 1}, runs_dir=tmp_path, parallel=1, num_cpus=2)
    sweep.run_sweep(cfg, log=lambda _m: None)
    ((argv, env),) = started
    assert argv[argv.index("--threads") + 1] == "2" and env["OMP_NUM_THREADS"] == "2"


def test_grid_runs_seed_by_seed_after_the_default_methods_seed_0():
    """Seed 0 of every variant in every scenario comes before any seed 1, so a stopped sweep has a first
    run on each side of as many of the paper's orderings as it could."""
    cfg = SweepConfig(scenarios=("fixed", "free"), seeds={"saccl": 2, "sac": 1, "saccl_belief": 2})
    assert [j.name for j in plan(cfg)] == [
        "fixed__saccl_belief__0",
        "free__saccl_belief__0",
        "fixed__saccl__0",
        "fixed__sac__0",
        "free__saccl__0",
        "free__sac__0",
        "fixed__saccl__1",
        "fixed__saccl_belief__1",
        "free__saccl__1",
        "free__saccl_belief__1",
    ]


def test_engine_options_are_checked():
    with pytest.raises(ConfigError, match="engine"):
        SweepConfig(engine="slurm")
    with pytest.raises(ConfigError, match="num_cpus"):
        SweepConfig(num_cpus=0)
    assert (
        Job("/tmp/x/tiny.yaml", "sac", 1).name == "tiny__sac__1"
    )  # a scenario file names the run by its stem


def _train_process(runs_dir: Path) -> tuple[int, int] | None:
    """(pid, parent pid) of a running ``train/sac.py`` of a run under ``runs_dir`` (a test's own folder:
    another suite on the same machine may train a run of the same name)."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if any(c.endswith(b"sac.py") for c in cmd) and str(Path(runs_dir).resolve()).encode() in b" ".join(
            cmd
        ):
            return int(entry.name), int(stat.rsplit(")", 1)[1].split()[1])
    return None


@pytest.mark.slow
def test_ray_engine_retries_a_killed_job_from_its_checkpoint(tiny, tmp_path):
    ray = pytest.importorskip("ray")
    from saccl.experiments.ray_sweep import run_sweep_ray

    settings = {
        "agent.hidden_sizes": [16, 16],
        "sac.batch_size": 32,
        "sac.random_steps": 20,
        "sac.learning_starts": 20,
        "replay.capacity": 5000,
        "eval.n_cases": 3,
        "eval.every_episodes": 4,
        "eval.target_success": None,
        "log.progress": False,
        "log.tensorboard": False,
        "curriculum.episodes_per_region": 3,
    }
    cfg = SweepConfig(
        scenarios=(str(tiny),),
        seeds={"sac": 1},
        episodes=8,
        runs_dir=tmp_path / "sweep",
        parallel=1,
        checkpoint_every=2,
        engine="ray",
        overrides=settings,
    )
    name = "tiny__sac__0"
    run = cfg.runs_dir / name
    killed: list[int] = []

    def kill_worker_after_a_checkpoint() -> None:
        deadline = time.time() + 240
        while time.time() < deadline:
            found = _train_process(cfg.runs_dir)
            if found and list_checkpoints(run):  # a complete one: a .tmp being written is not
                os.kill(found[1], signal.SIGKILL)  # the Ray worker running the task
                killed.append(found[1])
                return
            time.sleep(0.05)

    watcher = threading.Thread(target=kill_worker_after_a_checkpoint, daemon=True)
    watcher.start()
    lines: list[str] = []
    states = run_sweep_ray(cfg, log=lines.append)
    watcher.join(timeout=5)
    assert not ray.is_initialized()  # the local Ray it started is shut down
    assert killed, "the worker was never killed"
    assert states == {name: "done"}, lines
    log = (cfg.runs_dir / f"{name}.log").read_text()
    assert log.count("[sweep:ray] start") == 1 and log.count("[sweep:ray] resume") == 1, log[-3000:]
    assert "resumed from ckpt_" in log
    summary = json.loads((run / "summary.json").read_text())
    assert summary["episodes"] == 8 and summary["stop_reason"] == "budget"
    with open(run / "metrics" / "episodes.csv", newline="") as f:
        assert [int(r["episode"]) for r in csv.DictReader(f)] == list(range(1, 9))
    assert _train_process(cfg.runs_dir) is None  # no orphan trainer


def test_a_checkpoint_left_half_written_by_a_kill_is_not_resumable(tmp_path):
    """A job killed while writing its first checkpoint leaves ``ckpt_*.tmp``: the sweep starts it anew (it
    used to call it partial, and every retry failed on "no checkpoint to resume from")."""
    run = tmp_path / "fixed__sac__0"
    (run / "checkpoints" / "ckpt_00000002.tmp").mkdir(parents=True)
    assert job_state(run) == "new"
    (run / "checkpoints" / "ckpt_00000002").mkdir()
    assert job_state(run) == "partial"


def test_a_finished_run_resumed_past_its_end_is_partial_again(tmp_path):
    """``--resume RUN --episodes N`` on a finished run, stopped before N: its summary and policy.pt still
    describe the old end, but its newest checkpoint is later, so the sweep resumes it instead of scoring
    the old policy."""
    run = tmp_path / "fixed__sac__0"
    (run / "checkpoints" / "ckpt_00000300").mkdir(parents=True)
    (run / "policy.pt").write_bytes(b"x")
    (run / "summary.json").write_text(json.dumps({"stop_reason": "budget", "episodes": 300}))
    assert job_state(run) == "done"
    (run / "checkpoints" / "ckpt_00000400").mkdir()
    assert job_state(run) == "partial"


def test_a_run_with_another_budget_is_refused_by_the_sweep_and_the_page(tmp_path, capsys):
    """Every run of a grid has the sweep's budget: a run trained with another (an earlier --episodes) is
    named in one line, before anything trains or is scored."""
    from saccl.config import save_file
    from saccl.experiments import ablation, sweep
    from saccl.training import make_config

    cfg = SweepConfig(scenarios=("fixed",), seeds={"sac": 1}, episodes=3000, runs_dir=tmp_path)
    run = tmp_path / "fixed__sac__0"
    run.mkdir()
    save_file(
        make_config(variant="sac", overrides={"episodes": 3000, "max_wall_clock_s": 7200.0}),
        run / "config.yaml",
    )
    sweep.check_budgets(cfg)  # the same budget: fine
    save_file(
        make_config(variant="sac", overrides={"episodes": 200, "max_wall_clock_s": 7200.0}),
        run / "config.yaml",
    )
    with pytest.raises(ConfigError, match=r"fixed__sac__0: trained with episodes=200, the sweep's is 3000"):
        sweep.run_sweep(cfg, log=lambda _m: None)
    with pytest.raises(ConfigError, match="trained with episodes=200"):
        ablation.collect(cfg, baselines=(), log=lambda _m: None)
    assert sweep.main(["--runs-dir", str(tmp_path), "--scenarios", "fixed"]) == 2
    assert capsys.readouterr().err.startswith("error: runs_dir: ")
    assert sweep.main(["--parallel", "0"]) == 2
    assert "error: parallel: must be >= 1" in capsys.readouterr().err


def test_a_follow_up_grid_trains_from_its_recipe_and_refuses_runs_without_it(tmp_path, capsys, monkeypatch):
    """``--grid paper``: every job starts from ``train/configs/paper.yaml`` (``--config``), and a run in its
    folder that was trained without the recipe's values (the default networks) is refused like another
    budget; snapshot episodes lie inside the budget."""

    from saccl.config import save_file
    from saccl.experiments import sweep
    from saccl.experiments.jobs import FOLLOW_UP_CHANGES, FOLLOW_UPS, ROOT, follow_up

    assert set(FOLLOW_UP_CHANGES) == set(FOLLOW_UPS)  # the page says what each one changes
    paper = dataclasses.replace(follow_up("paper"), runs_dir=tmp_path)
    cmd = command(paper, plan(paper)[0], "new")
    assert cmd[cmd.index("--config") + 1] == str(ROOT / "train" / "configs" / "paper.yaml")
    assert {"agent.hidden_sizes", "curriculum.mode", "episodes"} <= set(paper.recipe_keys())
    planned = paper.planned_config("saccl")
    assert planned.agent.hidden_sizes == (256, 256) and planned.episodes == 8000
    run = tmp_path / "fixed__saccl__0"
    run.mkdir()
    save_file(planned, run / "config.yaml")
    sweep.check_budgets(paper)
    save_file(
        dataclasses.replace(planned, agent=SweepConfig().planned_config("saccl").agent), run / "config.yaml"
    )
    with pytest.raises(
        ConfigError, match=r"trained with agent.hidden_sizes=\(128, 128\), the sweep's is \(256, 256\)"
    ):
        sweep.check_budgets(paper)
    with pytest.raises(ConfigError, match="snapshot_episodes"):
        dataclasses.replace(paper, snapshot_episodes=(8000,))
    assert paper.overrides["eval.min_train_success"] == 0.0  # a validated snapshot at 3000, however it does
    chosen = []
    monkeypatch.setattr(
        sweep, "run_sweep", lambda c, **_k: chosen.append(c) or {j.name: "done" for j in plan(c)}
    )
    assert sweep.main(["--grid", "lstm", "--runs-dir", str(tmp_path / "l")]) == 0
    assert chosen[0].seeds == {"sac_lstm": 2} and chosen[0].scenarios == ("fixed", "free")
    assert chosen[0].runs_dir == tmp_path / "l" and chosen[0].recipe is None
    assert sweep.main(["--grid", "paper", "--scenarios", "fixed"]) == 0
    assert chosen[1].scenarios == ("fixed",) and chosen[1].runs_dir == ROOT / "results" / "paper"
    monkeypatch.chdir(ROOT)
    relative = SweepConfig(recipe=Path("train/configs/paper.yaml"))
    assert relative.recipe == ROOT / "train" / "configs" / "paper.yaml"  # the trainers run in ROOT
    monkeypatch.undo()
    assert sweep.main(["--grid", "lstm", "--parallel", "0"]) == 2
    assert "error: parallel: must be >= 1" in capsys.readouterr().err


def test_a_scenario_file_named_like_a_built_in_does_not_take_over_its_runs(tmp_path):
    """`my/fixed.yaml` names its runs `fixed__...` too: a runs dir holding the built-in fixed's runs is
    refused for it, instead of counting them as its own."""
    import shutil

    from saccl.config import save_file
    from saccl.experiments import sweep
    from saccl.task.catalog import _builtin_dir
    from saccl.training import make_config

    mine = tmp_path / "my" / "fixed.yaml"
    mine.parent.mkdir()
    shutil.copy(str(_builtin_dir().joinpath("fixed.yaml")), mine)
    run = tmp_path / "runs" / "fixed__sac__0"
    run.mkdir(parents=True)
    budget = {"episodes": 3000, "max_wall_clock_s": 7200.0}
    save_file(make_config(variant="sac", overrides=budget), run / "config.yaml")  # scenario: fixed
    builtin = SweepConfig(scenarios=("fixed",), seeds={"sac": 1}, runs_dir=tmp_path / "runs")
    sweep.check_budgets(builtin)
    with pytest.raises(ConfigError, match=r"holds a run of 'fixed' / 'sac' / seed 0, not this job's"):
        sweep.check_budgets(SweepConfig(scenarios=(str(mine),), seeds={"sac": 1}, runs_dir=tmp_path / "runs"))


def test_a_live_run_is_never_deleted_as_new(tmp_path):
    """A run directory without a checkpoint is deleted and started over, unless a training process holds
    its lock (a second sweep on the same folder): then the job is skipped."""
    from saccl.experiments import sweep
    from saccl.safeio import RunLock

    # A budget that ends in seconds, should the lock be ignored and a training start.
    tiny = {"agent.hidden_sizes": [8], "sac.batch_size": 8, "eval.n_cases": 1, "log.progress": False}
    cfg = SweepConfig(
        scenarios=("fixed",),
        seeds={"sac": 1},
        runs_dir=tmp_path,
        episodes=1,
        max_wall_clock_s=60,
        overrides=tiny,
    )
    run = tmp_path / "fixed__sac__0"
    run.mkdir()
    (run / "metrics.csv").write_text("live\n")
    logs = []
    with RunLock(run):
        states = sweep.run_sweep(cfg, log=logs.append)
    assert states == {"fixed__sac__0": "new"} and (run / "metrics.csv").is_file()
    assert any("skip fixed__sac__0" in m and "in use" in m for m in logs)


@pytest.mark.slow
def test_ray_engine_does_not_retry_a_refused_job(tiny, tmp_path):
    """A trainer that refuses its job (exit 2: here a checkpoint folder with no manifest, so nothing to
    resume) fails the same way every time: the Ray engine gives up on it at once, without retries."""
    pytest.importorskip("ray")
    from saccl.experiments.ray_sweep import run_sweep_ray

    cfg = SweepConfig(
        scenarios=(str(tiny),), seeds={"sac": 1}, episodes=4, runs_dir=tmp_path, parallel=1, engine="ray"
    )
    name = "tiny__sac__0"
    (tmp_path / name / "checkpoints" / "ckpt_00000002").mkdir(parents=True)
    lines: list[str] = []
    states = run_sweep_ray(cfg, log=lines.append)
    assert states == {name: "partial"}
    assert any("gave up" in m and "refused the job (exit 2" in m for m in lines), lines
    log = (tmp_path / f"{name}.log").read_text()
    assert log.count("[sweep:ray] resume") == 1, log  # tried once, not max_retries + 1 times


@pytest.mark.slow
def test_a_stopped_or_killed_sweep_leaves_its_trainings_checkpointed(tiny, tmp_path):
    """SIGTERM to the sweep reaches its training, which checkpoints and stops (the job is then partial);
    a sweep killed outright (SIGKILL) still stops its training cleanly (parent-death signal), with no
    trainer left behind holding the run."""
    import subprocess
    import sys

    out = tmp_path / "runs"
    script = f"""
from pathlib import Path
from saccl.experiments.sweep import SweepConfig, run_sweep
tiny = {{"agent.hidden_sizes": [8], "sac.batch_size": 8, "sac.random_steps": 8, "sac.learning_starts": 8,
        "eval.n_cases": 1, "eval.every_episodes": 1000, "log.progress": False, "log.tensorboard": False,
        "replay.capacity": 5000}}
cfg = SweepConfig(scenarios=({str(tiny)!r},), seeds={{"sac": 1}}, episodes=100000, runs_dir=Path({str(out)!r}),
                  parallel=1, checkpoint_every=2, overrides=tiny)
print(run_sweep(cfg, log=lambda m: None), flush=True)
"""
    name = "tiny__sac__0"
    run = out / name

    def sweep_until_a_checkpoint(after: int) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
        deadline = time.time() + 120
        while time.time() < deadline:
            ckpts = list_checkpoints(run)
            if ckpts and int(ckpts[-1].name.split("_")[-1]) > after and _train_process(out):
                return proc
            time.sleep(0.1)
        proc.kill()
        raise AssertionError("no checkpoint within 120 s")

    proc = sweep_until_a_checkpoint(0)
    proc.send_signal(signal.SIGTERM)
    stdout, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0 and f"'{name}': 'partial'" in stdout
    first = json.loads((run / "summary.json").read_text())
    assert first["stop_reason"] == "signal SIGTERM" and _train_process(out) is None

    proc = sweep_until_a_checkpoint(first["episodes"])  # it resumed; now kill the sweep outright
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.time() + 120
    while _train_process(out) is not None and time.time() < deadline:
        time.sleep(0.2)
    orphan = _train_process(out)
    if orphan is not None:  # do not leave it training for 100000 episodes after the test
        os.kill(orphan[0], signal.SIGKILL)
    assert orphan is None, "the training outlived its sweep"
    second = json.loads((run / "summary.json").read_text())
    assert second["stop_reason"] == "signal SIGTERM" and second["episodes"] > first["episodes"]
    assert job_state(run) == "partial"


def test_the_committed_grids_hold_only_finished_runs_of_their_budget():
    """``results/ablation`` (the sweep's default runs dir) and the follow-up grids' folders are committed:
    every run folder there is a job of its grid, finished (``done``: a clone that lacks its checkpoints must
    not retrain it), trained with the grid's budget, with a policy that loads without executing code; and
    none of the sweep's bulky working files is tracked (of the snapshots, only those the page scores)."""
    import importlib.util
    import subprocess

    from saccl.evaluation.policy_file import read_policy
    from saccl.experiments.jobs import FOLLOW_UPS, ROOT, check_budgets, follow_up

    cfg = SweepConfig()
    assert cfg.runs_dir == Path("results/ablation")
    spec = importlib.util.spec_from_file_location("results_cli", ROOT / "eval" / "results.py")
    results_cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results_cli)
    assert results_cli.SWEEP_RUNS_DIR == cfg.runs_dir  # the page's default is the sweep's
    for grid_cfg in (cfg, *(follow_up(name) for name in FOLLOW_UPS)):
        rel = grid_cfg.runs_dir.relative_to(ROOT) if grid_cfg.runs_dir.is_absolute() else grid_cfg.runs_dir
        grid = ROOT / rel
        jobs = {j.name for j in plan(grid_cfg)}
        ls = subprocess.run(["git", "ls-files", str(rel)], cwd=ROOT, capture_output=True, text=True)
        if ls.returncode != 0:
            pytest.skip("not a git checkout")
        tracked = ls.stdout.split()
        runs = sorted({Path(f).parts[2] for f in tracked if len(Path(f).parts) > 3} - {"baselines"})
        assert set(runs) <= jobs, f"not jobs of the grid: {set(runs) - jobs}"
        check_budgets(dataclasses.replace(grid_cfg, runs_dir=grid))
        for name in runs:
            assert job_state(grid / name) == "done", name
            read_policy(grid / name / "policy.pt")
        scored = {f"policy_ep{e:06d}.pt{x}" for e in grid_cfg.snapshot_episodes for x in ("", ".sha256")}
        for name in runs:  # a fresh clone scores the snapshot rows too
            ended = json.loads((grid / name / "summary.json").read_text())["episodes"]
            for e in (e for e in grid_cfg.snapshot_episodes if e < ended):
                assert f"{rel}/{name}/snapshots/policy_ep{e:06d}.pt" in tracked, name
        bulky = [
            f
            for f in tracked
            if any(p in Path(f).parts for p in ("checkpoints", "tb"))
            or ("snapshots" in Path(f).parts and Path(f).name not in scored)
        ]
        assert not bulky
        assert all((ROOT / f).stat().st_size < 2_000_000 for f in tracked)


def test_the_results_command_holds_the_follow_ups_only_for_the_committed_grid(tmp_path, monkeypatch):
    """`python eval/results.py` (from any directory) puts the follow-up grids on the page; a page of another
    runs folder or budget holds that grid alone."""
    import importlib.util

    from saccl.experiments import ablation
    from saccl.experiments.jobs import FOLLOW_UPS, ROOT

    spec = importlib.util.spec_from_file_location("results_cli", ROOT / "eval" / "results.py")
    results_cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results_cli)
    pages = []
    monkeypatch.setattr(ablation, "collect", lambda cfg, **_k: [])
    monkeypatch.setattr(ablation, "results_page", lambda grids, figs, **k: pages.append(k) or "page")
    monkeypatch.chdir(tmp_path)  # not the checkout: the default runs folder is still the committed one
    assert results_cli.main(["--out", str(tmp_path / "r.md")]) == 0
    assert [name for name, _cfg, _grids in pages[0]["follow_ups"]] == list(FOLLOW_UPS)
    assert pages[0]["cfg"].runs_dir == Path("results/ablation")
    assert (
        results_cli.main(["--out", str(tmp_path / "r.md"), "--runs-dir", str(tmp_path), "--episodes", "5"])
        == 0
    )
    assert pages[1]["follow_ups"] == []


def test_a_grid_that_continues_another_trains_only_the_episodes_beyond_its_runs_end(tiny, tmp_path):
    """A grid at a larger budget that ``continues`` another starts each job as a copy of that grid's
    finished run, which is left as it was, and trains only the episodes past its end, as an uninterrupted
    run of the larger budget does, row for row; its config carries the new budget and place. A
    source trained with other values of the grid's keys, or without its end checkpoint (a fresh clone keeps
    none), is not copied: that job starts at episode 0. One that stopped on its target is copied finished."""
    from saccl.config import load_file
    from saccl.experiments.jobs import continue_runs
    from saccl.experiments.sweep import run_sweep
    from saccl.training.config import saved_config

    small = {"agent.hidden_sizes": [8], "sac.batch_size": 8, "sac.random_steps": 8, "sac.learning_starts": 8,
             "eval.n_cases": 1, "eval.every_episodes": 1000, "log.progress": False, "log.tensorboard": False,
             "replay.capacity": 5000}  # fmt: skip
    short = SweepConfig(
        scenarios=(str(tiny),), seeds={"sac": 1}, episodes=2, runs_dir=tmp_path / "short", parallel=1,
        checkpoint_every=1, overrides=small,
    )  # fmt: skip
    assert run_sweep(short, log=lambda _m: None) == {"tiny__sac__0": "done"}
    longer = dataclasses.replace(short, episodes=4, runs_dir=tmp_path / "long", continues=short.runs_dir)
    said: list[str] = []
    assert run_sweep(longer, log=said.append) == {"tiny__sac__0": "done"}
    assert any("tiny__sac__0 continues" in m and "from episode 2" in m for m in said)

    def rows(run: Path) -> list[dict[str, str]]:
        with (run / "metrics" / "episodes.csv").open(newline="") as f:
            return list(csv.DictReader(f))

    src, dst = short.runs_dir / "tiny__sac__0", longer.runs_dir / "tiny__sac__0"
    assert [r["episode"] for r in rows(dst)] == ["1", "2", "3", "4"] and rows(dst)[:2] == rows(src)
    uninterrupted = dataclasses.replace(short, episodes=4, runs_dir=tmp_path / "uninterrupted")
    assert run_sweep(uninterrupted, log=lambda _m: None) == {"tiny__sac__0": "done"}
    untimed = [{k: v for k, v in r.items() if k != "wall_s"} for r in rows(dst)]
    assert untimed == [  # bit for bit: losses, alpha, rewards
        {k: v for k, v in r.items() if k != "wall_s"} for r in rows(uninterrupted.runs_dir / "tiny__sac__0")
    ]
    assert json.loads((src / "summary.json").read_text())["episodes"] == 2
    assert json.loads((dst / "summary.json").read_text())["episodes"] == 4
    saved = saved_config(load_file(dst / "config.yaml"))
    assert saved.episodes == 4 and Path(saved.out_dir) == longer.runs_dir and saved.run_name == dst.name
    assert json.loads((dst / "continued_from.json").read_text())["episodes"] == 2

    said.clear()
    other = dataclasses.replace(
        longer, runs_dir=tmp_path / "other", overrides={**small, "sac.batch_size": 16}
    )
    assert continue_runs(other, log=said.append) == []
    assert "trains from episode 0" in said[0] and "sac.batch_size" in said[0]
    for ckpt in list_checkpoints(src):  # as on a fresh clone
        shutil.rmtree(ckpt)
    fresh = dataclasses.replace(longer, runs_dir=tmp_path / "fresh")
    assert continue_runs(fresh, log=said.append) == [] and "no checkpoint at its end" in said[-1]
    assert not (fresh.runs_dir / "tiny__sac__0").exists()
    summary = json.loads((src / "summary.json").read_text())
    (src / "summary.json").write_text(json.dumps({**summary, "stop_reason": "target_success"}))
    assert continue_runs(fresh, log=said.append) == ["tiny__sac__0"]  # it would have stopped there anyway
    assert job_state(fresh.runs_dir / "tiny__sac__0") == "done"


def test_max_jobs_trains_only_the_next_jobs_not_done(tmp_path, monkeypatch):
    """``--max-jobs 1`` starts the first job not done in run order and nothing after it, and exits 0 once
    that one is done (the rest of the grid waits for the next call)."""
    import saccl.experiments.sweep as sweep

    started = []

    class FakeTraining:
        returncode = 0

        def __init__(self, argv, env, **_kw):
            out = Path(argv[argv.index("--out") + 1]) / argv[argv.index("--run-name") + 1]
            started.append(out.name)
            out.mkdir(parents=True, exist_ok=True)
            (out / "policy.pt").write_bytes(b"")
            (out / "summary.json").write_text(json.dumps({"stop_reason": "budget", "episodes": 3000}))

        def poll(self):
            return 0

    monkeypatch.setattr(sweep.subprocess, "Popen", FakeTraining)
    monkeypatch.setattr(sweep.time, "sleep", lambda _s: None)
    argv = ["--scenarios", "fixed", "--runs-dir", str(tmp_path), "--parallel", "2", "--max-jobs", "1"]
    assert sweep.main(argv) == 0
    assert started == ["fixed__saccl_belief__0"]
    assert sweep.main(argv) == 0
    assert started == ["fixed__saccl_belief__0", "fixed__saccl__0"]
    assert job_state(tmp_path / "fixed__saccl__0") == "done"
    assert job_state(tmp_path / "fixed__sac_lstm__0") == "new"
    with pytest.raises(SystemExit) as err:
        sweep.main([*argv[:-1], "0"])
    assert err.value.code == 2
