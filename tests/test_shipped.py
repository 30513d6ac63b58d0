"""The trained policies that ship with saccl (assets/policies): they load without executing code, score
what their cards say on the shipped test sets, and run through eval/evaluate.py with --record and --video."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from saccl import paths
from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy
from saccl.evaluation.shipped import read_card, shipped_names
from saccl.task.testset import load_testset

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("saccl-free", "saccl-fixed", "saccl-unknown")
GENERALIST = "saccl-sites"  # one policy for the paper's and the bright, cluttered sites (issue #16)
SEVERAL = "saccl-several"  # the searcher of 0-3 sources (issue #37)
MULTI_SETS = {"multi_free", "multi_fixed", "multi_unknown"}


def test_every_scenario_has_a_shipped_policy_with_a_full_card():
    assert set(NAMES) <= set(shipped_names())
    for name in NAMES:
        card = read_card(name)
        trained = card["trained"]
        assert trained["scenario"] == name.split("-", 1)[1] and trained["variant"]
        for key in ("seed", "budget_episodes", "episodes", "commit", "date", "config", "wall_clock_s"):
            assert trained[key] is not None, (name, key)
        assert card["shipped"]["machine"] and card["shipped"]["date"]
        assert set(card["scores"]) == {"free", "fixed", "unknown"}
        assert (paths.policies_dir() / f"{name}.pt").stat().st_size < 2_000_000  # small files


def test_the_generalist_ships_with_its_scores_on_the_paper_and_the_sites_sets():
    card = read_card(GENERALIST)
    assert card["trained"]["scenario"] == "sites_mix" and card["trained"]["episodes"] == 6000
    assert set(card["scores"]) == {"free", "fixed", "unknown", "sites_obstacles", "sites_snr"}
    assert (paths.policies_dir() / f"{GENERALIST}.pt").stat().st_size < 2_000_000


def test_the_searcher_of_several_sources_ships_with_its_scores_per_number_of_sources():
    card = read_card(SEVERAL)
    trained = card["trained"]
    assert trained["scenario"] == "several" and trained["config"]["env"]["declare"] is True
    assert trained["config"]["env"]["declare_below_p"] == 0.05  # trained with the rule the env now applies
    assert trained["snapshot_episode"] == trained["validation"]["episode"]  # chosen by its validation
    assert len(trained["chosen_from"]) >= 3 * 10  # the snapshots of three seeds
    assert set(card["scores"]) == MULTI_SETS | {"free", "fixed", "unknown"}
    for name in MULTI_SETS:
        groups = card["scores"][name]["groups"]
        assert set(groups) == {f"{k} sources" for k in range(4)}, name
        assert groups["0 sources"]["false_alarm_rate"] is not None
    assert (paths.policies_dir() / f"{SEVERAL}.pt").stat().st_size < 2_000_000


@pytest.mark.parametrize(
    ("name", "testset"),
    [*((n, n.split("-", 1)[1]) for n in NAMES), (GENERALIST, "sites_obstacles"), (SEVERAL, "fixed")],
)
def test_a_shipped_policy_scores_what_its_card_says(name, testset):
    """Exactly on the machine (CPU, kernel, library versions) that wrote the card. Elsewhere the last bits
    of MuJoCo's and torch's arithmetic differ with the CPU, and a closed loop can turn one case's path
    aside: measured on an AMD EPYC against the cards' Intel Xeon (2026-12-17, mujoco 4.1.0 and 4.0.1
    alike), success moved by at most 1 case in 100, mean steps by 2.5%, mean path by 3.8%, mean error by
    0.11 m, median error by 0.03 m. So there the test allows 3 cases, 8%, 0.25 m and 0.1 m; a policy
    that no longer loads right or no longer finds the source still fails it (a random policy: 12%
    success, 141 steps)."""
    from saccl.provenance import machine_description

    card = read_card(name)
    loaded = load_policy(name)  # torch.load(weights_only=True), checked against its .sha256
    quiet = EvalConfig(progress=False, observer=False, keep_paths=False)  # the observer does not steer
    got = evaluate(loaded, load_testset(testset), quiet).summary()[0]
    want = card["scores"][testset]
    if machine_description() == card["shipped"]["machine"]:
        assert got.success_rate == want["success_rate"]
        assert got.mean_steps == pytest.approx(want["mean_steps"], abs=1e-9)
        assert got.mean_error_m == pytest.approx(want["mean_error_m"], rel=1e-6)
        assert got.mean_path_length_m == pytest.approx(want["mean_path_length_m"], rel=1e-6)
    else:
        assert got.success_rate == pytest.approx(want["success_rate"], abs=0.03 + 1e-9)
        assert got.mean_steps == pytest.approx(want["mean_steps"], rel=0.08)
        assert got.mean_error_m == pytest.approx(want["mean_error_m"], abs=0.25)  # a failed case moves it
        assert got.median_error_m == pytest.approx(want["median_error_m"], abs=0.1)
        assert got.mean_path_length_m == pytest.approx(want["mean_path_length_m"], rel=0.08)


def test_a_tampered_shipped_policy_is_refused(tmp_path, monkeypatch):
    for suffix in (".pt", ".pt.sha256", ".json"):
        (tmp_path / f"saccl-fixed{suffix}").write_bytes(
            (paths.policies_dir() / f"saccl-fixed{suffix}").read_bytes()
        )
    data = bytearray((tmp_path / "saccl-fixed.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (tmp_path / "saccl-fixed.pt").write_bytes(bytes(data))
    monkeypatch.setattr(paths, "policies_dir", lambda: tmp_path)
    with pytest.raises(Exception, match="sha256|checksum|corrupt"):
        load_policy("saccl-fixed")


def test_evaluate_cli_runs_a_shipped_policy_with_record_and_video(tmp_path):
    pytest.importorskip("rerun")
    out = tmp_path / "eval"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    cmd = [sys.executable, str(ROOT / "eval" / "evaluate.py"), "saccl-fixed", "fixed", "--limit", "1"]
    cmd += ["--out", str(out), "--record", str(tmp_path / "rrd"), "--video", str(tmp_path / "vid")]
    cmd += ["--video-cases", "0", "--no-progress", "--no-plots"]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert list((tmp_path / "rrd").glob("*.rrd")) and list((tmp_path / "vid").glob("*.gif"))
    summary = json.loads(next(out.glob("**/summary.json")).read_text())
    assert summary


def _finished_run(folder: Path, success: float, error_m: float) -> Path:
    folder.mkdir(parents=True)
    for suffix in (".pt", ".pt.sha256"):  # a run's policy comes with its checksum
        (folder / f"policy{suffix}").write_bytes((paths.policies_dir() / f"saccl-free{suffix}").read_bytes())
    final = {"success_rate": success, "mean_error_m": error_m}
    (folder / "summary.json").write_text(
        json.dumps({"variant": "saccl_belief", "seed": 0, "final_eval": final})
    )
    return folder


def test_shipping_several_runs_takes_the_best_validation_and_names_them_all(tmp_path):
    """Validation chooses (success, then the lower error); the test sets only score the choice."""
    from saccl.evaluation.shipped import best_run, ship

    runs = [
        _finished_run(tmp_path / "s0", 0.98, 0.30),
        _finished_run(tmp_path / "s1", 1.00, 0.40),
        _finished_run(tmp_path / "s2", 1.00, 0.35),
    ]
    assert best_run(runs) == runs[2]
    assert best_run(runs[:2]) == runs[1]
    card = json.loads(ship(runs, "probe", testsets=(), folder=tmp_path / "shipped").read_text())
    assert card["trained"]["run"] == str(runs[2])
    assert card["trained"]["chosen_from"] == [str(r) for r in runs]
    assert card["trained"]["date"]  # not in git here: the summary's file date
    shipped = (tmp_path / "shipped" / "probe.pt").read_bytes()
    other = tmp_path / "other.pt"
    for suffix in ("", ".sha256"):
        (tmp_path / f"other.pt{suffix}").write_bytes(
            (paths.policies_dir() / f"saccl-fixed.pt{suffix}").read_bytes()
        )
    with pytest.raises(Exception, match="no_such_set"):  # scored before anything is replaced
        ship(other, "probe", testsets=("no_such_set",), folder=tmp_path / "shipped")
    assert (tmp_path / "shipped" / "probe.pt").read_bytes() == shipped
    (tmp_path / "s3").mkdir()
    with pytest.raises(Exception, match="not a finished run"):
        best_run([*runs, tmp_path / "s3"])


def test_a_snapshot_is_chosen_by_its_own_validation_and_a_multi_set_scored_per_number_of_sources(tmp_path):
    """A run trained to its budget can end below its best: the snapshots compete on the validation at their
    episode (metrics/eval.csv), and the card says which one shipped."""
    from saccl.evaluation.shipped import best_run, ship, validation_of
    from saccl.task.testset import save_testset

    run = _finished_run(tmp_path / "s0", 0.90, 0.30)
    (run / "metrics").mkdir()
    (run / "metrics" / "eval.csv").write_text(
        "episode,env_steps,success_rate,mean_error_m\n200,900,0.95,0.5\n400,1800,0.97,0.4\n"
    )
    (run / "snapshots").mkdir()
    snaps = [run / "snapshots" / f"policy_ep{n:06d}.pt" for n in (200, 400, 600)]
    for snap in snaps:
        for suffix in ("", ".sha256"):
            (snap.parent / f"{snap.name}{suffix}").write_bytes((run / f"policy.pt{suffix}").read_bytes())
    assert validation_of(snaps[1]) == {
        "episode": 400,
        "env_steps": 1800.0,
        "success_rate": 0.97,
        "mean_error_m": 0.4,
    }
    assert best_run([run, *snaps[:2]]) == snaps[1]
    with pytest.raises(Exception, match="never validated episode 600"):
        best_run([run, *snaps])
    with pytest.raises(Exception, match="neither a run folder nor"):
        best_run([run, tmp_path / "loose.pt"])
    table = run / "metrics" / "eval.csv"
    good = table.read_text()
    table.write_text("episode,success_rate\n400,0.97\n")
    with pytest.raises(Exception, match="lacks its success rate or mean error"):
        validation_of(snaps[1])
    table.write_text("episode,success_rate,mean_error_m\n400,high,0.4\n")
    with pytest.raises(Exception, match="is not numbers"):
        validation_of(snaps[1])
    table.write_text(good)
    multi = save_testset(load_testset("multi_free").subset([0, 30]), tmp_path / "two.json")  # 0 and 1 source
    card = json.loads(
        ship([run, *snaps[:2]], "probe", testsets=(str(multi),), folder=tmp_path / "out").read_text()
    )
    trained = card["trained"]
    assert trained["run"] == str(run) and trained["snapshot_episode"] == 400
    assert (
        trained["validation"]["success_rate"] == 0.97 and trained["final_validation"]["success_rate"] == 0.90
    )
    scores = card["scores"][str(multi)]
    assert (
        set(scores["groups"]) == {"0 sources", "1 sources"}
        and scores["groups"]["1 sources"]["false_alarm_rate"] is None
    )
    assert 0.0 <= scores["all_found"] <= 1.0 and scores["groups"]["0 sources"]["fraction_found"] is None


def test_ship_policy_cli_refuses_an_unfinished_run_in_one_line(tmp_path):
    (tmp_path / "s0").mkdir()
    cmd = [sys.executable, str(ROOT / "eval" / "ship_policy.py"), str(tmp_path / "s0"), str(tmp_path / "s0")]
    done = subprocess.run([*cmd, "probe"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.startswith("error: ") and "not a finished run" in done.stderr
    assert done.stderr.count("\n") == 1 and not (paths.policies_dir() / "probe.json").exists()


def test_a_cards_training_date_is_its_runs_commit_date_not_the_clones_file_time(tmp_path):
    """A fresh clone stamps every file with today; the commit that added a run's summary does not move."""
    import shutil

    from saccl.provenance import commit_date

    card = read_card("saccl-free")
    summary = ROOT / card["trained"]["run"] / "summary.json"
    if shutil.which("git") is None or commit_date(summary) is None:
        pytest.skip("not a git checkout with the grid's runs")
    assert card["trained"]["date"] == commit_date(summary)
    loose = tmp_path / "summary.json"
    loose.write_text("{}")
    assert commit_date(loose) is None  # untracked: the caller falls back to the file's time
