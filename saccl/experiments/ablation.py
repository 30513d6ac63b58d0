"""The ablation (``eval/compare.py``, ``eval/results.py``): train or load every variant with one budget,
evaluate each and the baselines alike on a test set, and write the paper-style table beside the paper's
numbers. The only module that both trains (``saccl.training``) and evaluates (``saccl.evaluation``).
"""

from __future__ import annotations

import datetime
import json
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from saccl.config import ConfigError, Ge, In, check_fields, to_plain, write_json
from saccl.evaluation.protocol import (
    EvalConfig,
    EvalResult,
    GroupMetrics,
    evaluate,
    load_policy,
    set_single_thread,
)
from saccl.evaluation.reports import (
    ablation_markdown,
    budget_note,
    plot_training_curves,
    write_report,
)
from saccl.task.scenario import scenario_stem
from saccl.task.testset import load_testset
from saccl.training import VARIANTS, load_run_config, make_config, train

__all__ = [
    "ABLATION_VARIANTS",
    "PAPER_EPISODES",
    "AblationConfig",
    "VariantRun",
    "find_runs",
    "run_ablation",
    "train_or_load",
]

#: The variants, in the paper's table order (ours last).
ABLATION_VARIANTS = tuple(VARIANTS)
#: The paper's training budget for the obstacle protocols (section IV: 8000 episodes), episodes.
PAPER_EPISODES = 8000
#: The paper's curriculum: 500 episodes per region U1..U4 of the 8000 (Appendix 1, section IV.1).
PAPER_EPISODES_PER_REGION = 500


@dataclass(frozen=True)
class AblationConfig:
    """``eval/compare.py``: train (or load) every variant with one budget, then evaluate them alike."""

    scenario: str = "fixed"
    """Training scenario (built-in name or file); also names the paper table to compare with."""
    testset: str = ""
    """Test set (name or file); empty = the shipped set named like the scenario."""
    variants: Annotated[tuple[str, ...], In(*ABLATION_VARIANTS)] = ABLATION_VARIANTS
    """Variants to compare."""
    episodes: Annotated[int, Ge(1)] = PAPER_EPISODES
    """Training budget per variant, episodes (identical for all)."""
    seed: int = 0
    """Training seed (identical for all)."""
    runs_dir: Path = Path("runs/compare")
    """Where the training runs live: ``<runs_dir>/<scenario>__<variant>__s<seed>__<episodes>ep``."""
    scale_curriculum: bool = True
    """With a shortened budget, shrink ``curriculum.episodes_per_region`` in proportion (500 of 8000),
    so the curriculum still ends at a quarter of the budget."""
    early_stop: bool = False
    """Keep the trainer's early stop at its target success (off: every variant trains the full budget)."""
    retrain: bool = False
    """Train even when a finished run (``policy.pt``) with this name exists."""
    train_overrides: dict[str, Any] = field(default_factory=dict)
    """Extra dotted ``TrainConfig`` overrides for every variant (e.g. ``{"threads": 1}``)."""
    runs: dict[str, Path] = field(default_factory=dict)
    """Existing run directories to use instead of training: variant -> run dir."""

    __post_init__ = check_fields

    @property
    def shortened(self) -> bool:
        return self.episodes < PAPER_EPISODES

    def run_name(self, variant: str) -> str:
        return f"{scenario_stem(self.scenario)}__{variant}__s{self.seed}__{self.episodes}ep"

    def train_config_overrides(self, variant: str) -> dict[str, Any]:
        over: dict[str, Any] = {
            "scenario": self.scenario,
            "episodes": self.episodes,
            "seed": self.seed,
            "out_dir": str(self.runs_dir),
            "run_name": self.run_name(variant),
        }
        if not self.early_stop:
            over["eval.target_success"] = None
        if self.scale_curriculum and self.shortened:
            over["curriculum.episodes_per_region"] = max(
                1, round(self.episodes * PAPER_EPISODES_PER_REGION / PAPER_EPISODES)
            )
        over.update(self.train_overrides)
        return over


@dataclass
class VariantRun:
    """One variant's run directory and what it was trained with."""

    variant: str
    run_dir: Path
    trained_now: bool
    episodes_budget: int | None
    episodes_done: int | None
    stop_reason: str | None


def train_or_load(cfg: AblationConfig, variant: str, *, log: Callable[[str], None] = print) -> VariantRun:
    """The variant's finished run: the one given in ``cfg.runs``, an existing one of the same name, or a
    fresh training (``saccl.training.train``)."""
    if variant in cfg.runs:
        run_dir, trained = Path(cfg.runs[variant]), False
    else:
        run_dir = cfg.runs_dir / cfg.run_name(variant)
        trained = cfg.retrain or not (run_dir / "policy.pt").is_file()
        if trained:
            if run_dir.exists():
                shutil.rmtree(run_dir)  # an unfinished or stale run of this exact name and budget
            train_cfg = make_config(None, cfg.train_config_overrides(variant), variant=variant)
            log(
                f"[compare] training {variant}: {train_cfg.episodes} episodes, seed {train_cfg.seed} -> {run_dir}"
            )
            summary = train(train_cfg)
            run_dir = Path(summary["run_dir"])
        else:
            log(f"[compare] reusing {run_dir}")
    if not (run_dir / "policy.pt").is_file():
        raise ConfigError(f"{run_dir}: no policy.pt (training unfinished?)")
    train_cfg = load_run_config(run_dir)
    if train_cfg.variant != variant:
        raise ConfigError(f"{run_dir} is a {train_cfg.variant!r} run, not {variant!r}")
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    return VariantRun(
        variant=variant,
        run_dir=run_dir,
        trained_now=trained,
        episodes_budget=train_cfg.episodes,
        episodes_done=summary.get("episodes"),
        stop_reason=summary.get("stop_reason"),
    )


def find_runs(root: str | Path, scenario: str, variants: Sequence[str]) -> dict[str, Path]:
    """Finished training runs (``policy.pt`` + ``config.yaml``) under ``root`` (up to three levels deep)
    for ``scenario``: variant -> the run with the largest budget (newest ``policy.pt`` on ties)."""
    root = Path(root)
    found: dict[str, tuple[int, float, Path]] = {}
    if not root.is_dir():
        return {}
    for pattern in ("policy.pt", "*/policy.pt", "*/*/policy.pt"):
        for policy in root.glob(pattern):
            run = policy.parent
            try:
                cfg = load_run_config(run)
            except ConfigError:
                continue
            if cfg.scenario != scenario or cfg.variant not in variants:
                continue
            key = (cfg.episodes, policy.stat().st_mtime, run)
            if cfg.variant not in found or key[:2] > found[cfg.variant][:2]:
                found[cfg.variant] = key
    return {v: found[v][2] for v in variants if v in found}


def run_ablation(
    cfg: AblationConfig,
    out_dir: str | Path,
    *,
    eval_config: EvalConfig | None = None,
    baselines: Sequence[str] = ("gradient", "random"),
    train_missing: bool = True,
    plot_cases: Sequence[int] | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train or load every variant of ``cfg``, evaluate each (and the baselines) on the test set, and write
    ``OUT/ablation.md``, ``OUT/ablation.json`` and per method ``OUT/<method>/`` (``episodes.csv``,
    ``summary.md``, ``paths.png``; ``training_curves.png`` for trained variants).

    With ``train_missing=False`` a variant without a finished run is reported as "not run".
    Returns the ``ablation.json`` content.
    """
    out = Path(out_dir)
    eval_config = eval_config or EvalConfig()
    testset = load_testset(cfg.testset or scenario_stem(cfg.scenario))
    protocol = testset.name
    measured: dict[str, list[GroupMetrics] | None] = {}
    episodes_text: dict[str, str] = {}
    budgets: dict[str, int | None] = {}
    record: dict[str, Any] = {
        "scenario": cfg.scenario,
        "testset": protocol,
        "date": datetime.date.today().isoformat(),
        "methods": {},
    }
    results: list[EvalResult] = []
    for variant in cfg.variants:
        if not train_missing and variant not in cfg.runs:
            measured[variant] = None
            log(f"[compare] {variant}: no finished run found; not run")
            continue
        run = train_or_load(cfg, variant, log=log)
        loaded = load_policy(run.run_dir)
        set_single_thread()
        res = evaluate(loaded, testset, eval_config)
        results.append(res)
        write_report(res, out / variant, plot_cases=plot_cases)
        curves = run.run_dir / "metrics" / "episodes.csv"
        if curves.is_file():
            plot_training_curves(
                curves, out / variant / "training_curves.png", title=f"{variant} on {cfg.scenario}"
            )
        measured[variant] = res.summary()
        budgets[variant] = run.episodes_budget
        episodes_text[variant] = (
            f"{run.episodes_done if run.episodes_done is not None else '?'} of {run.episodes_budget}"
        )
        record["methods"][variant] = {
            "run_dir": str(run.run_dir),
            "trained_now": run.trained_now,
            "episodes_budget": run.episodes_budget,
            "episodes_done": run.episodes_done,
            "stop_reason": run.stop_reason,
            "groups": [m.row() for m in measured[variant]],
        }
    for name in baselines:
        res = evaluate(load_policy(name, arena_m=testset[0].case.arena), testset, eval_config)
        results.append(res)
        write_report(res, out / name, plot_cases=plot_cases)
        measured[name] = res.summary()
        episodes_text[name] = "no training"
        record["methods"][name] = {"baseline": True, "groups": [m.row() for m in measured[name]]}
    note = budget_note(budgets, PAPER_EPISODES)
    md = ablation_markdown(protocol, measured, budget_note=note, episodes=episodes_text)
    record["budget_note"] = note
    record["markdown"] = md
    record["eval_episodes_per_s"] = {r.policy: r.episodes_per_s for r in results}
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablation.md").write_text(md, encoding="utf-8")
    record = to_plain(record)  # as in the file: NaN (e.g. no successes) becomes None
    write_json(record, out / "ablation.json")
    return record
