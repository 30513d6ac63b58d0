"""The ablation sweep on Ray: each (scenario, variant, seed) one Ray task of ``SweepConfig.num_cpus`` CPUs.

A task runs exactly the subprocess engine's ``train/sac.py`` command (``jobs.command``): a fresh run, or
``--resume`` when the run directory holds a checkpoint, the state being read *when the task starts*. So a
task that dies (its worker SIGKILLed, its node lost, the trainer crashing) is retried by Ray
(``max_retries``, ``retry_exceptions``) and the retry resumes from the last checkpoint; at most
``checkpoint_every`` episodes are trained again. The trainer is tied to the task's worker process
(``PR_SET_PDEATHSIG``), so a killed worker leaves no orphan holding the run's lock.

Tasks are submitted in the sweep's job order; Ray starts them as CPUs free up. On a multi-node cluster
``runs_dir`` and the checkout must be on a shared file system (same path on every node).

Ray is imported here only (an optional extra: ``pip install -e .[ray]``).
"""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from saccl.experiments.jobs import (
    ROOT,
    Job,
    SweepConfig,
    clear_new_run,
    command,
    job_env,
    job_state,
    on_parent_death,
    pending_jobs,
    plan,
)

__all__ = ["TrainingFailed", "TrainingRefused", "run_sweep_ray", "train_job"]


class TrainingFailed(RuntimeError):
    """``train/sac.py`` ended with a non-zero status (Ray retries the task: the retry resumes)."""


class TrainingRefused(RuntimeError):
    """The job cannot run as it stands (``train/sac.py`` exit 2: a refused config or checkpoint, or a run
    directory in use): not retried, as a retry would fail the same way."""


def train_job(cfg: SweepConfig, job: Job) -> tuple[str, int, str]:
    """One job, as the subprocess engine runs it; returns (job name, exit status, final state).

    Raises:
        TrainingFailed: the trainer failed (not a clean stop on a signal), so that Ray retries.
    """
    run_dir = cfg.runs_dir / job.name
    state = job_state(run_dir)
    if state == "done":
        return job.name, 0, state
    if state == "new" and not clear_new_run(run_dir, log=lambda _m: None):
        raise TrainingRefused(f"{job.name}: run directory is in use by another training process")
    env = job_env(cfg)
    with open(cfg.runs_dir / f"{job.name}.log", "ab") as logf:
        logf.write(f"[sweep:ray] {'resume' if state == 'partial' else 'start'} {job.name}\n".encode())
        logf.flush()
        proc = subprocess.Popen(
            command(cfg, job, state),
            stdout=logf,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=ROOT,
            preexec_fn=on_parent_death(signal.SIGKILL),  # noqa: PLW1509 - it dies with the task's worker
        )
        try:
            rc = proc.wait()
        except BaseException:  # ray.cancel (KeyboardInterrupt) or the worker exiting: checkpoint, stop
            proc.send_signal(signal.SIGTERM)
            proc.wait()
            raise
    final = job_state(run_dir)
    if rc == 2:  # a refused config or checkpoint: a retry would fail the same way
        raise TrainingRefused(f"{job.name}: train/sac.py refused the job (exit 2; see {job.name}.log)")
    if rc != 0:
        raise TrainingFailed(f"{job.name}: train/sac.py exited with {rc} (state {final})")
    return job.name, rc, final


def run_sweep_ray(
    cfg: SweepConfig,
    *,
    address: str | None = None,
    log: Callable[[str], None] = print,
    max_jobs: int | None = None,
) -> dict[str, str]:
    """``run_sweep`` with every job a Ray task: on the cluster at ``address``, or on a local Ray of
    ``cfg.parallel * cfg.num_cpus`` CPUs; only the first ``max_jobs`` jobs not done if given. Returns job
    name -> final state.

    SIGTERM / SIGINT cancel the tasks: each trainer gets SIGTERM, checkpoints and exits; the same call
    later resumes them.
    """
    from saccl.evaluation.distributed import init_ray, require_ray

    ray = require_ray()
    cfg = replace(cfg, runs_dir=Path(cfg.runs_dir).resolve())  # the workers' cwd is the checkout
    cfg.runs_dir.mkdir(parents=True, exist_ok=True)
    started = init_ray(address, num_cpus=cfg.parallel * cfg.num_cpus)
    done = sum(job_state(cfg.runs_dir / j.name) == "done" for j in plan(cfg))
    pending = pending_jobs(cfg, max_jobs)
    log(f"[sweep:ray] {done} of {len(plan(cfg))} jobs done; {len(pending)} to run")
    task = ray.remote(train_job).options(
        num_cpus=cfg.num_cpus,
        max_retries=cfg.max_retries,
        retry_exceptions=[TrainingFailed],
    )
    refs: dict[Any, Job] = {task.remote(cfg, job): job for job in pending}

    def stop(_signum: int, _frame: object) -> None:
        for ref in refs:
            ray.cancel(ref)

    old = {s: signal.signal(s, stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            job = refs.pop(done[0])
            try:
                _name, rc, state = ray.get(done[0])
                log(f"[sweep:ray] {job.name}: exit {rc}, {state}")
            except (ray.exceptions.RayError, TrainingFailed, TrainingRefused) as err:
                err = getattr(err, "cause", None) or err  # a task's own exception, not Ray's wrapper
                first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
                log(f"[sweep:ray] {job.name}: gave up ({first}), {job_state(cfg.runs_dir / job.name)}")
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if started:
            ray.shutdown()
    return {j.name: job_state(cfg.runs_dir / j.name) for j in plan(cfg)}
