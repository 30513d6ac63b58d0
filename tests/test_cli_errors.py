"""Bad input to a command line is one ``error:`` line and exit status 2, found before any work, and it
writes nothing: the cases a probe of every CLI found ending in a traceback, running on, or silently
ignoring a flag (docs/notes.md, 2026-12-25)."""

import importlib.util
from pathlib import Path

import pytest

from saccl.config import ConfigError
from saccl.estimation.filter import EstimatorConfig
from saccl.evaluation.policy_file import CheckpointError, torch_load
from saccl.safeio import run_cli
from saccl.task.testset import load_testset

ROOT = Path(__file__).resolve().parents[1]


def script(path: str):
    spec = importlib.util.spec_from_file_location(Path(path).stem + "_cli", ROOT / path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_make_testset_refuses_flags_that_the_shipped_sets_would_ignore(tmp_path, capsys):
    cli = script("eval/make_testset.py")
    out_dir = tmp_path / "sets"
    for extra in (
        ["--scenario", "fixed"],
        ["--n", "5"],
        ["--seed", "0"],
        ["--out", str(tmp_path / "a.json")],
    ):
        assert cli.main(["--paper", "--out-dir", str(out_dir), *extra]) == 2
        assert one_error_line(capsys).startswith(f"error: {extra[0]}: ")
    assert not out_dir.exists()  # nothing written, the shipped sets least of all
    assert cli.main(["--scenario", "free", "--n", "2", "--out-dir", str(out_dir)]) == 2
    assert "--out-dir" in one_error_line(capsys)
    assert cli.main(["--scenario", "free", "--n", "2", "--out", str(tmp_path)]) == 2  # a folder, not a file
    assert "is a folder" in one_error_line(capsys)


def test_real_scene_checks_its_fit_options_and_output_before_any_work(tmp_path, capsys):
    cli = script("eval/real_scene.py")
    out = tmp_path / "out"
    assert cli.main(["--exclude-lines", "12,x", "--n", "0", "--out", str(out)]) == 2
    assert "--exclude-lines" in one_error_line(capsys)
    for bad, says in (
        (["--exclude-lines", "99999"], "--exclude-lines: no reading on line(s) 99999"),
        (["--exclude-lines", ",".join(map(str, range(90000, 90012)))], "90009 and 2 more"),  # bounded
        (["--exclude-within", "100"], "cannot fit Eq. 18"),
        (["--policy", "no_such_policy"], "no_such_policy"),
    ):
        argv = ["--policy", "gradient", *bad, "--n", "0", "--out", str(out)]
        assert run_cli(cli.main, argv) == 2
        assert says in one_error_line(capsys)
    assert not out.exists()  # no empty output folder left behind
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep me")
    assert run_cli(cli.main, ["--n", "0", "--policy", "gradient", "--out", str(a_file)]) == 2
    assert "--out" in one_error_line(capsys) and a_file.read_text() == "keep me"


def test_results_and_the_sweep_refuse_missing_folders_and_empty_lists(tmp_path, capsys):
    results = script("eval/results.py")
    assert run_cli(results.main, ["--runs-dir", str(tmp_path / "none"), "--out", str(tmp_path / "r.md")]) == 2
    assert "--runs-dir" in one_error_line(capsys)
    assert run_cli(results.main, ["--runs-dir", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "is a folder" in one_error_line(capsys)
    from saccl.experiments import sweep

    assert sweep.main(["--runs-dir", str(tmp_path / "sw"), "--scenarios", ",", "--max-jobs", "1"]) == 2
    assert "--scenarios" in one_error_line(capsys)
    assert not (tmp_path / "sw").exists()  # the grid's default scenarios were not trained instead


def test_a_file_system_refusal_is_one_line_naming_the_file(tmp_path, capsys):
    target = tmp_path / "no" / "such" / "folder" / "x.txt"
    assert run_cli(lambda: target.write_text("x")) == 2
    assert str(target) in one_error_line(capsys)

    def disk_full():
        raise OSError(28, "No space left on device")  # a write names no file

    def no_cluster():
        raise ConnectionError("could not connect to the Ray cluster at 10.0.0.9:6379")

    assert run_cli(disk_full) == 2
    assert one_error_line(capsys) == "error: OSError: No space left on device"
    assert run_cli(no_cluster) == 2
    assert "ConnectionError: could not connect" in one_error_line(capsys)


def test_an_unreadable_checkpoint_is_named_as_unreadable_not_as_corrupt(tmp_path, monkeypatch):
    import builtins

    from saccl.evaluation import policy_file

    file = tmp_path / "policy.pt"
    file.write_bytes((ROOT / "assets" / "policies" / "saccl-fixed.pt").read_bytes())

    def no_permission(path, *args, **kwargs):
        if Path(path) == file:
            raise PermissionError(13, "Permission denied", str(path))
        return builtins.open(path, *args, **kwargs)

    monkeypatch.setattr(policy_file, "open", no_permission, raising=False)  # as root, chmod would not do
    with pytest.raises(CheckpointError, match="policy.pt: not readable: Permission denied"):
        torch_load(file)


def test_an_unknown_test_set_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match=r"fixd: unknown test set: neither a shipped one \(.*fixed.*\)"):
        load_testset("fixd")
    assert load_testset("real_scene").name  # shipped, made by eval/real_scene.py, found by name too


def test_a_file_that_is_not_a_torch_archive_says_so(tmp_path):
    text = tmp_path / "policy.pt"
    text.write_text("hello")
    truncated = tmp_path / "cut.pt"
    truncated.write_bytes((ROOT / "assets" / "policies" / "saccl-fixed.pt").read_bytes()[:40_000])
    for file in (text, truncated):
        with pytest.raises(CheckpointError, match="not a readable checkpoint: not a PyTorch zip archive"):
            torch_load(file)


def test_a_particle_count_that_cannot_be_allocated_is_refused_at_load():
    with pytest.raises(ConfigError, match="n_particles"):
        EstimatorConfig(n_particles=2_000_000_000_000)


def test_a_folder_given_as_a_file_says_so(tmp_path):
    from saccl.config import load_file

    with pytest.raises(ConfigError, match="a folder, not a file"):
        load_file(tmp_path)
    with pytest.raises(ConfigError, match="a folder, not a test-set file"):
        load_testset(tmp_path)


def test_a_path_of_the_wrong_kind_is_named_as_such(tmp_path, capsys):
    from saccl.training.rundir import load_run_config

    a_file = tmp_path / "run.txt"
    a_file.write_text("not a run")
    with pytest.raises(ConfigError, match="a file, not a run directory"):
        load_run_config(a_file)
    with pytest.raises(ConfigError, match="no such run directory"):
        load_run_config(tmp_path / "none")
    assert run_cli(script("eval/replay_log.py").main, [str(tmp_path)]) == 2
    assert "a folder, not a log file" in one_error_line(capsys)
    cli = script("eval/make_testset.py")
    assert (
        cli.main(["--scenario", "free", "--n", "5", "--group", "a:2", "--out", str(tmp_path / "a.json")]) == 2
    )
    assert "--n" in one_error_line(capsys) and not (tmp_path / "a.json").exists()
