"""saccl.deploy: every shipped policy exported, replayed through the torch-free Searcher, and refused when
changed; robot logs checked row by row; the light install imports neither torch nor MuJoCo."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnxruntime  # noqa: F401 - in the dev extra: a missing one fails here rather than skipping
import onnxscript  # noqa: F401
import pytest

from saccl import paths
from saccl.config import ConfigError
from saccl.deploy import drivelog
from saccl.deploy.bundle import SPEC, file_entry, read_bundle, sha256_bytes, write_spec
from saccl.deploy.parity import ParityReport, check_parity
from saccl.deploy.searcher import Searcher
from saccl.deploy.site import load_site

ROOT = Path(__file__).resolve().parents[1]
LOG = paths.logs_dir() / "real_scene_drive.csv"
SITE = LOG.with_suffix(".site.json")
PARITY_SETS = {"saccl-sites": "sites_obstacles"}
NOT_EXPORTED = {"saccl-several"}  # a searcher of several sources: the export refuses it in one line (below)
HEAVY = (
    "torch",
    "torchrl",
    "tensordict",
    "mujoco",
    "gymnasium",
    "yaml",
    "scipy",
    "matplotlib",
    "rerun",
    "ray",
)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Every shipped policy exported once (2 recorded episodes each)."""
    from saccl.deploy.export import export

    root = tmp_path_factory.mktemp("exported")
    out = {}
    for name in sorted(set(paths.shipped_names()) - NOT_EXPORTED):
        folder = root / name
        report = export(name, folder, testset=PARITY_SETS.get(name, name.removeprefix("saccl-")), episodes=2)
        out[name] = (folder, report)
    return out


def test_every_shipped_policy_exports_and_the_searcher_acts_as_the_env_policy_did(exported):
    assert set(exported) == set(paths.shipped_names()) - NOT_EXPORTED and len(exported) >= 4
    for name, (folder, report) in exported.items():
        assert report.passed, f"{name}: {report.line()}"
        assert report.steps > 2 and report.max_actor_diff < 1e-5 and report.max_estimate_diff_m == 0.0
        assert report.max_action_diff < 1e-4
        assert report.speed_mismatches == 0
        spec = read_bundle(folder).spec
        assert spec["source"]["sha256"] == sha256_bytes(paths.shipped_policy(name).read_bytes())
        assert spec["parity"]["passed"] is True and spec["parity"]["steps"] == report.steps


def test_a_searcher_of_several_sources_is_refused_by_the_export_in_one_line(tmp_path):
    from saccl.deploy.export import export

    for name in NOT_EXPORTED:
        with pytest.raises(ConfigError, match="several sources .* cannot be exported yet"):
            export(name, tmp_path / name, testset="multi_free", episodes=1)
        assert not (tmp_path / name).exists()


def _rewrite(folder: Path, name: str, blob: bytes) -> None:
    """Replace a file and re-sign the spec: an export that is consistent but wrong."""
    (folder / name).write_bytes(blob)
    spec = json.loads((folder / SPEC).read_text())
    spec["files"][name] = file_entry(blob)
    _rewrite_spec(folder, spec)


def _rewrite_spec(folder: Path, spec: dict) -> None:
    text = json.dumps(spec, indent=2) + "\n"
    (folder / SPEC).write_text(text)
    (folder / (SPEC + ".sha256")).write_text(sha256_bytes(text.encode()) + f"  {SPEC}\n")


def test_parity_fails_when_the_exported_weights_are_perturbed(exported, tmp_path):
    import onnx
    from onnx import numpy_helper

    folder = tmp_path / "perturbed"
    shutil.copytree(exported["saccl-fixed"][0], folder)
    model = onnx.load_from_string((folder / "actor.onnx").read_bytes())
    last = next(t for t in model.graph.initializer if t.name.endswith("4.bias"))  # the output layer's bias
    perturbed = numpy_helper.to_array(last) + np.float32(1e-3)
    last.CopyFrom(numpy_helper.from_array(perturbed.astype(np.float32), last.name))
    _rewrite(folder, "actor.onnx", model.SerializeToString())
    report = check_parity(folder)
    assert not report.passed and report.max_actor_diff > 1e-5, report.line()
    spec = json.loads((folder / SPEC).read_text())
    del spec["parity"]  # a bundle that never passed its check is not driven
    _rewrite_spec(folder, spec)
    with pytest.raises(ConfigError, match="has not passed its parity check"):
        Searcher.load(folder, site=SITE)


def test_a_consistent_but_malformed_bundle_gets_one_line_not_a_traceback(exported, tmp_path):
    """Checksums that match (a hand-made bundle) do not make its contents trustworthy: each is parsed with care."""
    for name, blob, match in (
        ("parity.json", b"[" * 100_000 + b"]" * 100_000, "not JSON"),
        (
            "parity.json",
            b'{"format": "saccl-parity-v1", "episodes": [{"steps": {}}]}',
            "malformed recorded episode",
        ),
        ("parity.json", b'{"format": "saccl-parity-v1", "episodes": []}', "holds no episodes"),
    ):
        folder = tmp_path / f"bad{len(blob)}"
        shutil.copytree(exported["saccl-fixed"][0], folder)
        _rewrite(folder, name, blob)
        with pytest.raises(ConfigError, match=match):
            check_parity(folder)
    spec = json.loads((folder / SPEC).read_text())
    spec["files"] = ["actor.onnx"]
    _rewrite_spec(folder, spec)
    with pytest.raises(ConfigError, match="files: expected a mapping"):
        read_bundle(folder)


def test_export_refuses_a_file_or_a_foreign_folder_and_keeps_it(tmp_path):
    from saccl.deploy.export import export

    (tmp_path / "file").write_text("keep")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "notes.txt").write_text("keep")
    for out, match in ((tmp_path / "file", "not a folder"), (tmp_path / "folder", "not an earlier export")):
        with pytest.raises(ConfigError, match=match):
            export("saccl-fixed", out, episodes=1)
    with pytest.raises(ConfigError):
        export("saccl-fixed", tmp_path / "new", testset="no_such_set", episodes=1)
    assert (tmp_path / "file").read_text() == "keep" and (
        tmp_path / "folder" / "notes.txt"
    ).read_text() == "keep"
    assert not (tmp_path / "new").exists()


def test_a_changed_file_is_refused_by_its_checksum(exported, tmp_path):
    for name in ("actor.onnx", SPEC, "parity.json"):
        folder = tmp_path / name
        shutil.copytree(exported["saccl-fixed"][0], folder)
        blob = bytearray((folder / name).read_bytes())
        blob[len(blob) // 2] ^= 0x01
        (folder / name).write_bytes(bytes(blob))
        with pytest.raises(ConfigError, match="checksum mismatch"):
            read_bundle(folder)
    (folder / (SPEC + ".sha256")).unlink()
    with pytest.raises(ConfigError, match="missing"):
        read_bundle(folder)
    out = subprocess.run(
        [sys.executable, "eval/check_export.py", str(folder)], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and out.stderr.startswith("error: "), (
        out.stderr
    )


_LIGHT = """
import importlib.abc, runpy, sys
HEAVY = set({heavy!r})
ALLOWED = {{"numpy", "onnxruntime", "saccl", "pydantic", "pydantic_core", "annotated_types", "typing_extensions", "typing_inspection"}}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in HEAVY:
            raise ImportError("blocked for the light-install test: " + name)
sys.meta_path.insert(0, Block())
sys.argv = {argv!r}
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
except SystemExit as done:
    loaded = {{m.split(".")[0] for m in sys.modules}} - set(sys.stdlib_module_names)
    extra = sorted(m for m in loaded if m not in ALLOWED and not m.startswith("_") and m != "cython_runtime")
    assert not extra, "beyond numpy, pydantic and onnxruntime: " + ", ".join(extra)
    raise
"""


def _light(argv: list[str]) -> subprocess.CompletedProcess:
    code = _LIGHT.format(heavy=HEAVY, argv=argv)
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_the_searcher_and_the_log_replay_load_nothing_but_numpy_pydantic_and_onnxruntime(exported, tmp_path):
    """With the heavy packages blocked from import, and only numpy, pydantic and onnxruntime (and saccl) loaded after."""
    folder = exported["saccl-sites"][0]
    out = _light(["eval/check_export.py", str(folder)])
    assert out.returncode == 0 and "parity ok" in out.stdout, out.stdout + out.stderr
    out = _light(["eval/replay_log.py", str(LOG), "--searcher", str(folder), "--out", str(tmp_path)])
    assert out.returncode == 0, out.stdout + out.stderr
    assert (tmp_path / "estimates.csv").is_file() and not (tmp_path / "estimates.png").exists()
    assert "matplotlib is not installed" in out.stderr


def test_the_example_log_localises_the_real_scene_source(tmp_path):
    site = load_site(SITE)
    log = drivelog.read_log(LOG, site)
    bom = tmp_path / "bom.csv"  # as a spreadsheet saves it: a byte-order mark and CRLF line ends
    bom.write_bytes(b"\xef\xbb\xbf" + LOG.read_text().replace("\n", "\r\n").encode())
    np.testing.assert_array_equal(drivelog.read_log(bom, site).cpm, log.cpm)
    track = drivelog.replay_estimates(log, site)
    assert np.hypot(track[-1, 4] - 1.5, track[-1, 5] - 5.0) < 0.3  # the scene's source, (1.5, 5.0) m
    assert "SYNTHETIC" in LOG.read_text().splitlines()[0]


def _edit(row: int, old: str, new: str):
    def edit(rows: list[str]) -> list[str]:
        assert old in rows[row]
        return rows[:row] + [rows[row].replace(old, new, 1)] + rows[row + 1 :]

    return edit


@pytest.mark.parametrize(
    "edit, message",
    [
        (_edit(0, ",cpm", ",counts"), "missing column 'cpm'"),
        (_edit(3, ",420.0000,", ",-420.0000,"), "line 4: cpm: a count rate is >= 0"),
        (_edit(3, "2.0000,", "0.5000,"), "line 4: time_s 0.5 s does not increase"),
        (_edit(3, "1.6361,", "9.6361,"), "line 4: position (9.6361, 1.4999) m lies outside"),
        (_edit(3, "1.6361,", "abc,"), "line 4: x_m: not a number"),
        (_edit(3, "1.6361,", "nan,"), "line 4: x_m: must be finite"),
        (lambda rows: rows[:1], "no readings"),
        (_edit(0, ",cpm", ",cpm,dwell"), "unknown column 'dwell'"),
        (_edit(0, ",x_m", ",y_m"), "column 'y_m' appears twice"),
        (_edit(0, "range_0_m,", "range_9_m,"), "none left out"),
    ],
)
def test_a_bad_log_gets_one_error_line_naming_the_row(tmp_path, capsys, edit, message):
    rows = [r for r in LOG.read_text().splitlines() if not r.startswith("#")]
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(edit(rows)) + "\n")
    sys.path.insert(0, str(ROOT / "eval"))
    try:
        import replay_log
    finally:
        sys.path.pop(0)
    assert (
        replay_log.run_cli(replay_log.main, [str(bad), "--site", str(SITE), "--out", str(tmp_path / "o")])
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {bad}: ") and message in err, err
    assert not (tmp_path / "o").exists()


def test_the_searcher_refuses_bad_measurements(exported):
    searcher = Searcher.load(exported["saccl-fixed"][0], site=SITE)
    ranges = [3.0] * 8
    cmd = searcher.step((3.0, 0.5), 1.57, 120.0, ranges)
    assert cmd.speed_m_s == 1.0 and abs(np.hypot(*cmd.direction_xy) - 1) < 1e-9 and cmd.region_95[0] > 0
    for args, match in (
        (((float("nan"), 0.5), 0.0, 10.0, ranges), "finite"),
        (((3.0, 0.5), 0.0, -1.0, ranges), "reading"),
        (((3.0, 0.5), 0.0, 10.0, ranges[:7]), "ranges_m"),
        (((3.0, 0.5), 0.0, 10.0, None), "ranges_m"),
        (((3.0, 7.0), 0.0, 10.0, ranges), "outside the site"),
    ):
        with pytest.raises(ValueError, match=match):
            searcher.step(*args)


def test_parity_holds_the_actor_alone_tighter_than_the_closed_loop():
    def report(actor, action):
        return ParityReport(1, 10, 1e-5, action, 0.0, 1.0, speed_mismatches=0, max_actor_diff=actor)

    assert report(actor=2e-6, action=2e-5).passed  # the history's magnification, carried through the actor
    assert not report(actor=2e-5, action=2e-5).passed  # the exported actor itself disagrees
    assert not report(actor=2e-6, action=2e-4).passed


def test_a_searcher_of_several_sources_is_not_exported_yet(tmp_path, monkeypatch):
    import dataclasses

    from saccl.deploy.export import export
    from saccl.evaluation import policy_file
    from saccl.task.env import EnvConfig

    real = policy_file.read_policy

    def several(path):
        trained = real(path)
        return dataclasses.replace(trained, env=EnvConfig(declare=True))

    monkeypatch.setattr(policy_file, "read_policy", several)
    with pytest.raises(ConfigError, match="several sources .* cannot be exported yet"):
        export("saccl-fixed", tmp_path / "out")
    assert not any((tmp_path / "out").glob("*.onnx"))


def test_the_searcher_slides_along_obstacles_as_the_env_does(tmp_path, monkeypatch):
    """A policy run with the slide (``env.slide``): the export records it, and the searcher's closed loop
    follows the env's (a clearance of 2.5 m, so that it bends many of the recorded steps)."""
    import dataclasses

    from saccl.deploy.export import export
    from saccl.evaluation import policy_file
    from saccl.task.motion import SlideConfig

    real = policy_file.read_policy

    def sliding(path):
        trained = real(path)
        return dataclasses.replace(
            trained, env=dataclasses.replace(trained.env, slide=SlideConfig(clearance_m=2.5))
        )

    monkeypatch.setattr(policy_file, "read_policy", sliding)
    report = export("saccl-fixed", tmp_path / "out", episodes=2)
    assert report.passed, report.line()
    bundle = read_bundle(tmp_path / "out")
    assert bundle.slide.clearance_m == 2.5 and bundle.spec["format"] == "saccl-searcher-v2"
    spec = dict(bundle.spec, format="saccl-searcher-v1")  # what an older reader would drive without the slide
    write_spec(tmp_path / "out", spec)
    with pytest.raises(ConfigError, match="the slide is on exactly in saccl-searcher-v2"):
        read_bundle(tmp_path / "out")
    write_spec(tmp_path / "out", dict(bundle.spec, slide={"clearance_m": 3.0}))
    with pytest.raises(ConfigError, match=r"slide\.clearance_m: must be below the rays' cap"):
        read_bundle(tmp_path / "out")
    steps = json.loads(bundle.parity_json)["episodes"]
    assert sum(min(r) < 2.5 for e in steps for r in e["steps"]["ranges_m"]) >= 5  # the slide had work to do
