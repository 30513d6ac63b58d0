"""Trained policies that ship with saccl, each with a card.

``assets/policies/<name>.pt`` is a run's ``policy.pt`` (the actor's weights and its config, read with
``torch.load(weights_only=True)``, checked against ``<name>.pt.sha256``); ``<name>.json`` is its card: where
it came from (run, variant, scenario, seed, budget, stop, commit), when and on what machine it was trained
and shipped, and its scores on the shipped test sets. ``load_policy("saccl-fixed")`` (and so
``python eval/evaluate.py saccl-fixed fixed``) finds it by name; ``tests/test_shipped.py`` fails when a
shipped policy no longer loads or no longer scores what its card says.

    python eval/ship_policy.py results/ablation/fixed__saccl_belief__{0,1,2} saccl-fixed

    python eval/ship_policy.py results/several/several_gate_s{0,1,2}/snapshots/policy_ep*.pt saccl-several \
        --testsets multi_free,multi_fixed,multi_unknown,free,fixed,unknown

Given several candidates, ``ship`` takes the one with the best validation (success, then the lower mean
error): a run's final validation, or a snapshot's (``RUN/snapshots/policy_ep<N>.pt``, validated at episode N
on the run's own validation set, ``RUN/metrics/eval.csv``). The test sets only score the policy, they do not
choose it. The card names the candidates. A test set of several sources is scored as ``eval/evaluate.py``
scores it (``saccl.evaluation.multisource``): all cases, then each number of sources.
"""

from __future__ import annotations

import csv
import datetime
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from saccl import paths
from saccl.config import ConfigError, load_file, write_json
from saccl.paths import shipped_names, shipped_policy
from saccl.provenance import commit_date
from saccl.safeio import safe_name

__all__ = [
    "CARD_FORMAT",
    "best_run",
    "card_path",
    "make_card",
    "read_card",
    "ship",
    "shipped_names",
    "shipped_policy",
    "validation_of",
]

CARD_FORMAT = "saccl-policy-card-v1"
_CARD_KEYS = ("format", "name", "policy_file", "sha256", "trained", "scores", "shipped")


def card_path(name: str, folder: Path | None = None) -> Path:
    return (folder or paths.policies_dir()) / f"{name}.json"


def read_card(name: str, folder: Path | None = None) -> dict[str, Any]:
    """The card of ``name``, checked for its keys.

    Raises:
        ConfigError: no card, not JSON, another format, or a key missing.
    """
    path = card_path(name, folder)
    card = load_file(path, max_bytes=1 << 20)
    if card.get("format") != CARD_FORMAT:
        raise ConfigError(f"not a {CARD_FORMAT} file (format {card.get('format')!r})", source=str(path))
    missing = [k for k in _CARD_KEYS if k not in card]
    if missing:
        raise ConfigError(f"card lacks {', '.join(missing)}", source=str(path))
    return card


def make_card(
    name: str,
    policy_file: Path,
    run_dir: Path | None,
    testsets: Sequence[str],
    *,
    trained_commit: str | None = None,
) -> dict[str, Any]:
    """Evaluate ``policy_file`` on each of ``testsets`` (the standard protocol, one episode per case) and
    describe it: the run's config, budget, seed and stop (from ``run_dir/summary.json``), which snapshot and
    its validation, the commits, the date and the machine."""
    from saccl.evaluation.multisource import evaluate_multi
    from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy, set_single_thread
    from saccl.provenance import machine_description, source_commit
    from saccl.task.testset import load_testset

    summary: dict[str, Any] = {}
    if run_dir is not None and (run_dir / "summary.json").is_file():
        summary = load_file(run_dir / "summary.json")  # a malformed one is one line, not a traceback
    set_single_thread()
    loaded = load_policy(policy_file)
    scores = {}
    for ts_name in testsets:
        testset = load_testset(ts_name)
        if testset.several_sources:
            _, rows, _ = evaluate_multi(loaded.policy, testset, env_config=loaded.env_config)
            groups = {r["group"]: {k: v for k, v in r.items() if k != "group"} for r in rows}
            scores[ts_name] = {**groups.pop("all"), "groups": groups}
            continue
        result = evaluate(loaded, testset, EvalConfig(progress=False, keep_paths=False))
        scores[ts_name] = {k: v for k, v in result.summary()[0].row().items() if k != "group"}
    sidecar = policy_file.with_name(policy_file.name + ".sha256")
    snapshot = _snapshot_episode(policy_file) if run_dir is not None else None
    commit = trained_commit or summary.get("code_commit") or "not recorded by the run"
    return {
        "format": CARD_FORMAT,
        "name": name,
        "policy_file": f"{name}.pt",
        "sha256": sidecar.read_text().split()[0] if sidecar.is_file() else None,
        "trained": {
            "run": str(run_dir) if run_dir is not None else None,
            "variant": summary.get("variant"),
            "scenario": summary.get("scenario"),
            "seed": summary.get("seed"),
            "budget_episodes": _budget(run_dir),
            "max_wall_clock_s": summary.get("max_wall_clock_s"),
            "episodes": summary.get("episodes"),
            "env_steps": summary.get("env_steps"),
            "wall_clock_s": summary.get("wall_clock_s"),
            "stop_reason": summary.get("stop_reason"),
            "final_validation": summary.get("final_eval"),
            "snapshot_episode": snapshot,
            # the shipped policy's own validation: a snapshot's, else the run's final one
            "validation": validation_of(policy_file) if snapshot is not None else summary.get("final_eval"),
            "commit": commit,
            "machine": summary.get("machine") or "not recorded by the run",
            "date": _finished_date(run_dir / "summary.json") if run_dir is not None else None,
            "config": loaded_config(policy_file),
        },
        "scores": scores,
        "shipped": {
            "date": datetime.date.today().isoformat(),
            "commit": source_commit(),
            "machine": machine_description(),
            "protocol": "every case once, deterministic policy, the case's own noise seed (docs/evaluation.md)",
        },
    }


def loaded_config(policy_file: Path) -> dict[str, Any]:
    """The training config saved inside a policy file (as a plain mapping)."""
    from saccl.evaluation.policy_file import POLICY_FORMAT, read_pt

    return read_pt(policy_file, POLICY_FORMAT)["config"]


def _snapshot_episode(path: Path) -> int | None:
    """N of ``RUN/snapshots/policy_ep<N>.pt``; None for any other file or folder."""
    digits = path.stem.removeprefix("policy_ep")
    ok = path.parent.name == "snapshots" and path.suffix == ".pt" and path.stem != digits and digits.isdigit()
    return int(digits) if ok else None


def _run_of(source: Path) -> Path | None:
    """The run folder of a candidate: itself, a snapshot's run, or None for a loose policy file."""
    if source.is_dir():
        return source
    return source.parent.parent if _snapshot_episode(source) is not None else None


def validation_of(source: Path) -> dict[str, Any]:
    """A candidate's validation: a finished run's final one (``summary.json``), or a snapshot's (the row of
    its run's ``metrics/eval.csv`` at the snapshot's episode). Success and mean error (m) are numbers.

    Raises:
        ConfigError: a run without a final validation, a snapshot its run never validated, or a loose file.
    """
    episode = _snapshot_episode(source)
    if source.is_dir():
        file = source / "summary.json"
        final = (load_file(file).get("final_eval") or {}) if file.is_file() else {}
        if "success_rate" not in final or "mean_error_m" not in final:
            raise ConfigError(f"{source}: not a finished run (no summary.json with a final validation)")
        return final
    if episode is None:
        raise ConfigError(
            f"{source}: neither a run folder nor a run's snapshots/policy_ep<N>.pt, so no validation"
        )
    table = source.parent.parent / "metrics" / "eval.csv"
    try:
        with table.open(newline="") as f:
            row = next((r for r in csv.DictReader(f) if r.get("episode") == str(episode)), None)
    except OSError as err:
        raise ConfigError(f"{table}: cannot read the run's validations ({err.strerror or err})") from None
    if row is None:
        raise ConfigError(f"{source}: its run never validated episode {episode} ({table})")
    try:
        out = {k: int(v) if k == "episode" else float(v) for k, v in row.items() if k and v not in ("", None)}
    except (TypeError, ValueError):
        raise ConfigError(f"{table}: episode {episode}'s validation is not numbers") from None
    if "success_rate" not in out or "mean_error_m" not in out:
        raise ConfigError(f"{table}: episode {episode}'s validation lacks its success rate or mean error")
    return out


def best_run(candidates: Sequence[Path]) -> Path:
    """The candidate (a finished run, or a validated snapshot of one) with the best validation
    (``validation_of``): the higher success, then the lower mean error (m), then the first given.

    Raises:
        ConfigError: a candidate without a validation.
    """
    ranked = []
    for i, source in enumerate(candidates):
        v = validation_of(source)
        ranked.append((-float(v["success_rate"]), float(v["mean_error_m"]), i, source))
    return min(ranked)[3]


def ship(
    source: Path | Sequence[Path],
    name: str,
    *,
    testsets: Sequence[str] = ("free", "fixed", "unknown"),
    trained_commit: str | None = None,
    folder: Path | None = None,
) -> Path:
    """Copy a run's ``policy.pt`` (or a policy file, or a run's snapshot) to ``folder/<name>.pt`` with its
    checksum, and write its card. Several candidates: the one ``best_run`` picks, and the card lists them
    all. Returns the card's path.

    Raises:
        ConfigError: a bad name, no policy file at ``source``, or one of several candidates not validated.
    """
    safe_name(name, "name")
    folder = folder or paths.policies_dir()
    candidates = [source] if isinstance(source, Path) else list(source)
    source = best_run(candidates) if len(candidates) > 1 else candidates[0]
    run_dir = _run_of(source)
    policy = source / "policy.pt" if source.is_dir() else source
    if not policy.is_file():
        raise ConfigError(f"{policy}: no policy file to ship")
    # Score first: a test set that fails to load or score leaves the shipped files as they were.
    card = make_card(name, policy, run_dir, testsets, trained_commit=trained_commit)
    if len(candidates) > 1:
        card["trained"]["chosen_from"] = [str(c) for c in candidates]
        card["trained"]["chosen_by"] = "validation: success, then the lower mean error (m)"
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}.pt"
    shutil.copyfile(policy, target)
    sidecar = policy.with_name(policy.name + ".sha256")
    if sidecar.is_file():
        shutil.copyfile(sidecar, target.with_name(target.name + ".sha256"))
    return write_json(card, card_path(name, folder), indent=1)


def _budget(run_dir: Path | None) -> int | None:
    if run_dir is None or not (run_dir / "config.yaml").is_file():
        return None
    return load_file(run_dir / "config.yaml").get("episodes")


def _finished_date(path: Path) -> str | None:
    """The day a run finished: the date of the last commit of its ``summary.json`` when git tracks it
    unchanged (a clone resets the file's time), else the file's modification date."""
    if not path.is_file():
        return None
    return commit_date(path) or datetime.date.fromtimestamp(path.stat().st_mtime).isoformat()
