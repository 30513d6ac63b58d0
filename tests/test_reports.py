"""Reports: summary and grid tables (with the paper's numbers and orderings), plots, training CSVs, and
eval/results.py end to end (train a tiny grid, score it, write the page)."""

import csv
import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from saccl.evaluation.protocol import ALL, EvalConfig, GroupMetrics, evaluate, load_policy
from saccl.evaluation.reports import (
    PAPER_RESULTS,
    against_baseline,
    case_noise,
    grid_markdown,
    paper_orderings,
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


def row(success, err=1.0):
    return {
        "success_rate": success,
        "mean_error_m": err,
        "median_error_m": err / 2,
        "mean_steps": 40.0,
        "mean_path_length_m": 30.0,
        "mean_estimate_error_m": 0.2,
        "estimate_coverage": 0.95,
    }


def test_grid_table_puts_the_mean_and_spread_over_seeds_beside_the_paper():
    md = grid_markdown(
        "fixed",
        {"saccl": [{ALL: row(0.9, 0.5)}, {ALL: row(1.0, 0.3)}], "gradient": [{ALL: row(1.0)}]},
        trained={"saccl": "800 of 3000 ep, 12 min"},
    )
    assert "Table 5" in md
    saccl = next(line for line in md.splitlines() if line.startswith("| SACCL"))
    cells = [c.strip() for c in saccl.split("|")[1:-1]]
    assert cells[:8] == [
        "SACCL",
        "all",
        "2",
        "800 of 3000 ep, 12 min",
        "98.0%",
        "95.0% (90.0%–100.0%)",
        "0.38",
        "0.40 (0.30–0.50)",
    ]
    sac_cl = next(line for line in md.splitlines() if line.startswith("| SAC_CL"))
    assert "72.0%" in sac_cl and "not run" in sac_cl and "2.73" in sac_cl
    assert any(line.startswith("| gradient") for line in md.splitlines())


def test_grid_table_for_unknown_lists_the_mu_subgroups():
    groups = {ALL: row(0.9), "mu_0.1cm": row(1.0), "mu_0.2cm": row(0.8)}
    md = grid_markdown("unknown", {"saccl": [groups]})
    rows = {line.split("|")[2].strip(): line for line in md.splitlines() if line.startswith("| SACCL")}
    assert set(rows) == {"all", "mu_0.1cm", "mu_0.2cm"}
    assert "96.7%" in rows["mu_0.1cm"] and "90.0%" in rows["mu_0.2cm"] and "0.69" in rows["all"]


def test_paper_orderings_are_tested_against_the_seeds():
    got = dict(
        paper_orderings(
            "fixed",
            {"sac_cl": {ALL: [0.5, 0.6]}, "sac_lstm": {ALL: [0.7, 0.72]}, "saccl": {ALL: [0.65, 0.9]}},
        )
    )
    assert got["SAC_CL < SAC_LSTM (Table 5)"].startswith("holds, on every seed")
    assert got["SAC_LSTM < SACCL (Table 5)"].startswith("holds, within the seed spread")
    free = dict(paper_orderings("free", {"sac": {ALL: [0.9, 0.85]}, "sac_cl": {ALL: [0.4, 0.5]}}))
    assert free["SAC < SAC_CL (Table 8)"].startswith("does not hold, on every seed")
    single = dict(paper_orderings("fixed", {"sac_lstm": {ALL: [0.15]}, "saccl": {ALL: [0.55]}}))
    assert single["SAC_LSTM < SACCL (Table 5)"].startswith("holds, a single run on both sides")
    lopsided = dict(paper_orderings("fixed", {"sac_lstm": {ALL: [0.15]}, "saccl": {ALL: [0.5, 0.6]}}))
    assert lopsided["SAC_LSTM < SACCL (Table 5)"].startswith("holds, a single run on one side")
    assert free["SAC_CL < SAC_LSTM (Table 8)"].startswith("not tested")
    unknown = dict(paper_orderings("unknown", {"saccl": {"mu_0.2cm": [0.95], "mu_0.1cm": [0.9]}}))
    assert unknown["SACCL [mu_0.2cm] < SACCL [mu_0.1cm] (Table 6)"].startswith("does not hold")


def test_orderings_say_whether_a_gap_is_beyond_the_test_sets_cases():
    rates = {"saccl": {"mu_0.2cm": [0.5, 0.52, 0.51], "mu_0.1cm": [0.43, 0.44, 0.45]}}
    small = dict(paper_orderings("unknown", rates, {"saccl": {"mu_0.2cm": 50, "mu_0.1cm": 30}}))
    verdict = small["SACCL [mu_0.2cm] < SACCL [mu_0.1cm] (Table 6)"]
    assert verdict.startswith("does not hold, on every seed; within the test set's case noise")
    assert "difference -7 points" in verdict and "over 50 and 30 cases" in verdict
    big = dict(paper_orderings("unknown", rates, {"saccl": {"mu_0.2cm": 5000, "mu_0.1cm": 3000}}))
    assert "; beyond the test set's case noise" in big["SACCL [mu_0.2cm] < SACCL [mu_0.1cm] (Table 6)"]
    fixed = {"sac_lstm": {ALL: [0.15]}, "saccl": {ALL: [0.55, 0.6, 0.63]}}
    clear = dict(paper_orderings("fixed", fixed, {"sac_lstm": {ALL: 100}, "saccl": {ALL: 100}}))
    assert "beyond the test set's case noise" in clear["SAC_LSTM < SACCL (Table 5)"]
    # More cases narrow the interval; a perfect rate still leaves it some width (no zero-width certainty).
    lo, hi = case_noise(0.5, 30, 0.44, 50)
    lo2, hi2 = case_noise(0.5, 300, 0.44, 500)
    assert lo < lo2 < -0.06 < hi2 < hi and hi - lo > 0.3
    lo, hi = case_noise(1.0, 100, 1.0, 100)
    assert lo < 0 < hi and hi - lo > 0.02


def test_trained_methods_are_judged_against_the_random_baseline():
    rates = {"random": {ALL: [0.12]}, "sac": {ALL: [0.09, 0.11]}, "saccl": {ALL: [0.55, 0.6, 0.63]}}
    cases = {m: {ALL: 100} for m in rates}
    got = dict(against_baseline(["sac", "saccl", "sac_cl"], rates, cases))
    assert list(got) == ["SAC", "SACCL"]  # a method with no finished run is left out
    assert got["SAC"].startswith("10% against 12%, not distinguishable from it (within")
    assert "difference -2 points" in got["SAC"] and "over 100 and 100 cases" in got["SAC"]
    assert got["SACCL"].startswith("59.3% against 12%, above it (beyond")
    worse = dict(against_baseline(["sac"], {"random": {ALL: [0.9]}, "sac": {ALL: [0.1]}}, cases))
    assert worse["SAC"].startswith("10% against 90%, below it (beyond")
    assert against_baseline(["sac"], {"sac": {ALL: [0.1]}}, cases) == []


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
def test_results_trains_a_tiny_grid_resumably_and_writes_the_page(tmp_path, monkeypatch):
    """The one command: train the grid (here 2 variants x 1 seed, 2 episodes), score each run on the test
    set (cached in the run), and write the page with the table, the orderings and the figures."""
    from saccl.experiments import ablation, sweep

    ts_path = save_testset(
        generate_testset("fixed", [GroupSpec("all", 2, "fixed", {"max_steps": 15})], 1),
        tmp_path / "fixed.json",
    )
    tiny = {
        "agent.hidden_sizes": [8],
        "sac.batch_size": 8,
        "sac.random_steps": 8,
        "sac.learning_starts": 8,
        "eval.n_cases": 1,
        "log.tensorboard": False,
        "log.progress": False,
        "replay.capacity": 2000,
    }
    monkeypatch.chdir(tmp_path)  # a relative runs dir: the trainers run elsewhere but write here
    cfg = sweep.SweepConfig(
        scenarios=("fixed",),
        seeds={"saccl": 1, "sac": 1},
        episodes=2,
        runs_dir=Path("runs"),
        overrides=tiny,
    )
    states = sweep.run_sweep(cfg, log=lambda _m: None)
    assert states == {"fixed__saccl__0": "done", "fixed__sac__0": "done"}
    assert sweep.run_sweep(cfg, log=lambda _m: None) == states  # nothing left to train
    grids = ablation.collect(
        cfg, baselines=("gradient",), testsets={"fixed": str(ts_path)}, log=lambda _m: None
    )
    cache = tmp_path / "runs" / "fixed__saccl__0" / "test" / "fixed.json"
    assert cache.is_file()
    pooled = json.loads(cache.read_text())["groups"]  # scored in a pool of cfg.parallel processes
    cache.unlink()
    assert ablation.score_run(tmp_path / "runs" / "fixed__saccl__0", str(ts_path)) == pooled  # here: the same
    calls = []
    monkeypatch.setattr(ablation, "evaluate", lambda *a, **k: calls.append(a))
    ablation.score_run(tmp_path / "runs" / "fixed__saccl__0", str(ts_path))
    assert not calls  # the cached score is reused while the policy and the test set are unchanged
    baseline = ablation.score_baseline("gradient", str(ts_path), tmp_path / "runs" / "baselines")
    assert not calls and baseline == grids[0].scores["gradient"][0]  # so is a baseline's
    monkeypatch.setattr(ablation, "code_sha", lambda: "other code")

    def rescored(*a, **k):
        raise LookupError("scored again")

    monkeypatch.setattr(ablation, "evaluate", rescored)
    with pytest.raises(LookupError, match="scored again"):  # ... until saccl's code changes
        ablation.score_baseline("gradient", str(ts_path), tmp_path / "runs" / "baselines")
    monkeypatch.undo()
    monkeypatch.chdir(tmp_path)  # undo() restored the working directory too
    figs = {g.scenario: ablation.figures(g, tmp_path / "img") for g in grids}
    assert [f.name for f in figs["fixed"]] == ["results_fixed_curves.png", "results_fixed_paths_saccl.png"]
    page = ablation.results_page(grids, figs, command="python eval/results.py", cfg=cfg, page_dir=tmp_path)
    assert re.search(r"\| SACCL \| all \| 1 \| 2 of 2 ep, \d+ env steps, \d+ min \|", page)
    assert "| SAC | all | 1 |" in page
    assert "not tested" in page and "![results_fixed_curves](img/results_fixed_curves.png)" in page
    # The paper's stated setup stands beside the values the runs were trained with (their config.yaml).
    assert "fixed__saccl__0/config.yaml" in page
    assert "| training budget | 8000 episodes" in page and "`episodes` 2;" in page
    assert "`agent.hidden_sizes` [8];" in page
    assert "**2 of 2 jobs have finished**" in page and "left need" not in page
    assert "Trained at commit `" in page  # each run's summary.json code_commit
    from saccl.provenance import machine_description

    assert f"Scored on: {machine_description()} (" in page  # read from the caches: one machine here
    # A grid with a job left estimates what it costs from the finished jobs' wall clock.
    bigger = dataclasses.replace(cfg, seeds={"saccl": 1, "sac": 1, "sac_cl": 1})
    page = ablation.results_page(grids, figs, command="python eval/results.py", cfg=bigger, page_dir=tmp_path)
    assert "**2 of 3 jobs have finished**" in page and "The 1 left need about 0 core-hours more" in page
    # A follow-up grid: its own folder and recipe, the final policy and the snapshot of episode 1 scored,
    # each row against the ablation grid's row of its variant.
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text("agent:\n  hidden_sizes: [8]\n")
    follow = dataclasses.replace(
        cfg,
        seeds={"saccl": 1},
        runs_dir=Path("runs_follow"),
        recipe=recipe,
        overrides={**tiny, "eval.every_episodes": 1, "eval.min_train_success": 0.0},
        snapshot_episodes=(1,),
    )
    assert sweep.run_sweep(follow, log=lambda _m: None) == {"fixed__saccl__0": "done"}
    follow_grids = ablation.collect(
        follow, baselines=(), testsets={"fixed": str(ts_path)}, log=lambda _m: None
    )
    assert set(follow_grids[0].scores) == {"saccl", "saccl@1"}
    run = tmp_path / "runs_follow" / "fixed__saccl__0"
    cached = json.loads((run / "test" / "ep000001" / "fixed.json").read_text())
    assert cached["key"]["policy"] == ablation._sha(run / "snapshots" / "policy_ep000001.pt")  # not policy.pt
    tiny_figs = {"tiny": ablation.follow_up_figures("tiny", follow_grids[0], tmp_path / "img")}
    page = ablation.results_page(
        grids,
        figs,
        command="x",
        cfg=cfg,
        page_dir=tmp_path,
        follow_ups=[("tiny", follow, follow_grids)],
        follow_up_figs=tiny_figs,
    )
    section = page[page.index("## Follow-up grid `tiny`: a grid of its own") :]
    assert "The follow-up grids below each change part of it: `tiny`, a grid of its own." in page
    assert "**1 of 1 jobs have finished**" in section and f"recipe `{recipe}`" in section
    assert "### `tiny`: fixed (paper: Table 5)" in section
    assert re.search(r"\| SACCL at 1 ep \| all \| 1 \| 1 ep, \d+ env steps \|", section)
    assert "| SAC |" not in section
    assert "- SACCL at 1 ep: " in section and "for the ablation grid's SACCL (1 run, commit `" in section
    assert "the paper: 98%" in section
    assert "![results_tiny_fixed_curves](img/results_tiny_fixed_curves.png)" in section
    answer = page[page.index("## Why the paper's numbers are or are not reached here") :]
    assert (
        "- SACCL on `fixed` (the paper: 98%; the ablation grid: 0%): `tiny` SACCL, 0% (1 run): does not "
        in answer
    )
    assert ablation.UNTESTED in answer
    assert "- SAC_LSTM on" not in answer  # the tiny grid has no run of it


def test_a_follow_up_rate_is_judged_against_the_grids_and_the_papers():
    from saccl.experiments.ablation import _verdict

    assert _verdict(0.97, 100, 0.60, 100, 0.98).startswith("reaches the paper's rate")
    assert _verdict(0.85, 100, 0.60, 100, 0.98).startswith("closes 66% of the gap")
    assert _verdict(0.30, 100, 0.60, 100, 0.98).startswith("falls further")
    assert _verdict(0.64, 100, 0.60, 100, 0.98).startswith("does not move")


def test_the_answer_says_when_a_follow_ups_seeds_disagree():
    from saccl.experiments.ablation import _seeds_note

    # the lstm grid's free runs: 42% and 23% against the grid's 18%; only the first is beyond the noise alone
    assert _seeds_note([0.42, 0.23], 100, 0.18, 100) == (
        "; but its seeds disagree (23-42%; alone, against the case noise of the grid's rate: 1 above, 1 within)"
    )
    assert _seeds_note([0.56, 0.46, 0.53], 100, 0.60, 100).endswith("2 within, 1 below)")
    assert _seeds_note([0.85, 0.89], 100, 0.60, 100) == ""  # both beyond
    assert _seeds_note([0.24, 0.18], 100, 0.155, 100) == ""  # neither
    assert _seeds_note([0.42], 100, 0.18, 100) == ""  # one run: nothing to disagree


def test_a_page_scored_on_several_machines_counts_each():
    from saccl.experiments.ablation import machines_line

    assert machines_line({"box A": 31}) == "box A"
    assert machines_line({"box A": 31, "box B": 1}) == "box A (31 scores); box B (1 score)"


def test_the_jobs_left_are_costed_by_their_variants_wall_clock():
    """A job left counts at its variant's mean; a variant with no finished run at the mean of the runs that
    used their whole budget (not the cheap early stops), or at the cap when none did."""
    from saccl.experiments.ablation import hours_left
    from saccl.experiments.sweep import Job

    finished = [Job("free", "saccl_belief", 0), Job("free", "saccl_belief", 1), Job("fixed", "saccl", 0)]
    summaries = [
        {"wall_clock_s": 600.0, "stop_reason": "target_success"},
        {"wall_clock_s": 1800.0, "stop_reason": "target_success"},
        {"wall_clock_s": 5400.0, "stop_reason": "budget"},
    ]
    todo = [Job("fixed", "saccl_belief", 1), Job("fixed", "saccl", 1), Job("fixed", "sac_lstm", 0)]
    assert hours_left(todo, finished, summaries, 7200.0) == pytest.approx((1200 + 5400 + 5400) / 3600)
    capped = [*finished, Job("fixed", "sac_lstm", 1)]
    with_cap = [*summaries, {"wall_clock_s": 7300.0, "stop_reason": "wall_clock"}]  # a cap counts, in full
    assert hours_left([Job("fixed", "sac", 0)], capped, with_cap, 7200.0) == pytest.approx(6350 / 3600)
    assert hours_left([Job("fixed", "sac", 0)], finished[:2], summaries[:2], 7200.0) == pytest.approx(2.0)


def test_setup_table_without_runs_shows_the_planned_config():
    """Before any run has finished, the setup table reads the config the sweep would train with; every
    key of ``PAPER_SETUP`` exists in a TrainConfig (a renamed option fails here, not on the page)."""
    from saccl.evaluation.reports import PAPER_SETUP
    from saccl.experiments import ablation, sweep

    cfg = sweep.SweepConfig(episodes=1234, max_wall_clock_s=60.0, overrides={"sac.batch_size": 64})
    lines = ablation.setup_markdown(cfg, [])
    rows = [ln for ln in lines if ln.startswith("| ") and not ln.startswith("| setting")]
    assert len(rows) == len(PAPER_SETUP)
    text = "\n".join(lines)
    assert "the sweep's planned config" in text
    assert "`episodes` 1234;" in text and "`max_wall_clock_s` 60.0" in text and "`sac.batch_size` 64;" in text


def test_variant_curves_do_not_average_a_stopped_seed_away(tmp_path, monkeypatch):
    """One seed stopped at episode 9 (an early stop), the other ran 15: the solid mean and the band end at
    episode 9; the rest, over one seed only, is dashed, and a dot marks each run's end."""
    from saccl.evaluation import reports

    cols = ["episode", "episode_reward", "final_error_m", "success", "region"]
    dirs = []
    for seed, keep in ((0, 9), (1, 15)):
        run = tmp_path / f"saccl_{seed}" / "metrics"
        run.mkdir(parents=True)
        _training_csv(run / "episodes.csv", cols)
        lines = (run / "episodes.csv").read_text().splitlines()[: keep + 1]
        (run / "episodes.csv").write_text("\n".join(lines) + "\n")
        dirs.append(run.parent)
    calls = []
    real_subplots = reports._pyplot().subplots

    def spy(*a, **k):
        fig, axes = real_subplots(*a, **k)
        plot, fill = axes[0].plot, axes[0].fill_between
        axes[0].plot = lambda *x, **y: (
            calls.append(("plot", list(x[0]), x[2] if len(x) > 2 else y.get("ls"))),
            plot(*x, **y),
        )[1]
        axes[0].fill_between = lambda *x, **y: (calls.append(("fill", list(x[0]), None)), fill(*x, **y))[1]
        return fig, axes

    monkeypatch.setattr(reports._pyplot(), "subplots", spy)
    reports.plot_variant_curves({"saccl": dirs}, tmp_path / "c.png", window=3)
    solid, dashed, band, dots = calls[0], calls[1], calls[2], calls[3]
    assert solid[0] == "plot" and solid[1][-1] == 9.0 and solid[2] is None
    assert dashed[2] == "--" and dashed[1][0] == 9.0 and dashed[1][-1] == 15.0
    assert band[0] == "fill" and band[1][-1] == 9.0
    assert dots[1] == [9, 15] and dots[2] == "o"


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


def test_results_command_runs_the_grid_on_ray_when_asked(tmp_path, monkeypatch, capsys):
    """`eval/results.py --train --engine ray` hands the grid to the Ray engine (with its address and CPUs
    per job), and writes no page while the grid is unfinished."""
    import importlib.util

    from saccl.experiments import sweep

    spec = importlib.util.spec_from_file_location(
        "results_cli", Path(__file__).parents[1] / "eval" / "results.py"
    )
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    seen = {}

    def fake_run_sweep(cfg, address=None, **_):
        seen.update(engine=cfg.engine, num_cpus=cfg.num_cpus, address=address)
        return {"fixed__saccl__0": "partial"}

    monkeypatch.setattr(sweep, "run_sweep", fake_run_sweep)
    out = tmp_path / "results.md"
    argv = ["--train", "--engine", "ray", "--address", "auto", "--num-cpus", "2", "--scenarios", "fixed"]
    assert cli.main([*argv, "--runs-dir", str(tmp_path / "runs"), "--out", str(out)]) == 1
    assert seen == {"engine": "ray", "num_cpus": 2, "address": "auto"}
    assert not out.exists() and "the page was not written" in capsys.readouterr().err


def test_scoring_imports_nothing_the_score_cache_key_leaves_out():
    """``code_sha`` skips saccl's training and review modules, so what computes a cached score (``evaluate``
    of ``load_policy``) must not use them: in a fresh interpreter, scoring a trained policy and a baseline
    imports neither (the sweep, which orchestrates, does import training)."""
    script = (
        "import sys\n"
        "from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy\n"
        "from saccl.task.testset import load_testset\n"
        "ts = load_testset('fixed').subset([0])\n"
        "for name in ('saccl-fixed', 'gradient'):\n"
        "    evaluate(load_policy(name), ts, EvalConfig(progress=False))\n"
        "print(' '.join(m for m in sys.modules if m.startswith(('saccl.training', 'saccl.review'))))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == ""
    from saccl.experiments.ablation import NOT_SCORING

    assert {"training", "review"} <= set(NOT_SCORING)


def test_the_answer_says_which_published_rates_no_follow_up_trains():
    from saccl.experiments.ablation import GridScores, answer_markdown
    from saccl.experiments.sweep import SweepConfig

    row = {"all": {"success_rate": 0.1, "n_episodes": 100}}
    main = [GridScores("fixed", "fixed", scores={"sac_cl": [row], "saccl": [row]})]
    follow = SweepConfig(scenarios=("fixed",), seeds={"saccl": 1})
    lines = answer_markdown(main, [("paper", follow, [GridScores("fixed", "fixed")])])
    assert (
        "- SAC_CL on `fixed` (the paper: 72%; the ablation grid: 10%): no follow-up grid trains it." in lines
    )
    assert (
        "- SACCL on `fixed` (the paper: 98%; the ablation grid: 10%): no follow-up grid has a finished run of it yet."
        in lines
    )


def test_the_score_cache_key_follows_the_code_not_its_docstrings_or_comments(tmp_path):
    """Editing a docstring or a comment keeps every cached score; editing a computation re-scores."""
    from saccl.experiments.ablation import code_text

    base = tmp_path / "m.py"
    base.write_text('"""Module."""\n\n\ndef f(x):\n    """Doc."""\n    return x + 1  # one\n')
    docs = tmp_path / "d.py"
    docs.write_text('"""Another text."""\n\n\ndef f(x):\n    """Other doc."""\n\n    return x + 1  # two\n')
    field = tmp_path / "c.py"  # a function whose whole body was its docstring stays a function
    field.write_text('class C:\n    a: int = 1\n    """The field a."""\n\n\ndef g():\n    """Only this."""\n')
    bare = tmp_path / "e.py"
    bare.write_text("class C:\n    a: int = 1\n\n\ndef g():\n    pass\n")
    code = tmp_path / "k.py"
    code.write_text('"""Module."""\n\n\ndef f(x):\n    """Doc."""\n    return x + 2  # one\n')
    assert code_text(base) == code_text(docs)
    assert code_text(field) == code_text(bare)
    assert code_text(base) != code_text(code)
    yaml = tmp_path / "s.yaml"
    yaml.write_text("a: 1  # a comment counts in data files\n")
    assert code_text(yaml) == yaml.read_bytes()
