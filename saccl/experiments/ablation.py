"""The paper's tables at equal budgets over seeds, from the runs of the sweep (``saccl.experiments.sweep``).

Every finished run of the grid is scored on its scenario's shipped test set (each case once, the standard
protocol; the score is cached in ``RUN_DIR/test/<testset>.json`` and redone only when the policy or the
test set changes), the baselines beside them (cached in ``RUNS_DIR/baselines/``, redone when the test set
or saccl's code changes); the runs of a variant are aggregated (mean, min-max over
seeds); the paper's numbers and its orderings stand beside ours; and the figures are drawn: training curves
over seeds per scenario (the paper's Figs 4, 6, 13) and paths of a few test cases (Figs 5, 7).
``eval/results.py`` writes ``docs/results.md`` from it, after training what is missing with ``--train``.
"""

from __future__ import annotations

import ast
import datetime
import functools
import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from saccl import paths
from saccl.config import load_file, to_plain, write_json
from saccl.evaluation.policy_file import snapshot_path
from saccl.evaluation.protocol import ALL, EvalConfig, evaluate, load_policy, set_single_thread
from saccl.evaluation.reports import (
    PAPER_RESULTS,
    PAPER_SETUP,
    against_baseline,
    case_gap,
    grid_markdown,
    method_label,
    paper_orderings,
    plot_paths,
    plot_variant_curves,
)
from saccl.experiments.jobs import FOLLOW_UP_CHANGES, ROOT
from saccl.experiments.sweep import Job, SweepConfig, check_budgets, job_state, plan
from saccl.provenance import machine_description
from saccl.task.testset import load_testset, resolve_testset_path

__all__ = [
    "GridScores",
    "PAPER_CASES",
    "PATH_CASES",
    "UNTESTED",
    "answer_markdown",
    "code_sha",
    "collect",
    "figures",
    "follow_up_figures",
    "follow_up_markdown",
    "results_page",
    "score_all",
    "score_baseline",
    "score_run",
    "scoring_machines",
    "setup_markdown",
]

#: Test-set cases drawn in the paths figure (the first case of each of six source areas of the set).
PATH_CASES = (0, 1, 2, 3, 4, 5)


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _cached(cache: Path, key: dict[str, str]) -> dict[str, dict[str, Any]] | None:
    """The groups saved in ``cache`` while its key is ``key``; None when missing or stale."""
    if cache.is_file():
        saved = json.loads(cache.read_text())
        if saved.get("key") == key:
            return saved["groups"]
    return None


def _scored(
    make_policy: Callable[[Any], Any], testset: str, cache: Path, key: dict[str, str]
) -> dict[str, dict[str, Any]]:
    """``make_policy(the test set)`` on ``testset`` (group -> ``GroupMetrics.row()``), read from ``cache``
    while its key is ``key``, else evaluated and written there."""
    groups = _cached(cache, key)
    if groups is not None:
        return groups
    set_single_thread()
    ts = load_testset(testset)
    result = evaluate(make_policy(ts), ts, EvalConfig(progress=False, keep_paths=False))
    groups = {m.group: {k: v for k, v in m.row().items() if k != "group"} for m in result.summary()}
    # Not part of the key: another CPU may move a case's path by the last bits, not what a score means.
    write_json({"key": key, "groups": groups, "machine": machine_description()}, cache)
    return json.loads(cache.read_text())["groups"]  # as a cached read gives it (NaN is null there)


def _run_cache(run_dir: Path, testset: str, episode: int | None) -> tuple[Path, Path, dict[str, str]]:
    """The policy file a run's score reads, the cache it is kept in, and the key it is kept under."""
    policy = run_dir / "policy.pt" if episode is None else snapshot_path(run_dir, episode)
    key = {
        "policy": _sha(policy),
        "testset": _sha(resolve_testset_path(testset)),
        "code": code_sha(),
    }
    folder = run_dir / "test" if episode is None else run_dir / "test" / f"ep{episode:06d}"
    return policy, folder / f"{Path(testset).stem}.json", key


def score_run(run_dir: Path, testset: str, episode: int | None = None) -> dict[str, dict[str, Any]]:
    """The run's final policy (or its snapshot of ``episode``) on ``testset``: group -> ``GroupMetrics.row()``,
    cached in the run (redone when the policy, the test set or the code that scores it changes, so one table
    is one code version)."""
    policy, cache, key = _run_cache(run_dir, testset, episode)
    return _scored(lambda _ts: load_policy(policy), testset, cache, key)


def env_steps_at(run_dir: Path, episode: int) -> int | None:
    """Env steps the run had taken at the end of ``episode`` (its ``metrics/episodes.csv``; None without)."""
    import csv

    path = run_dir / "metrics" / "episodes.csv"
    if not path.is_file():
        return None
    with path.open(newline="") as f:
        return next((int(r["env_steps"]) for r in csv.DictReader(f) if int(r["episode"]) == episode), None)


# saccl's parts that do not compute a score: they train, draw, record, orchestrate or describe. Editing
# them rescores nothing (a test checks that scoring imports no training or review module).
NOT_SCORING = (
    "experiments",
    "review",
    "training",
    "evaluation/reports.py",
    "evaluation/shipped.py",
    "provenance.py",
)


class _NoDocstrings(ast.NodeTransformer):
    """Drops every bare string statement (module, class, function and field docstrings): they compute
    nothing, so editing one must not re-score the grid."""

    def visit_Expr(self, node: ast.Expr) -> ast.AST | None:
        if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            return None
        return node

    def generic_visit(self, node: ast.AST) -> ast.AST:
        super().generic_visit(node)
        if isinstance(getattr(node, "body", None), list) and not node.body:
            node.body = [ast.Pass()]
        return node


def code_text(file: Path) -> bytes:
    """What of ``file`` a score can depend on: a Python module's syntax tree without its docstrings and
    comments (so text-only edits keep the caches), any other file's bytes."""
    data = file.read_bytes()
    if file.suffix != ".py":
        return data
    return ast.dump(_NoDocstrings().visit(ast.parse(data))).encode()


@functools.cache  # one process scores one code version; parsing every module costs about 0.5 s
def code_sha() -> str:
    """A hash of what a score depends on besides the policy and the test set: saccl's modules (but those
    of ``NOT_SCORING``; their code, not their docstrings or comments, ``code_text``), its built-in
    scenarios and MJCF, and the versions of the libraries that compute it."""
    import mujoco
    import numpy
    import torch

    h = hashlib.sha256(
        f"mujoco {mujoco.__version__} numpy {numpy.__version__} torch {torch.__version__}".encode()
    )
    pkg = Path(__file__).resolve().parents[1]
    skip = [pkg / part for part in NOT_SCORING]
    for root in (pkg, paths.mjcf_dir()):
        for f in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".xml", ".yaml")):
            if not any(f == s or s in f.parents for s in skip):
                h.update(f.relative_to(root).as_posix().encode() + b"\0" + code_text(f))
    return h.hexdigest()


def _baseline_cache(name: str, testset: str, cache_dir: Path) -> tuple[Path, dict[str, str]]:
    key = {"baseline": name, "testset": _sha(resolve_testset_path(testset)), "code": code_sha()}
    return cache_dir / f"{name}__{Path(testset).stem}.json", key


def score_baseline(name: str, testset: str, cache_dir: Path) -> dict[str, dict[str, Any]]:
    """A baseline on ``testset``: group -> ``GroupMetrics.row()``, cached in ``cache_dir``."""
    cache, key = _baseline_cache(name, testset, cache_dir)
    return _scored(lambda ts: load_policy(name, arena_m=ts[0].case.arena), testset, cache, key)


def _score_task(task: tuple[Any, ...]) -> None:
    """One ``score_run`` (``("run", run_dir, testset, episode)``) or ``score_baseline`` (``("baseline", name,
    testset, cache_dir)``), in a scoring process."""
    kind, *args = task
    (score_run if kind == "run" else score_baseline)(*args)


def score_all(tasks: Sequence[tuple[Any, ...]], workers: int, log: Callable[[str], None] = print) -> None:
    """Fill the caches of the ``_score_task`` tasks whose score is missing or stale, ``workers`` at a time
    (one core and one torch thread each; each case's noise seed is its own, so the numbers do not depend
    on the process that computes them)."""
    stale = [
        t
        for t in tasks
        if _cached(*(_run_cache(*t[1:])[1:] if t[0] == "run" else _baseline_cache(*t[1:]))) is None
    ]
    if workers < 2 or len(stale) < 2:
        return
    import concurrent.futures
    import multiprocessing

    log(f"[results] scoring {len(stale)} policies in {min(workers, len(stale))} processes")
    ctx = multiprocessing.get_context(
        "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    )
    with concurrent.futures.ProcessPoolExecutor(min(workers, len(stale)), mp_context=ctx) as pool:
        list(pool.map(_score_task, stale))


def _ended(run_dir: Path) -> int:
    """The episode a finished run ended at (its ``summary.json``)."""
    return int(json.loads((run_dir / "summary.json").read_text())["episodes"])


def _snapshot_rows(cfg: SweepConfig, run_dir: Path) -> list[tuple[int, str | None]]:
    """For each of ``cfg.snapshot_episodes``, what a finished run's row scores: ``"final"`` (it ended by
    then), ``"snapshot"`` (its snapshot of that episode), or None (no snapshot: its validation was skipped)."""
    ended = _ended(run_dir)
    return [
        (e, "final" if ended <= e else "snapshot" if snapshot_path(run_dir, e).is_file() else None)
        for e in cfg.snapshot_episodes
    ]


@dataclass
class GridScores:
    """One scenario's scores: method -> one entry per run (seed): group -> metrics row."""

    scenario: str
    testset: str
    scores: dict[str, list[dict[str, dict[str, Any]]]] = field(default_factory=dict)
    runs: dict[str, list[Path]] = field(default_factory=dict)
    trained: dict[str, str] = field(default_factory=dict)
    """method -> 'episodes done (mean, min-max over runs) of the budget, wall clock' as text."""
    cut: dict[str, int] = field(default_factory=dict)
    """method -> how many of its runs the wall clock stopped before their episode budget."""
    steps: dict[str, list[int | None]] = field(default_factory=dict)
    """``variant@episode`` (a snapshot's row) -> the env steps of each run at that episode."""


def collect(
    cfg: SweepConfig,
    *,
    baselines: Sequence[str] = ("gradient", "pf_infotaxis", "random"),
    testsets: dict[str, str] | None = None,
    log: Callable[[str], None] = print,
) -> list[GridScores]:
    """Score every finished run of ``cfg``'s grid and the baselines, per scenario (what is not cached yet
    first, ``cfg.parallel`` processes at a time)."""
    check_budgets(cfg)
    tasks: list[tuple[Any, ...]] = []
    for job in plan(cfg):
        run_dir = cfg.runs_dir / job.name
        if job_state(run_dir) == "done":
            testset = (testsets or {}).get(job.scenario, job.scenario)
            tasks.append(("run", run_dir, testset, None))
            tasks += [
                ("run", run_dir, testset, e) for e, src in _snapshot_rows(cfg, run_dir) if src == "snapshot"
            ]
    for scenario in cfg.scenarios:
        testset = (testsets or {}).get(scenario, scenario)
        tasks += [("baseline", name, testset, cfg.runs_dir / "baselines") for name in baselines]
    score_all(tasks, cfg.parallel, log)
    out = []
    for scenario in cfg.scenarios:
        testset = (testsets or {}).get(scenario, scenario)
        grid = GridScores(scenario, testset)
        for job in [j for j in plan(cfg) if j.scenario == scenario]:
            run_dir = cfg.runs_dir / job.name
            if job_state(run_dir) != "done":
                continue
            log(f"[results] scoring {job.name} on {testset}")
            grid.scores.setdefault(job.variant, []).append(score_run(run_dir, testset))
            grid.runs.setdefault(job.variant, []).append(run_dir)
            for episode, source in _snapshot_rows(cfg, run_dir):
                key = f"{job.variant}@{episode}"
                if (
                    source == "final"
                ):  # stopped early (a perfect validation): its policy is the one at that episode
                    grid.scores.setdefault(key, []).append(grid.scores[job.variant][-1])
                    grid.steps.setdefault(key, []).append(env_steps_at(run_dir, _ended(run_dir)))
                elif source == "snapshot":
                    grid.scores.setdefault(key, []).append(score_run(run_dir, testset, episode))
                    grid.steps.setdefault(key, []).append(env_steps_at(run_dir, episode))
                else:  # the 'runs' column of its row says how many runs it has
                    log(
                        f"[results] {job.name}: no snapshot of episode {episode} (its validation was skipped)"
                    )
        for variant, dirs in grid.runs.items():
            summaries = [json.loads((d / "summary.json").read_text()) for d in dirs]
            eps = [s["episodes"] for s in summaries]
            steps = _mean_range([s["env_steps"] for s in summaries], "{:,.0f}")
            minutes = [s["wall_clock_s"] / 60 for s in summaries]
            grid.trained[variant] = (
                f"{_mean_range(eps)} of {cfg.episodes} ep, {steps} env steps, {_mean_range(minutes)} min"
            )
            grid.cut[variant] = sum(s.get("stop_reason") == "wall_clock" for s in summaries)
        for key, counts in grid.steps.items():
            known = [n for n in counts if n is not None]
            steps = f", {_mean_range(known, '{:,.0f}')} env steps" if known else ""
            grid.trained[key] = f"{key.split('@')[1]} ep{steps}"
        for name in baselines:
            grid.scores[name] = [score_baseline(name, testset, cfg.runs_dir / "baselines")]
            grid.trained[name] = "no training"
        out.append(grid)
    return out


def scoring_machines(runs_dir: Path, runs: Sequence[str]) -> dict[str, int]:
    """Machine -> how many cached scores of ``runs`` (run folder names) and of the baselines it computed:
    caches are committed with the runs, so a page may mix the scores of several sittings."""
    caches = [c for name in runs for c in sorted((runs_dir / name / "test").glob("*.json"))]
    caches += sorted((runs_dir / "baselines").glob("*.json"))
    machines: dict[str, int] = {}
    for cache in caches:
        machine = str(json.loads(cache.read_text()).get("machine", "a machine not recorded"))
        machines[machine] = machines.get(machine, 0) + 1
    return machines


def machines_line(machines: dict[str, int]) -> str:
    """The machines that computed a page's scores: the one machine, or each with its count."""
    if len(machines) <= 1:
        return next(iter(machines), machine_description())
    return "; ".join(f"{m} ({n} score{'' if n == 1 else 's'})" for m, n in machines.items())


def _mean_range(values: Sequence[float], fmt: str = "{:.0f}") -> str:
    """'mean' for one value, 'mean (min-max)' for several."""
    mean = sum(values) / len(values)
    if len(values) < 2 or min(values) == max(values):
        return fmt.format(mean)
    return f"{fmt.format(mean)} ({fmt.format(min(values))}-{fmt.format(max(values))})"


def _best_run(grid: GridScores, variant: str) -> Path | None:
    """The run of ``variant`` with the best test-set success (ties: the lower mean error)."""
    pairs = list(zip(grid.runs.get(variant, []), grid.scores.get(variant, []), strict=False))
    if not pairs:
        return None
    return min(pairs, key=lambda p: (-p[1]["all"]["success_rate"], p[1]["all"]["mean_error_m"]))[0]


def figures(
    grid: GridScores, img_dir: Path, *, path_variants: Sequence[str] = ("saccl", "saccl_belief")
) -> list[Path]:
    """Training curves over seeds (all variants) and, for scenarios with obstacles, the paths of
    ``PATH_CASES`` by the best run of each of ``path_variants`` that has one."""
    made = []
    if grid.runs:
        curves = img_dir / f"results_{grid.scenario}_curves.png"
        made.append(plot_variant_curves(grid.runs, curves, title=grid.scenario))
    for variant in path_variants:
        best = _best_run(grid, variant)
        if best is None or grid.scenario == "free":
            continue
        ts = load_testset(grid.testset)
        cases = [i for i in PATH_CASES if i < len(ts)]
        res = evaluate(load_policy(best), ts.subset(cases), EvalConfig(progress=False, observer=False))
        out = img_dir / f"results_{grid.scenario}_paths_{variant}.png"
        made.append(plot_paths(res, list(range(len(cases))), out))
    return made


def follow_up_figures(name: str, grid: GridScores, img_dir: Path) -> list[Path]:
    """A follow-up grid's training curves over seeds for one scenario (``results_<name>_<scenario>_curves.png``)."""
    if not grid.runs:
        return []
    path = img_dir / f"results_{name}_{grid.scenario}_curves.png"
    return [plot_variant_curves(grid.runs, path, title=f"{name}: {grid.scenario}")]


def setup_markdown(
    cfg: SweepConfig, grids: Sequence[GridScores], follow_ups: Sequence[str] = ()
) -> list[str]:
    """The paper's stated training setup (``PAPER_SETUP``) beside this grid's, read from the saved
    config of a finished ``saccl`` run (else the config the sweep would train with); ``follow_ups``: the
    names of the follow-up grids the page holds."""
    from saccl.training.config import get_field, saved_config

    runs = [d for g in grids for d in g.runs.get("saccl", [])]
    if runs:
        ours, source = saved_config(load_file(runs[0] / "config.yaml")), f"`{runs[0] / 'config.yaml'}`"
    else:
        ours, source = cfg.planned_config("saccl"), "the sweep's planned config"
    lines = [
        "### The paper's setup and this grid's",
        "",
        f"What the paper's text states, beside this grid's values ({source}; the same for every variant "
        "but the flags of `VARIANTS`):",
        "",
        "| setting | the paper | this grid |",
        "|---|---|---|",
    ]
    for setting, paper, keys in PAPER_SETUP:
        values = "; ".join(f"`{k}` {to_plain(get_field(ours, k))}" for k in keys)
        lines.append(f"| {setting} | {paper} | {values} |")
    lines += [
        "",
        "Where our numbers fall short of the paper's, this is what differs: the budget above is the paper's "
        "stabilisation point, not its 8000 episodes, and the wall-clock cap can end a slow variant first "
        "(the 'trained' column; it is wall clock on a shared machine, so how many episodes fit in it varies "
        "with the load); the obstacles' positions and sizes and everything Table 4 holds are this "
        "project's choices.",
        "",
    ]
    if follow_ups:
        lines[-2] += (
            " The follow-up grids below each change part of it: "
            + "; ".join(f"`{n}`, {FOLLOW_UP_CHANGES.get(n, 'a grid of its own')}" for n in follow_ups)
            + "."
        )
    return lines


def hours_left(
    todo: Sequence[Job], finished: Sequence[Job], summaries: Sequence[dict[str, Any]], cap_s: float
) -> float:
    """Core-hours the ``todo`` jobs should take: each at the mean wall clock (s) of its variant's finished
    runs (``summaries``, in the order of ``finished``). A variant with none yet counts at the mean of the
    finished runs that ran to their episode budget or the cap (not those stopped on a perfect validation:
    the default is cheaper than its budget), or at the wall-clock cap ``cap_s`` when there is none."""
    by_variant: dict[str, list[float]] = {}
    for job, summary in zip(finished, summaries, strict=True):
        by_variant.setdefault(job.variant, []).append(float(summary["wall_clock_s"]))
    whole = [float(s["wall_clock_s"]) for s in summaries if s.get("stop_reason") != "target_success"]
    fallback = sum(whole) / len(whole) if whole else cap_s
    seconds = sum(
        sum(by_variant[j.variant]) / len(by_variant[j.variant]) if j.variant in by_variant else fallback
        for j in todo
    )
    return seconds / 3600


def _commits(runs: Sequence[Path]) -> str:
    """The code commits ``runs`` were trained at (their ``summary.json``), and those of the runs they
    continue (``continued_from.json``, ``saccl.experiments.jobs.continue_runs``), as the page writes them."""

    def commits(files: Sequence[Path]) -> str:
        found = {str(json.loads(f.read_text()).get("code_commit"))[:7] for f in files if f.is_file()}
        return ", ".join(f"`{c}`" for c in sorted(found))

    origins = commits([d / "continued_from.json" for d in runs])
    return (commits([d / "summary.json" for d in runs]) or "none yet") + (
        f" (continuing runs trained at {origins})" if origins else ""
    )


def _shown(path: Path) -> Path:
    """``path`` as a user of this checkout types it (relative to the repository when inside it)."""
    return path.relative_to(ROOT) if path.is_absolute() and path.is_relative_to(ROOT) else path


def follow_up_markdown(
    name: str,
    cfg: SweepConfig,
    grids: Sequence[GridScores],
    main: Sequence[GridScores],
    figs: Sequence[Path] = (),
    page_dir: Path | None = None,
) -> list[str]:
    """A follow-up grid's section: its setup, its tables, and each of its rows against the ablation grid's
    row of the same variant and the paper's rate, the gaps judged against the test set's case noise."""
    jobs = plan(cfg)
    finished = [cfg.runs_dir / j.name for j in jobs if job_state(cfg.runs_dir / j.name) == "done"]
    setup = [f"recipe `{_shown(cfg.recipe)}`"] if cfg.recipe else ["the defaults"]
    setup += [f"`{k}` {to_plain(v)}" for k, v in cfg.overrides.items()]
    cap = (
        "no wall-clock cap" if cfg.max_wall_clock_s == float("inf") else f"{cfg.max_wall_clock_s / 3600:g} h"
    )
    snaps = "".join(
        f"; also scored: each run's snapshot of episode {e} ('at {e} ep')" for e in cfg.snapshot_episodes
    )
    lines = [
        f"## Follow-up grid `{name}`: {FOLLOW_UP_CHANGES.get(name, 'a grid of its own')}",
        "",
        f"Runs: `{_shown(cfg.runs_dir)}` (`python -m saccl.experiments.sweep --grid {name}`): "
        f"{', '.join(setup)}; {cfg.episodes} episodes, {cap}, early stop on a perfect validation as in the grid; "
        "seeds " + ", ".join(f"{v} {n}" for v, n in cfg.seeds.items()) + f"{snaps}. "
        f"**{len(finished)} of {len(jobs)} jobs have finished**; trained at commit {_commits(finished)}.",
        "",
    ]
    by_scenario = {g.scenario: g for g in main}
    for grid in grids:
        if not grid.scores:
            continue
        lines.append(
            grid_markdown(
                grid.scenario,
                grid.scores,
                trained=grid.trained,
                paper_rows=False,
                heading=f"`{name}`: {grid.scenario}",
            )
        )
        ref = by_scenario.get(grid.scenario)
        _, paper = PAPER_RESULTS.get(grid.scenario, ("", {}))
        for method, runs in grid.scores.items():
            variant = method.split("@")[0]
            rates = [r[ALL]["success_rate"] for r in runs if ALL in r]
            mean, n = sum(rates) / len(rates), runs[0][ALL]["n_episodes"]
            text = f"{100 * mean:.0f}% over {len(rates)} run{'s' * (len(rates) > 1)}"
            theirs = ref.scores.get(variant, []) if ref else []
            if theirs:
                base = [r[ALL]["success_rate"] for r in theirs]
                mb = sum(base) / len(base)
                beyond, gap = case_gap(mb, theirs[0][ALL]["n_episodes"], mean, n)
                text += (
                    f", against {100 * mb:.0f}% for the ablation grid's {method_label(variant)} "
                    f"({len(base)} run{'s' * (len(base) > 1)}, commit {_commits(ref.runs[variant])}): {gap}, "
                    f"{'beyond' if beyond else 'within'} the test set's case noise"
                )

            stated = paper.get(variant, {}).get(ALL)
            if stated is not None and stated.success_rate is not None:
                text += f"; the paper: {100 * stated.success_rate:.0f}%"
            lines.append(f"- {method_label(method)}: {text}.")
        lines.append("")
        for fig in (f for f in figs if f.stem.endswith(f"_{grid.scenario}_curves")):
            rel = fig.relative_to(page_dir) if page_dir and fig.is_relative_to(page_dir) else fig
            lines += [f"![{fig.stem}]({rel})", ""]
    return lines


#: Test cases behind each of the paper's rates ("each algorithm model was subjected to 100 random tests").
PAPER_CASES = 100

#: What the follow-up grids do not test, as the page says it after their verdicts.
UNTESTED = (
    "Not trained by a grid: the robot's motion. The paper moves a point (`P_t = P_(t-1) + a_t v_max dt`, its "
    "Eq. 15); a probe outside this repository (as issue #39 reports it) that replaced the diff-drive step "
    "with exactly that (stopping 0.3 m short of "
    "obstacles, all else unchanged) trained `saccl` for 3000 episodes on `fixed` with 2 seeds and scored "
    "60% and 74% on the shipped set, against 55-63% for the robot: a few points, not the gap (docs/notes.md, "
    "'The motion probe (issue #39)'). Left unexplained, because the paper's text does not give them: its "
    "Table 4 (networks, learning rates, batch, PER's alpha and beta, the replay's capacity), the weights of "
    "its reward terms (R_s, R_d, R_i, R_o, R_t), and the obstacles' positions and sizes."
)


def _side(rate: float, n: int, grid: float, n_grid: int) -> str:
    """``above``, ``within`` or ``below`` the case noise of the grid's rate (``case_gap``)."""
    moved, _ = case_gap(grid, n_grid, rate, n)
    return "within" if not moved else "above" if rate > grid else "below"


def _verdict(rate: float, n: int, grid: float, n_grid: int, paper: float) -> str:
    """How a follow-up's rate stands against the ablation grid's and the paper's, each gap judged against the
    case noise (``case_gap``; the paper's rate over ``PAPER_CASES`` cases)."""
    off_paper, _ = case_gap(paper, PAPER_CASES, rate, n)
    side = _side(rate, n, grid, n_grid)
    if not off_paper:
        return "reaches the paper's rate (within the case noise)"
    if side == "above":
        share = 100 * (rate - grid) / (paper - grid) if paper > grid else 100.0
        return f"closes {share:.0f}% of the gap (beyond the case noise of the grid's rate) and stays below the paper's"
    if side == "below":
        return "falls further from the paper's rate (beyond the case noise of the grid's)"
    return "does not move the grid's rate beyond the case noise"


def _seeds_note(rates: Sequence[float], n: int, grid: float, n_grid: int) -> str:
    """Where the seeds disagree, their range and how many alone sit above, within or below the case noise of
    the grid's rate (``_side``): a mean of 2-3 runs can pass a test over its cases that some of its seeds fail."""
    sides = [_side(r, n, grid, n_grid) for r in rates]
    if len(set(sides)) < 2:
        return ""
    counts = ", ".join(f"{sides.count(k)} {k}" for k in ("above", "within", "below") if k in sides)
    return (
        f"; but its seeds disagree ({100 * min(rates):.0f}-{100 * max(rates):.0f}%; alone, against the case "
        f"noise of the grid's rate: {counts})"
    )


def answer_markdown(
    main: Sequence[GridScores], follow_ups: Sequence[tuple[str, SweepConfig, Sequence[GridScores]]]
) -> list[str]:
    """Why the paper's rates are or are not reached: for each published rate, the grid's and every follow-up
    row of that variant, with a verdict (``_verdict``); then what no grid tests (``UNTESTED``)."""
    lines = ["## Why the paper's numbers are or are not reached here", ""]
    for grid in main:
        _, paper = PAPER_RESULTS.get(grid.scenario, ("", {}))
        for variant, groups in paper.items():
            stated = groups.get(ALL)
            runs = grid.scores.get(variant, [])
            if stated is None or stated.success_rate is None or not runs:
                continue
            base = [r[ALL]["success_rate"] for r in runs]
            mb, nb = sum(base) / len(base), runs[0][ALL]["n_episodes"]
            parts = []
            for name, _cfg, grids in follow_ups:
                for g in (g for g in grids if g.scenario == grid.scenario):
                    for method, rows in g.scores.items():
                        if method.split("@")[0] != variant:
                            continue
                        rates = [r[ALL]["success_rate"] for r in rows]
                        rate, n = sum(rates) / len(rates), rows[0][ALL]["n_episodes"]
                        verdict = _verdict(rate, n, mb, nb, stated.success_rate)
                        verdict += _seeds_note(rates, n, mb, nb)
                        parts.append(
                            f"`{name}` {method_label(method)}, {100 * rate:.0f}% ({len(rows)} run{'s' * (len(rows) > 1)}): "
                            f"{verdict}"
                        )
            lines.append(
                f"- {method_label(variant)} on `{grid.scenario}` (the paper: {100 * stated.success_rate:.0f}%; the "
                f"ablation grid: {100 * mb:.0f}%): "
                + (
                    "; ".join(parts)
                    if parts
                    else "no follow-up grid has a finished run of it yet"
                    if any(variant in c.seeds and grid.scenario in c.scenarios for _n, c, _g in follow_ups)
                    else "no follow-up grid trains it"
                )
                + "."
            )
    return [*lines, "", UNTESTED, ""]


def results_page(
    grids: Sequence[GridScores],
    figures_by_scenario: dict[str, list[Path]],
    *,
    command: str,
    cfg: SweepConfig,
    page_dir: Path,
    follow_ups: Sequence[tuple[str, SweepConfig, Sequence[GridScores]]] = (),
    follow_up_figs: dict[str, list[Path]] | None = None,
) -> str:
    """``docs/results.md``: per scenario the table over seeds, the paper's orderings, the figures; then each
    follow-up grid (``follow_up_markdown``, its figures in ``follow_up_figs[name]``)."""
    jobs = plan(cfg)
    finished = [j for j in jobs if job_state(cfg.runs_dir / j.name) == "done"]
    done = len(finished)
    summaries = [json.loads((cfg.runs_dir / j.name / "summary.json").read_text()) for j in finished]
    left = ""
    if 0 < done < len(jobs):
        todo = [j for j in jobs if j not in finished]
        hours = hours_left(todo, finished, summaries, cfg.max_wall_clock_s)
        left = (
            f" The {len(todo)} left need about {hours:.0f} core-hours more (an estimate: each job at the mean "
            "wall clock of its variant's finished runs; a variant with none at the mean of the runs that "
            "ran to their budget or the cap, or at the cap)."
        )
    machines = scoring_machines(cfg.runs_dir, [j.name for j in finished])
    trained_at = (
        f" Trained at commit {_commits([cfg.runs_dir / j.name for j in finished])} (each run's `summary.json`: "
        "one training code for the whole grid is how its budgets stay equal)."
        if finished
        else ""
    )
    lines = [
        "# Results",
        "",
        f"Generated by `{command}` on {datetime.date.today().isoformat()}.",
        "",
        f"Scored on: {machines_line(machines)} (how long each run trained, and at which commit, is in its "
        "summary.json).",
        "",
        f"Runs: the sweep grid under `{cfg.runs_dir}` (`saccl/experiments/sweep.py`): every variant trained with "
        f"the same budget, {cfg.episodes} episodes and {cfg.max_wall_clock_s / 3600:g} h of wall clock at most, "
        "early stop on a perfect validation (the default), the same reward, curriculum regions and networks; "
        "seeds " + ", ".join(f"{v} {n}" for v, n in cfg.seeds.items()) + ". "
        f"**{done} of {len(jobs)} jobs have finished**; only finished runs are counted, "
        f"the 'runs' column says how many.{left}{trained_at} Protocol (docs/evaluation.md): every case of the shipped test set "
        "once, deterministic policy, the case's own noise seed.",
        "",
    ]
    lines += setup_markdown(cfg, grids, [name for name, _, _ in follow_ups])
    for grid in grids:
        lines.append(grid_markdown(grid.scenario, grid.scores, trained=grid.trained))
        success = {
            m: {g: [r[g]["success_rate"] for r in runs if g in r] for g in {g for r in runs for g in r}}
            for m, runs in grid.scores.items()
        }
        cases = {m: {g: r[g]["n_episodes"] for r in runs[:1] for g in r} for m, runs in grid.scores.items()}
        orders = paper_orderings(grid.scenario, success, cases)
        if orders:
            lines += ["The paper's orderings:", ""] + [f"- {c}: {v}." for c, v in orders] + [""]
        chance = against_baseline(list(grid.runs), success, cases, "random")
        if chance:
            intro = "Against the `random` baseline (a uniformly random direction every step, no training):"
            lines += [intro, ""] + [f"- {m}: {v}." for m, v in chance] + [""]
        cut = [f"{method_label(m)} ({n} of {len(grid.runs[m])})" for m, n in grid.cut.items() if n]
        if cut:
            lines += [
                "Stopped by the wall clock before the episode budget, so trained on fewer episodes than the "
                f"rest (the 'trained' column): {', '.join(cut)}.",
                "",
            ]
        for fig in figures_by_scenario.get(grid.scenario, []):
            rel = fig.relative_to(page_dir) if fig.is_relative_to(page_dir) else fig
            if "_paths_" in fig.stem:
                variant = fig.stem.split("_paths_", 1)[1]
                lines += [
                    f"Paths of six test cases by the {method_label(variant)} run with the best test-set success:",
                    "",
                ]
            lines += [f"![{fig.stem}]({rel})", ""]
    for name, follow_cfg, follow_grids in follow_ups:
        figs = (follow_up_figs or {}).get(name, [])
        lines += follow_up_markdown(name, follow_cfg, follow_grids, grids, figs, page_dir)
    if follow_ups:
        lines += answer_markdown(grids, follow_ups)
    return "\n".join(lines)
