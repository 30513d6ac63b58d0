"""Reports: summary and ablation tables (with the paper's numbers), plots, training CSVs, compare.py."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from saccl.evaluation.protocol import ALL, EvalConfig, GroupMetrics, evaluate, load_policy
from saccl.evaluation.reports import (
    PAPER_RESULTS,
    ablation_markdown,
    budget_note,
    plot_paths,
    plot_sources,
    plot_training_curves,
    read_training_csv,
    summary_markdown,
)
from saccl.task.testset import GroupSpec, generate_testset, save_testset

ROOT = Path(__file__).resolve().parents[1]


def metrics(group=ALL, success=0.5, err=1.234, steps_success=40.0):
    return GroupMetrics(group, 10, 10, success, err, 0.4, 80.0, steps_success, 55.5, 1.25, 3.0)


@pytest.fixture(scope="module")
def result():
    ts = generate_testset(
        "tiny",
        [
            GroupSpec("mu_lo", 2, "unknown", {"max_steps": 25}),
            GroupSpec("mu_hi", 1, "unknown", {"max_steps": 25}),
        ],
        2,
    )
    return evaluate(load_policy("gradient"), ts, EvalConfig(progress=False))


def test_summary_markdown_has_a_row_per_group(result):
    md = summary_markdown(result, "title")
    lines = [line for line in md.splitlines() if line.startswith("| gradient")]
    assert [line.split("|")[3].strip() for line in lines] == ["all", "mu_lo", "mu_hi"]
    assert md.startswith("## title")


def test_paper_numbers_are_the_published_ones():
    _, free = PAPER_RESULTS["free"]
    assert [free[v][ALL].success_rate for v in ("sac", "sac_cl", "sac_lstm")] == [0.38, 0.63, 0.98]
    table, fixed = PAPER_RESULTS["fixed"]
    assert table == "Table 5"
    assert (fixed["sac_cl"][ALL].success_rate, fixed["sac_cl"][ALL].mean_error_m) == (0.72, 2.73)
    assert (fixed["sac_lstm"][ALL].success_rate, fixed["sac_lstm"][ALL].mean_error_m) == (0.83, 2.18)
    assert (fixed["saccl"][ALL].success_rate, fixed["saccl"][ALL].mean_error_m) == (0.98, 0.38)
    _, unknown = PAPER_RESULTS["unknown"]
    s = unknown["saccl"]
    assert (
        s[ALL].success_rate,
        s[ALL].mean_error_m,
        s["mu_0.1cm"].success_rate,
        s["mu_0.2cm"].success_rate,
    ) == (0.93, 0.69, 0.9667, 0.90)


def test_ablation_table_puts_ours_beside_the_paper():
    note = budget_note({"sac_cl": 200, "saccl": 200}, 8000)
    md = ablation_markdown(
        "fixed",
        {"saccl": [metrics(success=0.9, err=0.5)], "gradient": [metrics()]},
        budget_note=note,
        episodes={"saccl": "200 of 200"},
    )
    assert "Table 5" in md and "**SHORTENED budget: 200 training episodes" in md
    saccl = next(line for line in md.splitlines() if line.startswith("| SACCL"))
    cells = [c.strip() for c in saccl.split("|")[1:-1]]
    assert cells[:7] == ["SACCL", "all", "200 of 200", "98.0%", "90.0%", "0.38", "0.50"]
    sac_cl = next(line for line in md.splitlines() if line.startswith("| SAC_CL"))
    assert "72.0%" in sac_cl and "not run" in sac_cl and "2.73" in sac_cl
    assert any(line.startswith("| gradient") for line in md.splitlines())


def test_ablation_table_for_unknown_lists_the_mu_subgroups():
    md = ablation_markdown(
        "unknown",
        {"saccl": [metrics(), metrics("mu_0.1cm", 1.0), metrics("mu_0.2cm", 0.8), metrics("mu_0.1-0.2cm")]},
    )
    rows = {line.split("|")[2].strip(): line for line in md.splitlines() if line.startswith("| SACCL")}
    assert set(rows) == {"all", "mu_0.1cm", "mu_0.2cm", "mu_0.1-0.2cm"}
    assert "96.7%" in rows["mu_0.1cm"] and "90.0%" in rows["mu_0.2cm"] and "0.69" in rows["all"]


def test_budget_note():
    assert budget_note({"a": 8000, "b": 8000}, 8000) == ""
    assert budget_note({"a": None}, 8000) == ""
    assert "100, 200" in budget_note({"a": 100, "b": 200, "c": 8000}, 8000)
    assert "UNEQUAL" in budget_note({"a": 300, "b": 8000}, 8000)
    assert "UNEQUAL" not in budget_note({"a": 300, "b": 300}, 8000)


def test_plots_are_written(tmp_path, result):
    for path in (
        plot_paths(result, [0, 1, 2], tmp_path / "paths.png"),
        plot_paths(result, None, tmp_path / "paths_default.png"),
        plot_sources(result.testset, tmp_path / "sources.png", result),
    ):
        assert path.is_file() and path.stat().st_size > 5000
    with pytest.raises(ValueError, match="not evaluated"):
        plot_paths(
            result.__class__(result.policy, result.testset, result.config, result.episodes[:1]),
            [2],
            tmp_path / "x.png",
        )


def _training_csv(path, columns):
    regions = ["U1"] * 5 + ["U2"] * 5 + ["all"] * 5
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for i, region in enumerate(regions, start=1):
            row = {
                "episode": i,
                "episode_reward": -5 + i,
                "reward": -5 + i,
                "final_error_m": 10 / i,
                "success": "True" if i % 3 == 0 else "False",
                "steps": 150 - i,
                "region": region,
                "stage": 0,
            }
            w.writerow([row[c] for c in columns])
    return regions


def test_training_csv_of_the_trainer_is_read_and_plotted(tmp_path):
    # The trainer's metrics/episodes.csv spells the return "episode_reward" and success as True/False.
    path = tmp_path / "episodes.csv"
    regions = _training_csv(
        path, ["episode", "episode_reward", "final_error_m", "success", "steps", "region", "stage"]
    )
    cols = read_training_csv(path)
    assert cols["reward"][0] == -4.0 and cols["success"][:3] == [0.0, 0.0, 1.0] and cols["region"] == regions
    out = plot_training_curves(path, tmp_path / "curves.png", window=3, title="t")
    assert out.stat().st_size > 5000
    ours = tmp_path / "ours.csv"
    _training_csv(ours, ["episode", "reward", "final_error_m", "success", "steps", "region"])
    assert read_training_csv(ours)["reward"][0] == -4.0


def test_training_csv_missing_column_is_named(tmp_path):
    path = tmp_path / "bad.csv"
    _training_csv(path, ["episode", "reward", "success", "region"])
    with pytest.raises(ValueError, match="final_error_m"):
        read_training_csv(path)


def test_plot_training_cli(tmp_path):
    run = tmp_path / "run"
    (run / "metrics").mkdir(parents=True)
    _training_csv(
        run / "metrics" / "episodes.csv",
        ["episode", "episode_reward", "final_error_m", "success", "steps", "region"],
    )
    subprocess.run(
        [sys.executable, str(ROOT / "eval" / "plot_training.py"), str(run), "--window", "2"],
        check=True,
        capture_output=True,
    )
    assert (run / "training_curves.png").is_file()


@pytest.mark.slow
def test_compare_trains_a_short_budget_and_labels_it(tmp_path):
    pytest.importorskip("saccl.training")
    ts = generate_testset("fixed", [GroupSpec("all", 2, "fixed", {"max_steps": 20})], 1)
    ts_path = save_testset(ts, tmp_path / "fixed_tiny.json")
    out = tmp_path / "report"
    cmd = [
        sys.executable,
        str(ROOT / "eval" / "compare.py"),
        "--scenario",
        "fixed",
        "--variants",
        "saccl",
        "--episodes",
        "1",
        "--runs-dir",
        str(tmp_path / "runs"),
        "--testset",
        str(ts_path),
        "--out",
        str(out),
        "--baselines",
        "gradient",
        "--no-progress",
        "--plot-cases",
        "0",
        "--set",
        "threads=1",
        "--set",
        "eval.n_cases=1",
        "--set",
        "log.tensorboard=false",
        "--set",
        "log.progress=false",
        "--set",
        "checkpoint.every_episodes=0",
    ]
    subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=tmp_path)
    md = (out / "ablation.md").read_text()
    assert "SHORTENED budget: 1 training episodes" in md and "Table 5" in md
    assert "| SACCL | all | 1 of 1 | 98.0% |" in md
    assert "| SAC_CL | all | — | 72.0% | not run |" in md
    rec = json.loads((out / "ablation.json").read_text())
    assert rec["methods"]["saccl"]["episodes_budget"] == 1
    for name in ("episodes.csv", "summary.md", "paths.png", "training_curves.png"):
        assert (out / "saccl" / name).is_file()
    # Again (in-process): the finished run is reused, not retrained, and evaluates to the same numbers.
    from saccl.experiments.ablation import AblationConfig, find_runs, run_ablation

    said = []
    cfg = AblationConfig(
        scenario="fixed", testset=str(ts_path), variants=("saccl",), episodes=1, runs_dir=tmp_path / "runs"
    )
    again = run_ablation(
        cfg, tmp_path / "again", eval_config=EvalConfig(progress=False), baselines=(), log=said.append
    )
    assert any("reusing" in s for s in said)
    assert again["methods"]["saccl"]["groups"] == rec["methods"]["saccl"]["groups"]

    runs = find_runs(tmp_path / "runs", "fixed", ["saccl", "sac"])
    assert list(runs) == ["saccl"] and math.isfinite(rec["methods"]["saccl"]["groups"][0]["mean_error_m"])


def test_variant_curves_average_seeds_and_mark_stage_changes(tmp_path, monkeypatch):
    from saccl.evaluation import reports

    runs = {}
    for variant in ("saccl", "sac"):
        runs[variant] = []
        for seed in range(2):
            run = tmp_path / f"{variant}_{seed}" / "metrics"
            run.mkdir(parents=True)
            _training_csv(
                run / "episodes.csv", ["episode", "episode_reward", "final_error_m", "success", "region"]
            )
            runs[variant].append(run.parent)
    seen = {"fill": 0, "ticks": []}
    real_subplots = reports._pyplot().subplots

    def spy(*a, **k):
        fig, axes = real_subplots(*a, **k)
        fill, vline = axes[0].fill_between, axes[0].axvline
        axes[0].fill_between = lambda *x, **y: (seen.__setitem__("fill", seen["fill"] + 1), fill(*x, **y))[1]
        axes[0].axvline = lambda x, **y: (seen["ticks"].append(x), vline(x, **y))[1]
        return fig, axes

    monkeypatch.setattr(reports._pyplot(), "subplots", spy)
    out = reports.plot_variant_curves(runs, tmp_path / "curves.png", window=3, title="fixed")
    assert out.stat().st_size > 10_000
    assert seen["fill"] == 2  # one seed band per variant on the reward panel
    assert sorted(set(seen["ticks"])) == [6, 11]  # U1 -> U2 at episode 6, U2 -> all at 11
