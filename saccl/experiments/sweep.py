"""The ablation grid: every (scenario, variant, seed) trained with one budget, resumably, N at a time.

Each job is one ``train/sac.py`` process with ``num_cpus`` torch threads (default 1), in ``<runs_dir>/<scenario>__<variant>__<seed>``
(the name ``find_runs`` and ``bench/time_to_success.py`` expect). A job whose run finished (``summary.json``
with a budget, target or wall-clock stop) is skipped; one with a checkpoint resumes from it (``--resume``);
anything else starts over. So a sweep stopped at any moment (a session's end, SIGTERM, a crash) continues
where it was when the same command runs again. ``--max-jobs N`` trains only the next N jobs not done and
stops: a sitting or a cluster allocation too short for the grid takes it N runs at a time.

``engine="ray"`` (``--engine ray [--address ADDR]``) runs every job as a Ray task instead
(``saccl.experiments.ray_sweep``): the same command, ``num_cpus`` CPUs each, retried from its checkpoint
when it dies (docs/distributed.md).

``--grid paper`` (or ``lstm``, ``lstm_8000``) trains a follow-up grid instead (``saccl.experiments.jobs.FOLLOW_UPS``):
its own runs folder, recipe and budget, the same machinery. A grid that continues another at a larger budget
(``SweepConfig.continues``) starts each job as a copy of that grid's finished run, where its checkpoint is
kept.

Jobs run in a fixed order: seed 0 of the default method in every scenario first, then seed by seed (seed 0
of every variant in every scenario before any seed 1), so a stopped sweep has tested as many of the paper's
orderings as it could.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from saccl.config import ConfigError
from saccl.experiments.jobs import (
    FOLLOW_UPS,
    ROOT,
    Job,
    SweepConfig,
    check_budgets,
    clear_new_run,
    command,
    continue_runs,
    follow_up,
    job_env,
    job_state,
    on_parent_death,
    pending_jobs,
    plan,
)
from saccl.experiments.ray_sweep import run_sweep_ray

__all__ = ["FOLLOW_UPS", "Job", "SweepConfig", "check_budgets", "follow_up", "job_state", "plan", "run_sweep"]


def run_sweep(
    cfg: SweepConfig,
    *,
    log: Callable[[str], None] = print,
    address: str | None = None,
    max_jobs: int | None = None,
) -> dict[str, str]:
    """Train every job that is not done, ``cfg.parallel`` at a time (only the first ``max_jobs`` of them if
    given, in run order). Returns job name -> final state.

    SIGTERM / SIGINT are passed on to the running trainings, which checkpoint and exit; the sweep then
    returns, and the same call later resumes them. ``cfg.engine == "ray"``: every job a Ray task
    (``ray_sweep.run_sweep_ray``) on the cluster at ``address`` or a local one.
    """
    cfg = dataclasses.replace(cfg, runs_dir=cfg.runs_dir.resolve())  # the trainers run in ROOT
    check_budgets(cfg)
    continue_runs(cfg, log, max_jobs)
    if cfg.engine == "ray":
        return run_sweep_ray(cfg, address=address, log=log, max_jobs=max_jobs)
    cfg.runs_dir.mkdir(parents=True, exist_ok=True)
    done = sum(job_state(cfg.runs_dir / j.name) == "done" for j in plan(cfg))
    pending = pending_jobs(cfg, max_jobs)
    log(f"[sweep] {done} of {len(plan(cfg))} jobs done; {len(pending)} to run")
    running: dict[str, tuple[subprocess.Popen[bytes], object]] = {}
    stopping = False

    def stop(signum: int, _frame: object) -> None:
        nonlocal stopping
        stopping = True
        for proc, _ in running.values():
            proc.send_signal(signum)

    old = {s: signal.signal(s, stop) for s in (signal.SIGTERM, signal.SIGINT)}
    env = job_env(cfg)
    try:
        while pending or running:
            while pending and not stopping and len(running) < cfg.parallel:
                job = pending.pop(0)
                run_dir = cfg.runs_dir / job.name
                state = job_state(run_dir)
                if state == "new" and not clear_new_run(run_dir, log):
                    continue
                logf = open(cfg.runs_dir / f"{job.name}.log", "ab")  # noqa: SIM115 (closed on exit)
                log(f"[sweep] {'resume' if state == 'partial' else 'start'} {job.name}")
                proc = subprocess.Popen(
                    command(cfg, job, state),
                    stdout=logf,
                    stderr=subprocess.STDOUT,
                    env=env,
                    cwd=ROOT,
                    # Its own session: a Ctrl-C reaches it once, through the sweep; and a sweep that dies
                    # (even SIGKILLed) still stops it cleanly, with a checkpoint.
                    start_new_session=True,
                    preexec_fn=on_parent_death(signal.SIGTERM),  # noqa: PLW1509
                )
                running[job.name] = (proc, logf)
                if stopping:  # the signal came while it started: pass it on too
                    proc.send_signal(signal.SIGTERM)
            time.sleep(2.0)
            for name, (proc, logf) in list(running.items()):
                if proc.poll() is not None:
                    logf.close()  # type: ignore[attr-defined]
                    del running[name]
                    log(f"[sweep] {name}: exit {proc.returncode}, {job_state(cfg.runs_dir / name)}")
            if stopping and not running:
                break
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    return {j.name: job_state(cfg.runs_dir / j.name) for j in plan(cfg)}


def main(argv: Sequence[str] | None = None) -> int:
    from saccl.safeio import CliParser, int_in, run_cli

    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--grid",
        choices=("ablation", *FOLLOW_UPS),
        default="ablation",
        help="the ablation grid (default) or a follow-up of saccl.experiments.jobs.FOLLOW_UPS",
    )
    p.add_argument("--runs-dir", type=Path, help="default: the grid's")
    p.add_argument("--scenarios", help="comma-separated; default: the grid's")
    p.add_argument("--parallel", type=int, default=SweepConfig.parallel)
    p.add_argument("--engine", choices=("subprocess", "ray"), default=SweepConfig.engine)
    p.add_argument("--address", default=None, help="Ray engine: a cluster (auto, HOST:PORT); default local")
    p.add_argument("--num-cpus", type=int, default=SweepConfig.num_cpus, help="CPUs (torch threads) per job")
    p.add_argument("--max-retries", type=int, default=SweepConfig.max_retries)
    p.add_argument(
        "--max-jobs",
        type=int_in(1),
        default=None,
        help="train at most this many of the jobs not done, in run order, then stop (default: all); the "
        "same command later goes on with the next",
    )
    args = p.parse_args(argv)

    def sweep() -> int:
        grid = SweepConfig() if args.grid == "ablation" else follow_up(args.grid)
        scenarios = tuple(s.strip() for s in (args.scenarios or "").split(",") if s.strip())
        if args.scenarios is not None and not scenarios:
            raise ConfigError(
                f"expected comma-separated scenario names, got {args.scenarios!r}", "--scenarios"
            )
        chosen = {"runs_dir": args.runs_dir, "scenarios": scenarios}
        cfg = dataclasses.replace(
            grid,
            **{k: v for k, v in chosen.items() if v},
            parallel=args.parallel,
            engine=args.engine,
            num_cpus=args.num_cpus,
            max_retries=args.max_retries,
        )
        asked = [j.name for j in pending_jobs(cfg, args.max_jobs)]
        states = run_sweep(cfg, address=args.address, max_jobs=args.max_jobs)
        print(json.dumps(states, indent=1))
        return 0 if all(states[name] == "done" for name in asked) else 1  # 1: stopped, or a job failed

    return run_cli(sweep)


if __name__ == "__main__":
    sys.exit(main())
