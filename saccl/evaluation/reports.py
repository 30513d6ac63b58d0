"""Reports: per-case CSV, Markdown summaries, the paper-style ablation table, and the paper's plots.

* ``write_episodes_csv`` / ``read_episodes_csv``: one row per episode (``EpisodeResult.row``).
* ``summary_markdown`` / ``write_summary``: success rate, mean/median localization error, steps, path
  length and collisions, per test set and per subgroup (``summary.md`` + ``summary.json``).
* ``grid_markdown``, ``paper_orderings``, ``case_noise``: our numbers over seeds beside the paper's
  (Tables 5, 6, 8), and how far the test set's cases let an ordering be read.
* Plots (matplotlib, Agg): ``plot_training_curves`` (Figs 4, 6, 13), ``plot_paths`` (Figs 5, 7, 14),
  ``plot_sources`` (Fig 8).

Units as in the rest of saccl: m, CPM, m^-1 (labels show cm^-1 for mu, as the paper does).
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saccl.config import write_json
from saccl.evaluation.protocol import ALL, EpisodeResult, EvalResult
from saccl.safeio import atomic_path, atomic_write_text
from saccl.sim.world import obstacle_rgba
from saccl.task.testset import TestSet

__all__ = [
    "PAPER_RESULTS",
    "PAPER_SETUP",
    "PAPER_VARIANTS",
    "TRAINING_COLUMNS",
    "PaperNumber",
    "against_baseline",
    "case_gap",
    "case_noise",
    "grid_markdown",
    "method_label",
    "paper_orderings",
    "plot_paths",
    "plot_sources",
    "plot_training_curves",
    "read_episodes_csv",
    "read_training_csv",
    "summary_markdown",
    "write_episodes_csv",
    "write_summary",
]


# ---------------------------------------------------------------------------------------------- paper numbers
@dataclass(frozen=True)
class PaperNumber:
    """One published result: success rate in [0, 1] and mean localization error, m (None: not given)."""

    success_rate: float | None = None
    mean_error_m: float | None = None


#: The paper's published numbers: protocol -> (table, variant -> group -> PaperNumber). Groups of the
#: ``unknown`` protocol are the test-set labels (``mu_0.1cm`` = 0.1 cm^-1, ``mu_0.2cm`` = 0.2 cm^-1).
PAPER_RESULTS: dict[str, tuple[str, dict[str, dict[str, PaperNumber]]]] = {
    "free": (
        "Table 8",
        {
            "sac": {ALL: PaperNumber(0.38)},
            "sac_cl": {ALL: PaperNumber(0.63)},
            "sac_lstm": {ALL: PaperNumber(0.98)},
            "saccl": {ALL: PaperNumber()},  # the text gives no SACCL success rate for Table 8
        },
    ),
    "fixed": (
        "Table 5",
        {
            "sac": {ALL: PaperNumber()},  # not run on the obstacle protocols in the paper
            "sac_cl": {ALL: PaperNumber(0.72, 2.73)},
            "sac_lstm": {ALL: PaperNumber(0.83, 2.18)},
            "saccl": {ALL: PaperNumber(0.98, 0.38)},
        },
    ),
    "unknown": (
        "Table 6",
        {
            "saccl": {
                ALL: PaperNumber(0.93, 0.69),
                "mu_0.1cm": PaperNumber(0.9667),
                "mu_0.2cm": PaperNumber(0.90),
            },
        },
    ),
}


#: What the paper's text states of its training setup: (setting, the paper's words and where, the dotted
#: keys of a run's config that this grid sets for it). ``docs/results.md`` puts our values beside them.
PAPER_SETUP: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    (
        "training budget",
        "8000 episodes on fixed and on unknown (sec. IV.1, IV.2); the curves settle near episode 3000",
        ("episodes", "max_wall_clock_s"),
    ),
    (
        "curriculum",
        "sources in U1, U2, U3, U4 in turn, 500 episodes each, then the whole area (sec. IV.1, Fig. 1)",
        (
            "curriculum.mode",
            "curriculum.episodes_per_region",
            "curriculum.success_threshold",
            "curriculum.window",
        ),
    ),
    (
        "networks and SAC",
        "its Table 4, which the text does not reproduce",
        ("agent.hidden_sizes", "sac.batch_size", "sac.actor_lr", "sac.gamma", "sac.utd_ratio"),
    ),
    (
        "prioritized replay",
        "alpha, beta and capacity: Table 4 again",
        ("replay.alpha", "replay.beta", "replay.capacity"),
    ),
    (
        "reward",
        "R_s, R_d, R_i, R_o (within 1.2 m), R_t named; no weights given (sec. III)",
        (
            "env.reward.success",
            "env.reward.rise",
            "env.reward.new_max",
            "env.reward.obstacle",
            "env.reward.time",
        ),
    ),
    (
        "speed rule",
        "1.0 / 0.8 / 0.6 m/s below 1000, to 5000, above 5000 CPM (sec. III)",
        ("env.speed.thresholds_cpm", "env.speed.speeds_m_s"),
    ),
)


#: The paper's methods (the variants its tables report), in table order; labelled in capitals.
PAPER_VARIANTS = tuple(dict.fromkeys(v for _table, methods in PAPER_RESULTS.values() for v in methods))


def method_label(method: str) -> str:
    """A method as the tables write it: the paper's in capitals (SACCL), the others as named; a snapshot's
    row ``variant@episode`` as 'SACCL at 3000 ep'."""
    variant, _, episode = method.partition("@")
    label = variant.upper() if variant in PAPER_VARIANTS else variant
    return f"{label} at {episode} ep" if episode else label


# ---------------------------------------------------------------------------------------------- CSV
EPISODE_COLUMNS = tuple(
    EpisodeResult("", "", 0, 0, False, 0.0, 0.0, 0, 0.0, 0, 0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)).row()
)


def _fmt_cell(value: Any) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def write_episodes_csv(result: EvalResult, path: str | Path) -> Path:
    """One row per episode, columns ``EPISODE_COLUMNS`` (floats at full precision)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(EPISODE_COLUMNS)
        for ep in result.episodes:
            writer.writerow([_fmt_cell(v) for v in ep.row().values()])
    return path


def read_episodes_csv(path: str | Path) -> list[dict[str, Any]]:
    """The rows of ``write_episodes_csv`` with numbers parsed."""
    ints = {"replica", "seed", "success", "steps", "collisions", "estimate_covered", "estimate_settled_step"}
    rows = []
    with Path(path).open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            rows.append(
                {
                    k: (int(v) if k in ints else v if k in ("case_id", "group") else float(v))
                    for k, v in row.items()
                }
            )
    return rows


# ---------------------------------------------------------------------------------------------- summaries
def _pct(x: float | None) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}%"


def _num(x: float | None, digits: int = 2) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


_SUMMARY_HEADER = (
    "| policy | test set | group | cases | episodes | success | mean error (m) | median error (m) "
    "| steps | steps (successes) | path (m) | collisions | estimate error mean / median (m) | 95% region covers "
    "| estimate settled at step |"
)


def _summary_rows(result: EvalResult) -> list[str]:
    lines = []
    for m in result.summary():
        lines.append(
            f"| {result.policy} | {result.testset.name} | {m.group} | {m.n_cases} | {m.n_episodes} "
            f"| {_pct(m.success_rate)} | {_num(m.mean_error_m)} | {_num(m.median_error_m)} "
            f"| {_num(m.mean_steps, 1)} | {_num(m.mean_steps_success, 1)} | {_num(m.mean_path_length_m, 1)} "
            f"| {_num(m.mean_collisions, 2)} | {_num(m.mean_estimate_error_m)} / {_num(m.median_estimate_error_m)} "
            f"| {_pct(m.estimate_coverage)} | {_num(m.mean_settled_step, 1)} |"
        )
    return lines


def summary_markdown(results: EvalResult | Sequence[EvalResult], title: str | None = None) -> str:
    """A Markdown table, one row per (policy, test set, group); ``all`` first within each result."""
    results = [results] if isinstance(results, EvalResult) else list(results)
    lines = [f"## {title}", ""] if title else []
    lines += [_SUMMARY_HEADER, "|" + "---|" * 15]
    for r in results:
        lines += _summary_rows(r)
    lines += [
        "",
        "Error: final robot-source distance. Steps and path: means over all episodes (a failure counts its "
        "full length); collisions: control periods with wall/obstacle contact, per episode. Estimate: the "
        "observer particle filter's posterior mean at the end (saccl.estimation.filter), its 95% credible region, and "
        "the mean first step from which it stays within 0.5 m of the source (over the episodes where it does).",
    ]
    return "\n".join(lines) + "\n"


def summary_dict(result: EvalResult) -> dict[str, Any]:
    """Machine-readable summary (for ``summary.json``)."""
    return {
        "policy": result.policy,
        "testset": result.testset.name,
        "noise_seeds": result.config.noise_seeds,
        "n_episodes": len(result.episodes),
        "wall_time_s": result.wall_time_s,
        "groups": [m.row() for m in result.summary()],
    }


def write_summary(result: EvalResult, out_dir: str | Path) -> tuple[Path, Path]:
    """``summary.md`` and ``summary.json`` in ``out_dir`` (NaN written as null, inf as "inf")."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "summary.md"
    atomic_write_text(md, summary_markdown(result, f"{result.policy} on {result.testset.name}"))
    js = out / "summary.json"
    write_json(summary_dict(result), js)
    return md, js


# ---------------------------------------------------------------------------------------------- ablation
def _spread(values: Sequence[float], fmt: Any) -> str:
    """``mean (min-max)`` over seeds; just the value for one seed."""
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return "—"
    mean = fmt(sum(vals) / len(vals))
    return mean if len(vals) == 1 else f"{mean} ({fmt(min(vals))}–{fmt(max(vals))})"


def grid_markdown(
    protocol: str,
    scores: Mapping[str, Sequence[Mapping[str, Mapping[str, Any]]]],
    *,
    trained: Mapping[str, str] | None = None,
    paper_rows: bool = True,
    heading: str | None = None,
) -> str:
    """The paper-style table for ``protocol`` over seeds: one row per (method, group) with the mean and the
    min-max spread over the method's runs, the paper's numbers beside them (``paper_rows``: a row for each
    of the paper's variants, "not run" where ``scores`` has none).

    Args:
        protocol: ``free``, ``fixed`` or ``unknown`` (selects the paper's table; another name: none).
        scores: method -> one mapping per seed (or one for a baseline): group -> ``GroupMetrics.row()``.
            Paper variants missing here are listed as "not run".
        trained: method -> what it was trained with, as text (episodes, wall clock).
        heading: the table's title (default ``protocol``).
    """
    table, paper = PAPER_RESULTS.get(protocol, ("", {}))
    trained = trained or {}
    lines = [f"### {heading or protocol}" + (f" (paper: {table})" if table else ""), ""]
    lines += [
        "| method | group | runs | trained | success (paper) | success (ours) | mean error m (paper) "
        "| mean error m (ours) | median error m | steps | path m | estimate error m | 95% region covers |",
        "|" + "---|" * 13,
    ]
    for method in dict.fromkeys([*(paper if paper_rows else ()), *scores]):
        label = method_label(method)
        runs = list(scores.get(method, []))
        theirs = paper.get(method, {})
        groups = list(dict.fromkeys([g for r in runs for g in r] + list(theirs))) or [ALL]
        for g in groups:
            p = theirs.get(g, PaperNumber())
            rows = [r[g] for r in runs if g in r]

            def col(key: str, fmt: Any, rows: list = rows) -> str:
                return _spread([r.get(key) for r in rows], fmt)

            ours = col("success_rate", _pct) if rows else "not run"
            lines.append(
                f"| {label} | {g} | {len(rows) or '—'} | {trained.get(method, '—')} | {_pct(p.success_rate)} "
                f"| {ours} | {_num(p.mean_error_m)} | {col('mean_error_m', _num)} "
                f"| {col('median_error_m', _num)} | {col('mean_steps', lambda x: _num(x, 1))} "
                f"| {col('mean_path_length_m', lambda x: _num(x, 1))} | {col('mean_estimate_error_m', _num)} "
                f"| {col('estimate_coverage', _pct)} |"
            )
    lines += [
        "",
        "Ours: mean over the runs (seeds), min–max in brackets. Paper columns: the numbers its text gives "
        "(— where it gives none). Error = final robot-source distance over all episodes; steps and path: means "
        "over all episodes; estimate: the observer particle filter's posterior mean at the end and its 95% "
        "region (docs/estimation.md).",
    ]
    return "\n".join(lines) + "\n"


def _label(method: str, group: str) -> str:
    return method.upper() + ("" if group == ALL else f" [{group}]")


def case_noise(pa: float, na: int, pb: float, nb: int) -> tuple[float, float]:
    """The 95% interval of the success-rate difference ``pb - pa`` that the test set's finite cases allow
    (Agresti-Caffo: one success and one failure added to each side, so a rate of 0 or 1 still has width).
    ``pa``, ``pb``: the seeds' mean rates on ``na``, ``nb`` cases. It counts the cases, not the seeds: the
    seeds of a method share the same cases, so more seeds do not narrow it."""
    qa, qb = (pa * na + 1) / (na + 2), (pb * nb + 1) / (nb + 2)
    half = 1.96 * math.sqrt(qa * (1 - qa) / (na + 2) + qb * (1 - qb) / (nb + 2))
    return qb - qa - half, qb - qa + half


def case_gap(pa: float, na: int, pb: float, nb: int) -> tuple[bool, str]:
    """Whether ``pb - pa`` is beyond the case noise (``case_noise``), and the gap as the pages write it."""
    lo, hi = case_noise(pa, na, pb, nb)
    text = (
        f"difference {100 * (pb - pa):+.0f} points, 95% interval {100 * lo:+.0f} to {100 * hi:+.0f} "
        f"over {na} and {nb} cases"
    )
    return lo > 0 or hi < 0, text


def paper_orderings(
    protocol: str,
    success: Mapping[str, Mapping[str, Sequence[float]]],
    cases: Mapping[str, Mapping[str, int]] | None = None,
) -> list[tuple[str, str]]:
    """Which of the paper's success orderings hold in ``success`` (method -> group -> the runs' rates):
    ``(claim, verdict)`` pairs. A claim "A < B" holds when A's mean is below B's, "on every seed" when both
    have at least 2 runs and their seed ranges do not overlap (a description, not a significance test: with
    2 runs a side that happens by chance often). With ``cases`` (method -> group -> test cases per run) the
    verdict also says whether the gap is beyond the test set's case noise (``case_noise``): a gap inside it
    could turn on held-out cases of the same ranges."""
    table, paper = PAPER_RESULTS.get(protocol, ("", {}))
    claims: list[tuple[str, str, str, str]] = []  # (method a, group a, method b, group b): a < b
    ranked = sorted(
        (p.success_rate, m)
        for m, groups in paper.items()
        if (p := groups.get(ALL)) and p.success_rate is not None
    )
    claims += [(a, ALL, b, ALL) for (_, a), (_, b) in zip(ranked, ranked[1:], strict=False)]
    for m, groups in paper.items():  # within a method: e.g. mu 0.2 cm^-1 below mu 0.1 cm^-1
        sub = sorted(
            (p.success_rate, g) for g, p in groups.items() if g != ALL and p.success_rate is not None
        )
        claims += [(m, ga, m, gb) for (_, ga), (_, gb) in zip(sub, sub[1:], strict=False)]
    out = []
    for a, ga, b, gb in claims:
        claim = f"{_label(a, ga)} < {_label(b, gb)} ({table})"
        xa, xb = success.get(a, {}).get(ga, []), success.get(b, {}).get(gb, [])
        if not xa or not xb:
            out.append((claim, "not tested (a method has no finished run)"))
            continue
        ma, mb = sum(xa) / len(xa), sum(xb) / len(xb)
        nums = f"ours {100 * ma:.0f}% vs {100 * mb:.0f}% over {len(xa)} and {len(xb)} runs"
        if min(len(xa), len(xb)) < 2:  # one run has no spread: no verdict on clarity
            sides = "both sides" if max(len(xa), len(xb)) < 2 else "one side"
            spread = f", a single run on {sides} (no seed spread yet)"
        elif ma < mb:
            spread = ", on every seed" if max(xa) < min(xb) else ", within the seed spread"
        else:
            spread = ", on every seed" if min(xa) > max(xb) else ", within the seed spread"
        na, nb = (cases or {}).get(a, {}).get(ga), (cases or {}).get(b, {}).get(gb)
        if na and nb:
            beyond, gap = case_gap(ma, na, mb, nb)
            spread += f"; {'beyond' if beyond else 'within'} the test set's case noise"
            nums += f"; {gap}"
        if ma == mb:
            verdict = "does not hold: equal"
        else:
            verdict = ("holds" if ma < mb else "does not hold") + spread
        out.append((claim, f"{verdict} ({nums})"))
    return out


def against_baseline(
    methods: Sequence[str],
    success: Mapping[str, Mapping[str, Sequence[float]]],
    cases: Mapping[str, Mapping[str, int]],
    baseline: str = "random",
) -> list[tuple[str, str]]:
    """Whether each of ``methods`` finds more sources than ``baseline`` on the whole test set (a policy
    that learned nothing still finds some by chance): ``(method, verdict)`` pairs in ``methods``' order,
    the gap judged against the test set's case noise (``case_noise``). Empty without the baseline's
    score."""
    base, nb = success.get(baseline, {}).get(ALL), cases.get(baseline, {}).get(ALL)
    if not base or not nb:
        return []
    pb = sum(base) / len(base)
    out = []
    for m in methods:
        xa, na = success.get(m, {}).get(ALL), cases.get(m, {}).get(ALL)
        if not xa or not na:
            continue
        ma = sum(xa) / len(xa)
        beyond, gap = case_gap(pb, nb, ma, na)  # the gap ma - pb
        verdict = ("above it" if ma > pb else "below it") if beyond else "not distinguishable from it"
        noise = "beyond" if beyond else "within"
        text = (
            f"{100 * ma:.3g}% against {100 * pb:.3g}%, {verdict} ({noise} the test set's case noise: {gap})"
        )
        out.append((method_label(m), text))
    return out


# ---------------------------------------------------------------------------------------------- plots
def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _draw_arena(ax: Any, case: Any, *, title: str = "") -> None:
    from matplotlib.patches import Polygon, Rectangle

    w, h = case.arena
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=1.5, ec="k"))
    for ob in case.obstacles:
        poly = Polygon(
            ob.corners(),
            closed=True,
            fc=obstacle_rgba(ob.mu_per_m, ob.known),
            ec="k" if ob.known else "tab:purple",
            lw=1.0,
            ls="-" if ob.known else "--",
            hatch=None if ob.known else "//",
        )
        ax.add_patch(poly)
        mu = "inf" if math.isinf(ob.mu_per_m) else f"{ob.mu_per_m / 100:.2g}"
        ax.annotate(f"{mu}", ob.center, ha="center", va="center", fontsize=6, color="tab:red")
    ax.set_xlim(-0.5, w + 0.5)
    ax.set_ylim(-0.5, h + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=8)


def plot_paths(
    result: EvalResult,
    indices: Sequence[int] | None,
    path: str | Path,
    *,
    columns: int = 3,
) -> Path:
    """The robot's path over the arena for the chosen cases (replica 0): obstacles shaded by mu as in the
    3D views (``saccl.sim.world.obstacle_rgba``; unknown ones hatched, purple edge, label = mu in cm^-1),
    source (red star) with its success radius, start (green circle), end (blue square). ``indices``: test-set indices; None = the first six."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    plt = _pyplot()
    ts = result.testset
    idx = list(range(min(6, len(ts)))) if indices is None else list(indices)
    if not idx:
        raise ValueError("no cases to plot")
    by_id = {(e.case_id, e.replica): e for e in result.episodes}
    cols = min(columns, len(idx))
    rows = math.ceil(len(idx) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.flat[len(idx) :]:
        ax.axis("off")
    for ax, i in zip(axes.flat, idx, strict=False):
        entry = ts[i]
        ep = by_id.get((entry.id, 0))
        if ep is None:
            raise ValueError(f"case {entry.id} (index {i}) was not evaluated")
        status = "success" if ep.success else "failed"
        _draw_arena(
            ax,
            entry.case,
            title=f"{entry.id} [{entry.group}]\n{status}, error {ep.final_error_m:.2f} m, {ep.steps} steps",
        )
        sx, sy = entry.case.source_xy
        ax.add_patch(Circle((sx, sy), entry.case.success_radius_m, fill=False, ec="tab:red", lw=0.8, ls=":"))
        if ep.path_xy is not None:
            ax.plot(ep.path_xy[:, 0], ep.path_xy[:, 1], "-", color="tab:blue", lw=1.0)
        ax.plot(*entry.case.start_xy, "o", color="tab:green", ms=6)
        ax.plot(*ep.end_xy, "s", color="tab:blue", ms=5)
        ax.plot(sx, sy, "*", color="tab:red", ms=11)
    handles = [
        Line2D([], [], marker="*", color="tab:red", ls="", ms=10, label="source"),
        Line2D([], [], marker="o", color="tab:green", ls="", label="start"),
        Line2D([], [], marker="s", color="tab:blue", ls="", label="end"),
        Line2D([], [], color="tab:blue", label="path"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(f"{result.policy} on {ts.name}: paths (obstacle shade = mu, labels in cm^-1)", fontsize=9)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return _save(fig, path)


def plot_sources(testset: TestSet, path: str | Path, result: EvalResult | None = None) -> Path:
    """Source locations of a test set (Fig 8), coloured by subgroup; with ``result``, failures are marked
    with a cross. The known obstacles of the first case are drawn for orientation; start positions are
    small grey dots."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.2, 5.2))
    first = testset[0].case
    from dataclasses import replace

    _draw_arena(ax, replace(first, obstacles=first.known_obstacles), title="")
    starts = np.array([e.case.start_xy for e in testset])
    ax.scatter(starts[:, 0], starts[:, 1], s=6, c="0.6", label="start", zorder=2)
    failed = set()
    if result is not None:
        failed = {e.case_id for e in result.episodes if e.replica == 0 and not e.success}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, g in enumerate(testset.groups):
        pts = np.array([e.case.source_xy for e in testset if e.group == g])
        ax.scatter(
            pts[:, 0],
            pts[:, 1],
            s=22,
            marker="*",
            color=colors[k % len(colors)],
            label=f"source [{g}]",
            zorder=3,
        )
    if failed:
        pts = np.array([e.case.source_xy for e in testset if e.id in failed])
        ax.scatter(pts[:, 0], pts[:, 1], s=50, marker="x", color="k", label="failed", zorder=4)
    ax.set_title(f"{testset.name}: {len(testset)} source locations", fontsize=9)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
    fig.tight_layout()
    return _save(fig, path)


#: Columns a training run's per-episode CSV must have for ``plot_training_curves``.
TRAINING_COLUMNS = ("episode", "reward", "final_error_m", "success", "region")
#: Accepted alternative spellings -> our name (first match wins).
_TRAINING_ALIASES = {
    "episode": ("episode", "episodes", "ep"),
    "reward": ("reward", "return", "episode_return", "episode_reward"),
    "final_error_m": ("final_error_m", "final_distance_m", "distance_m", "error_m"),
    "success": ("success", "is_success", "succeeded"),
    "steps": ("steps", "episode_steps", "length"),
    "region": ("region", "curriculum_region", "stage", "curriculum_stage"),
}


def read_training_csv(path: str | Path) -> dict[str, list[Any]]:
    """A run's per-episode CSV as columns ``episode, reward, final_error_m, success, steps, region``
    (``steps`` optional; the region is kept as text, the others as numbers).

    Raises:
        ValueError: a required column is missing (the message lists the columns found).
    """
    with Path(path).open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames or []
        rows = list(reader)
    mapping: dict[str, str] = {}
    for ours, names in _TRAINING_ALIASES.items():
        for n in names:
            if n in header:
                mapping[ours] = n
                break
    missing = [c for c in TRAINING_COLUMNS if c not in mapping]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; found {header}")
    out: dict[str, list[Any]] = {k: [] for k in mapping}
    for row in rows:
        for ours, theirs in mapping.items():
            v = row[theirs]
            if ours == "region":
                out[ours].append(v)
            elif ours == "success":
                out[ours].append(1.0 if str(v).strip().lower() in ("1", "1.0", "true", "yes") else 0.0)
            else:
                out[ours].append(float(v) if v not in ("", None) else math.nan)
    return out


def _rolling(x: np.ndarray, window: int) -> np.ndarray:
    out = np.full(len(x), np.nan)
    for i in range(len(x)):
        seg = x[max(0, i - window + 1) : i + 1]
        seg = seg[np.isfinite(seg)]
        if seg.size:
            out[i] = seg.mean()
    return out


def plot_training_curves(
    csv_path: str | Path, path: str | Path, *, window: int = 50, title: str = ""
) -> Path:
    """Episode reward, final error and success rate vs episode (Figs 4, 6, 13), raw and as a rolling mean
    over ``window`` episodes, with dashed lines where the curriculum region changes."""
    plt = _pyplot()
    cols = read_training_csv(csv_path)
    ep = np.asarray(cols["episode"], dtype=float)
    region = cols["region"]
    changes = [(ep[i], region[i]) for i in range(1, len(region)) if region[i] != region[i - 1]]
    panels = (
        ("reward", "episode reward"),
        ("final_error_m", "final error (m)"),
        ("success", f"success rate (rolling {window})"),
    )
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 7.0), sharex=True)
    for ax, (key, label) in zip(axes, panels, strict=True):
        y = np.asarray(cols[key], dtype=float)
        if key != "success":
            ax.plot(ep, y, color="0.75", lw=0.6, label="per episode")
        ax.plot(ep, _rolling(y, window), color="tab:blue", lw=1.4, label=f"rolling mean ({window})")
        for x, _name in changes:
            ax.axvline(x, color="tab:red", ls="--", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    labels = ([(ep[0], region[0])] if region else []) + changes
    for x, name in labels:
        axes[0].text(
            x, 1.02, str(name)[:24], transform=axes[0].get_xaxis_transform(), fontsize=7, color="tab:red"
        )
    axes[1].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("episode")
    axes[-1].set_ylim(-0.05, 1.05)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_variant_curves(
    runs: Mapping[str, Sequence[str | Path]],
    path: str | Path,
    *,
    window: int = 100,
    title: str = "",
) -> Path:
    """The paper's Figs 4, 6 and 13 over seeds: episode reward, final error and success rate against the
    episode for every variant, each a rolling mean over ``window`` episodes averaged over the variant's
    runs (``runs``: variant -> run directories), the spread over seeds (min to max) shaded, and each run's
    curriculum stage changes marked as short ticks at the top in the variant's colour. Past the episode where
    the first seed stopped (an early stop, or the wall clock) the mean is over fewer seeds: drawn dashed and
    not shaded, with a dot where each run ended."""
    plt = _pyplot()
    panels = (("reward", "episode reward"), ("final_error_m", "final error (m)"), ("success", "success rate"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(8.0, 7.5), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (variant, dirs) in enumerate(runs.items()):
        colour = colours[k % len(colours)]
        cols = [read_training_csv(Path(d) / "metrics" / "episodes.csv") for d in dirs]
        cols = [c for c in cols if c["episode"]]
        if not cols:
            continue
        n = max(len(c["episode"]) for c in cols)
        all_seeds = min(len(c["episode"]) for c in cols)  # episodes every seed reached
        ep = np.arange(1, n + 1, dtype=float)
        for ax, (key, label) in zip(axes, panels, strict=True):
            curves = np.full((len(cols), n), np.nan)
            for i, c in enumerate(cols):
                y = _rolling(np.asarray(c[key], dtype=float), window)
                curves[i, : len(y)] = y
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # episodes that only some seeds reached
                mean, lo, hi = np.nanmean(curves, 0), np.nanmin(curves, 0), np.nanmax(curves, 0)
            ax.plot(
                ep[:all_seeds],
                mean[:all_seeds],
                color=colour,
                lw=1.3,
                label=f"{variant} ({len(cols)} seed{'s' * (len(cols) > 1)})",
            )
            if n > all_seeds:
                ax.plot(ep[all_seeds - 1 :], mean[all_seeds - 1 :], color=colour, lw=1.0, ls="--")
            if len(cols) > 1:
                ax.fill_between(
                    ep[:all_seeds], lo[:all_seeds], hi[:all_seeds], color=colour, alpha=0.18, lw=0
                )
                ends = [len(c["episode"]) for c in cols]
                ax.plot(ends, [curves[i, e - 1] for i, e in enumerate(ends)], "o", color=colour, ms=3)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        for c in cols:
            region = c["region"]
            for i in range(1, len(region)):
                if region[i] != region[i - 1]:
                    axes[0].axvline(i + 1, ymin=0.92, ymax=1.0, color=colour, lw=1.2)
    axes[0].legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("episode")
    axes[-1].set_ylim(-0.05, 1.05)
    fig.suptitle(
        (title + "\n" if title else "")
        + f"rolling mean over {window} episodes, mean over seeds, shaded: min-max\n"
        "dashed: after a seed stopped (dots: run ends); ticks: curriculum stage changes",
        fontsize=9,
    )
    fig.tight_layout()
    return _save(fig, path)


def _save(fig: Any, path: str | Path) -> Path:
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=120, metadata={"Software": None} if path.suffix == ".png" else None)
    finally:
        plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------- one call
def write_report(
    result: EvalResult,
    out_dir: str | Path,
    *,
    plot_cases: Sequence[int] | None = None,
    plots: bool = True,
) -> dict[str, Path]:
    """Everything ``eval/evaluate.py`` writes: ``episodes.csv``, ``summary.md``, ``summary.json`` and
    (with ``plots``) ``paths.png`` (``plot_cases``, default the first six) and ``sources.png``."""
    out = Path(out_dir)
    files = {"episodes": write_episodes_csv(result, out / "episodes.csv")}
    files["summary_md"], files["summary_json"] = write_summary(result, out)
    if plots:
        if result.config.keep_paths:
            files["paths"] = plot_paths(result, plot_cases, out / "paths.png")
        files["sources"] = plot_sources(result.testset, out / "sources.png", result)
    return files
