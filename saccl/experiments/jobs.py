"""The ablation grid's jobs: the sweep's config, its plan of (scenario, variant, seed) jobs, each job's
state on disk, and the ``train/sac.py`` command that trains or resumes it. Both engines run them: the
subprocess one (``saccl.experiments.sweep``) and Ray's (``saccl.experiments.ray_sweep``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from saccl.config import ConfigError
from saccl.safeio import RunLock, RunLockedError, atomic_write_text
from saccl.training.checkpoint import checkpoint_episode, checkpoint_root, list_checkpoints

__all__ = [
    "FOLLOW_UPS",
    "FOLLOW_UP_CHANGES",
    "ROOT",
    "Job",
    "SweepConfig",
    "check_budgets",
    "clear_new_run",
    "command",
    "continue_runs",
    "follow_up",
    "job_state",
    "on_parent_death",
    "pending_jobs",
    "plan",
]

ROOT = Path(__file__).resolve().parents[2]
TRAIN_SCRIPT = ROOT / "train" / "sac.py"

#: Seeds per variant: at least 3 for the paper's method and ours, 2 for the other ablations (issue #15).
DEFAULT_SEEDS: Mapping[str, int] = MappingProxyType(
    {"saccl": 3, "sac_lstm": 2, "sac_cl": 2, "sac": 2, "saccl_belief": 3}
)


FIRST = "saccl_belief"

#: The follow-up grids beside the ablation grid (``SweepConfig()``), each in its own runs folder with its own
#: budget, asking why the paper's numbers are not reached here (issue #39): SACCL at the paper's stated setup
#: and budget, scored at the end and at the ablation grid's budget; the critic-trained ``sac_lstm`` at the
#: grid's budget (the grid's own ``sac_lstm`` runs predate it), then at the paper's, continuing those runs.
FOLLOW_UPS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "paper": {
            "scenarios": ("fixed", "unknown"),
            "seeds": {"saccl": 3},
            "episodes": 8000,
            "max_wall_clock_s": math.inf,
            "recipe": Path("train/configs/paper.yaml"),
            "runs_dir": Path("results/paper"),
            # A validated snapshot at 3000 however the run does (the gate off), and few others: a validation
            # of a policy that still fails runs every case to its step limit (about 20 min of a core here).
            "overrides": {"eval.every_episodes": 3000, "eval.min_train_success": 0.0},
            "snapshot_episodes": (3000,),
        },
        "lstm": {"scenarios": ("fixed", "free"), "seeds": {"sac_lstm": 2}, "runs_dir": Path("results/lstm")},
        "lstm_8000": {
            "scenarios": ("fixed", "free"),
            "seeds": {"sac_lstm": 2},
            "episodes": 8000,
            "max_wall_clock_s": math.inf,
            "runs_dir": Path("results/lstm_8000"),
            "continues": "lstm",
        },
    }
)
#: What each follow-up grid changes, as the results page says it.
FOLLOW_UP_CHANGES: Mapping[str, str] = MappingProxyType(
    {
        "paper": "the paper's method with its stated curriculum and budget (8000 episodes), the usual SAC sizes "
        "for what its Table 4 holds",
        "lstm": "a recurrent SAC whose critics train its memory",
        "lstm_8000": "that recurrent SAC at the paper's budget (8000 episodes), the `lstm` grid's runs continued",
    }
)


@dataclass(frozen=True)
class SweepConfig:
    """The grid and its budget (identical for every job)."""

    scenarios: tuple[str, ...] = ("fixed", "unknown", "free")
    """Training scenarios, in the order they are run."""
    seeds: Mapping[str, int] = field(default_factory=lambda: dict(DEFAULT_SEEDS))
    """Variant -> number of seeds (0 .. n-1), in the order the variants are run within a seed."""
    episodes: int = 3000
    """Episode budget per job (the paper's stabilisation point)."""
    max_wall_clock_s: float = 7200.0
    """Wall-clock budget per job, s (the same for all; counted across resumes)."""
    runs_dir: Path = Path("results/ablation")
    """Parent of the run directories. The default is committed: a finished run's small results are kept in
    git (its ``.gitignore`` leaves out checkpoints, snapshots and logs), so the grid grows across machines
    whose disks do not last; a run stopped part-way starts over on a fresh clone."""
    parallel: int = 2
    """Jobs at once (one core each)."""
    checkpoint_every: int = 100
    """Episodes between checkpoints: at most this much is retrained after a stop."""
    engine: str = "subprocess"
    """``subprocess`` (``parallel`` local processes) or ``ray`` (one Ray task per job)."""
    num_cpus: int = 1
    """CPUs per job: its trainer's ``--threads`` (and, on Ray, the task's CPUs). On 2 cores, one run of 2
    threads takes about half the wall clock of each of two runs of 1 thread side by side, so a long run fits
    into one sitting (docs/evaluation.md)."""
    max_retries: int = 3
    """Ray engine: retries of a job whose task died or whose trainer failed (each resumes)."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """Extra dotted ``TrainConfig`` overrides for every job (``--set``), e.g. small networks for a smoke run;
    the same for all, so the budgets stay equal."""
    recipe: Path | None = None
    """A training config file every job starts from (``train/sac.py --config``), under the variant's flags,
    the budget and ``overrides``; None: the defaults."""
    snapshot_episodes: tuple[int, ...] = ()
    """Episodes whose validated snapshot (``snapshots/policy_ep<N>.pt``) is scored too, each as its own row:
    what a run scores at a smaller budget, without training it again."""
    continues: Path | None = None
    """The runs folder of a grid of the same jobs at a smaller budget: a job not started here begins as a
    copy of its finished run there (``continue_runs``) and resumes at that run's end instead of training
    those episodes again; None: every job starts at episode 0."""

    def __post_init__(self) -> None:
        from saccl.task.catalog import builtin_scenarios
        from saccl.training import VARIANTS

        if not self.scenarios:
            raise ConfigError("no scenario given", "scenarios")
        builtin = builtin_scenarios()
        unknown = [s for s in self.scenarios if s not in builtin and not Path(s).is_file()]
        if unknown:
            raise ConfigError(
                f"unknown scenario(s) {unknown}; valid: {', '.join(builtin)} or a scenario .yaml file",
                "scenarios",
            )
        bad = [v for v in self.seeds if v not in VARIANTS]
        if bad:
            raise ConfigError(f"unknown variant(s) {bad}; valid: {', '.join(VARIANTS)}", "seeds")
        if any(n < 0 for n in self.seeds.values()):
            raise ConfigError("seed counts must be >= 0", "seeds")
        if self.episodes < 1:
            raise ConfigError(f"must be >= 1, got {self.episodes}", "episodes")
        if not self.max_wall_clock_s > 0:
            raise ConfigError(f"must be > 0, got {self.max_wall_clock_s}", "max_wall_clock_s")
        if self.parallel < 1:
            raise ConfigError(f"must be >= 1, got {self.parallel}", "parallel")
        if self.engine not in ("subprocess", "ray"):
            raise ConfigError(f"must be 'subprocess' or 'ray', got {self.engine!r}", "engine")
        if self.num_cpus < 1:
            raise ConfigError(f"must be >= 1, got {self.num_cpus}", "num_cpus")
        if self.max_retries < 0:
            raise ConfigError(f"must be >= 0, got {self.max_retries}", "max_retries")
        if self.recipe is not None:
            if not Path(self.recipe).is_file():
                raise ConfigError(f"{self.recipe}: no such file", "recipe")
            object.__setattr__(self, "recipe", Path(self.recipe).resolve())  # the trainers run in ROOT
        if any(not 0 < e < self.episodes for e in self.snapshot_episodes):
            raise ConfigError(
                f"must lie in [1, {self.episodes - 1}], got {self.snapshot_episodes}", "snapshot_episodes"
            )

    def planned_config(self, variant: str) -> Any:
        """The ``TrainConfig`` a job of ``variant`` trains with: the defaults, the variant's flags, this
        sweep's budget and ``overrides`` (the scenario and seed aside)."""
        from saccl.config import load_file
        from saccl.training.config import make_config

        budget = {"episodes": self.episodes, "max_wall_clock_s": self.max_wall_clock_s}
        base = load_file(self.recipe) if self.recipe is not None else None
        return make_config(base, overrides={**self.overrides, **budget}, variant=variant)

    def recipe_keys(self) -> list[str]:
        """The dotted keys the recipe sets (but the variant, which each job names)."""
        from saccl.config import load_file

        def keys(tree: Mapping[str, Any], prefix: str = "") -> list[str]:
            out = []
            for k, v in tree.items():
                out += keys(v, f"{prefix}{k}.") if isinstance(v, Mapping) else [f"{prefix}{k}"]
            return out

        return [k for k in keys(load_file(self.recipe)) if k != "variant"] if self.recipe is not None else []


def follow_up(name: str) -> SweepConfig:
    """The follow-up grid ``name`` of ``FOLLOW_UPS``."""
    if name not in FOLLOW_UPS:
        raise ConfigError(f"unknown grid {name!r}; valid: {', '.join(FOLLOW_UPS)}", "grid")
    spec = dict(FOLLOW_UPS[name])
    if spec.get("recipe") is not None:
        spec["recipe"] = ROOT / spec["recipe"]  # wherever the command runs
    if not Path(spec["runs_dir"]).is_absolute():
        spec["runs_dir"] = ROOT / spec["runs_dir"]
    if spec.get("continues") is not None:
        spec["continues"] = ROOT / FOLLOW_UPS[spec["continues"]]["runs_dir"]
    return SweepConfig(**spec)


@dataclass(frozen=True)
class Job:
    scenario: str
    variant: str
    seed: int

    @property
    def name(self) -> str:
        scenario = Path(self.scenario).stem if self.scenario.endswith((".yaml", ".yml")) else self.scenario
        return f"{scenario}__{self.variant}__{self.seed}"


def plan(cfg: SweepConfig) -> list[Job]:
    """Every job of the grid, in run order: first seed 0 of ``FIRST`` in every scenario (the default
    method, cheap: it stops early), then seed by seed: seed 0 of every variant in every scenario before any
    seed 1, so every ordering of the paper is tested as soon as it can be."""
    jobs = []
    for seed in range(max(cfg.seeds.values(), default=0)):
        for scenario in cfg.scenarios:
            jobs += [Job(scenario, v, seed) for v, n in cfg.seeds.items() if seed < n]
    return sorted(jobs, key=lambda j: not (j.variant == FIRST and j.seed == 0))  # stable: keeps the rest


def pending_jobs(cfg: SweepConfig, max_jobs: int | None = None) -> list[Job]:
    """The jobs of ``plan(cfg)`` that are not done, in run order; the first ``max_jobs`` of them if given (a
    sitting or a cluster allocation that fits only so many runs: the rest wait for the next call)."""
    pending = [j for j in plan(cfg) if job_state(cfg.runs_dir / j.name) != "done"]
    return pending if max_jobs is None else pending[:max_jobs]


def job_state(run_dir: Path) -> str:
    """``done`` (a finished run), ``partial`` (a checkpoint to resume) or ``new``.

    A run resumed past an earlier finish (``--resume RUN --episodes N``) and stopped before its new end is
    ``partial``: its newest checkpoint is later than the episode its summary and policy.pt describe.
    """
    # Complete checkpoints only: a ``ckpt_*.tmp`` left by a kill mid-write holds nothing to resume.
    ckpts = list_checkpoints(run_dir)
    summary = run_dir / "summary.json"
    if summary.is_file() and (run_dir / "policy.pt").is_file():
        try:
            data = json.loads(summary.read_text())
            reason, episodes = str(data.get("stop_reason", "")), int(data.get("episodes", -1))
        except (OSError, ValueError, TypeError):
            reason, episodes = "", -1
        newest = max((checkpoint_episode(c) for c in ckpts), default=-1)
        if reason and not reason.startswith("signal") and episodes >= newest:
            return "done"
    return "partial" if ckpts else "new"


def on_parent_death(sig: signal.Signals) -> Callable[[], None] | None:
    """A ``preexec_fn`` that has the child get ``sig`` when the process that started it dies (Linux's
    ``PR_SET_PDEATHSIG``); None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None

    def arm() -> None:  # pragma: no cover - runs in the child between fork and exec
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, sig)

    return arm


def clear_new_run(run_dir: Path, log: Callable[[str], None]) -> bool:
    """Delete the folder of a ``new`` job (killed before its first checkpoint: nothing to keep) so that it
    can start over; False (and a log line) if a training process holds its lock: it is live, skip it."""
    if not run_dir.exists():
        return True
    try:
        with RunLock(run_dir):
            shutil.rmtree(run_dir)
    except RunLockedError as err:
        log(f"[sweep] skip {run_dir.name}: {err}")
        return False
    return True


def continue_runs(
    cfg: SweepConfig, log: Callable[[str], None] = print, max_jobs: int | None = None
) -> list[str]:
    """Start each ``new`` job of a grid that continues another (``cfg.continues``; the first ``max_jobs``
    jobs not done) as a copy of that grid's finished run of the same job, with this grid's budget in its
    config and ``continued_from.json`` saying what it copied; the source is left as it was. A source that
    stopped on the budget is copied without its summary and with only its end checkpoint, so the job resumes
    where it ended and trains only the episodes past it: as no schedule depends on the episode budget and
    a resume is exact, it goes on as an uninterrupted run of the larger budget does. One that stopped on its
    validation target would have stopped there at any budget: it is copied whole, finished. A source that is unfinished, lacks its
    end checkpoint (a fresh clone keeps none), is being trained, is another job's or was trained with other
    values of the keys this grid sets is not copied (one line says why): that job starts at episode 0.
    Returns the jobs copied."""
    if cfg.continues is None:
        return []
    copied = []
    for job in pending_jobs(cfg, max_jobs):
        src, dst = Path(cfg.continues) / job.name, cfg.runs_dir / job.name
        if job_state(dst) != "new":
            continue
        if job_state(src) != "done":
            why = f"{src} is not a finished run"
        elif not clear_new_run(dst, log):
            continue
        else:
            try:
                with RunLock(src):  # no trainer extends or prunes it while it is read and copied
                    why = _copy_run(cfg, job, src, dst)
            except (ConfigError, OSError) as err:  # RunLockedError is a ConfigError
                why = str(err)
        if why:
            log(f"[sweep] {job.name} trains from episode 0: {why}")
        else:
            ended = json.loads((dst / "continued_from.json").read_text())["episodes"]
            log(f"[sweep] {job.name} continues {src} from episode {ended}")
            copied.append(job.name)
    return copied


def _copy_run(cfg: SweepConfig, job: Job, src: Path, dst: Path) -> str:
    """Copy the finished run ``src`` (locked by the caller) to ``dst`` as ``continue_runs`` says, whole or
    not at all: the copy is written and verified beside ``dst`` and renamed into place. Returns why it was
    not copied ("" when it was)."""
    import dataclasses

    from saccl.config import load_file, save_file
    from saccl.evaluation.policy_file import CheckpointError, verify_checkpoint
    from saccl.training.config import get_field, saved_config

    if job_state(src) != "done":
        return f"{src} is not a finished run"
    summary = json.loads((src / "summary.json").read_text())
    ended = int(summary["episodes"])
    saved = saved_config(load_file(src / "config.yaml"))
    planned = cfg.planned_config(job.variant)
    differs = [
        k for k in (*cfg.recipe_keys(), *cfg.overrides) if get_field(saved, k) != get_field(planned, k)
    ]
    ends = [c for c in list_checkpoints(src) if checkpoint_episode(c) == ended]
    finished = summary.get("stop_reason") == "target_success" or bool(summary.get("reached_target"))
    if not _same_job(saved, job):
        return f"{src} holds a run of {saved.scenario!r} / {saved.variant!r} / seed {saved.seed}"
    if differs:
        return f"{src} was trained with other values of {', '.join(differs)}"
    if ended >= cfg.episodes:
        return f"{src} ended at episode {ended}, not before this grid's {cfg.episodes}"
    if not ends and not finished:
        return f"{src} has no checkpoint at its end, episode {ended} (a fresh clone keeps none)"
    keep = ends[0].name if ends else None
    tmp = dst.with_name(dst.name + ".copy")

    def skipped(folder: str, names: list[str]) -> list[str]:
        top, ckpts = Path(folder) == src, Path(folder) == checkpoint_root(src)
        return [
            n
            for n in names
            if n == RunLock.NAME
            or (not finished and ((top and n == "summary.json") or (ckpts and n != keep)))
        ]

    def synced(a: str, b: str) -> None:  # on disk before the rename makes the copy a run to resume
        shutil.copy2(a, b)
        fd = os.open(b, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    shutil.rmtree(tmp, ignore_errors=True)
    try:
        shutil.copytree(src, tmp, ignore=skipped, copy_function=synced)
        budget = {"episodes": cfg.episodes, "max_wall_clock_s": cfg.max_wall_clock_s}
        save_file(
            dataclasses.replace(saved, **budget, out_dir=cfg.runs_dir, run_name=job.name), tmp / "config.yaml"
        )
        origin = {
            k: summary.get(k) for k in ("stop_reason", "episodes", "env_steps", "code_commit", "machine")
        }
        where = src.resolve().relative_to(ROOT) if src.resolve().is_relative_to(ROOT) else src
        atomic_write_text(
            tmp / "continued_from.json", json.dumps({"run": str(where), **origin}, indent=1) + "\n"
        )
        for ckpt in list_checkpoints(tmp):
            verify_checkpoint(ckpt)
        if dst.exists():
            return f"{dst} appeared while {src} was copied"
        tmp.rename(dst)
    except CheckpointError as err:
        return f"its copy does not verify: {err}"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return ""


def _same_job(saved: Any, job: Job) -> bool:
    """A saved ``TrainConfig`` is a run of ``job`` (its scenario, given by name or by file, variant and seed)."""
    same_scenario = saved.scenario == job.scenario or (
        Path(job.scenario).is_file() and Path(saved.scenario).resolve() == Path(job.scenario).resolve()
    )
    return same_scenario and saved.variant == job.variant and saved.seed == job.seed


def check_budgets(cfg: SweepConfig) -> None:
    """Every run of the grid that exists is this job's (scenario, variant, seed) and was (or is being)
    trained with the sweep's budget and overrides, so a table over them compares equal budgets. Raises
    ``ConfigError`` naming the first that is not."""
    from saccl.config import load_file
    from saccl.training.config import get_field, saved_config

    for job in plan(cfg):
        config = cfg.runs_dir / job.name / "config.yaml"
        if not config.is_file():
            continue
        try:
            saved = saved_config(load_file(config))
        except ConfigError as err:
            raise err.in_file(config) from None
        if not _same_job(saved, job):
            raise ConfigError(
                f"{config.parent}: holds a run of {saved.scenario!r} / {saved.variant!r} / seed "
                f"{saved.seed!r}, not this job's {job.scenario!r} / {job.variant!r} / seed {job.seed} "
                "(two scenario files with the same name?); use another --runs-dir",
                "runs_dir",
            )
        planned = cfg.planned_config(job.variant)
        for key in ("episodes", "max_wall_clock_s", *cfg.recipe_keys(), *cfg.overrides):
            got, want = get_field(saved, key), get_field(planned, key)
            if got != want:
                raise ConfigError(
                    f"{config.parent}: trained with {key}={got!r}, the sweep's is {want!r}; every run of a "
                    "grid has the same budget (use another --runs-dir, or the run's own budget)",
                    "runs_dir",
                )


def job_env(cfg: SweepConfig) -> dict[str, str]:
    """The environment of every job's trainer: ``cfg.num_cpus`` threads, EGL for headless rendering."""
    threads = str(cfg.num_cpus)
    return {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads, "MUJOCO_GL": "egl"}


def command(cfg: SweepConfig, job: Job, state: str) -> list[str]:
    run_dir = cfg.runs_dir / job.name
    if state == "partial":
        return [sys.executable, str(TRAIN_SCRIPT), "--threads", str(cfg.num_cpus), "--resume", str(run_dir)]
    return [
        sys.executable,
        str(TRAIN_SCRIPT),
        "--scenario", job.scenario,
        "--variant", job.variant,
        "--seed", str(job.seed),
        "--episodes", str(cfg.episodes),
        "--wall-clock-s", str(cfg.max_wall_clock_s),
        "--threads", str(cfg.num_cpus),
        "--out", str(cfg.runs_dir),
        "--run-name", job.name,
        *(["--config", str(cfg.recipe)] if cfg.recipe is not None else []),
        "--set", f"checkpoint.every_episodes={cfg.checkpoint_every}",
        *[arg for k, v in cfg.overrides.items() for arg in ("--set", f"{k}={json.dumps(v)}")],
    ]  # fmt: skip
