"""A built wheel (not only an editable install) carries the MJCF assets and the built-in scenarios."""

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_contains_assets_and_resolves_them(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("saccl-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in (
        "saccl/assets/mjcf/robot.xml",
        "saccl/assets/mjcf/arena.xml",
        "saccl/scenarios/fixed.yaml",
    ):
        assert needed in names, f"{needed} missing from {wheel.name}"
    target = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(target)
    # Import from the unpacked wheel, away from the source tree, and build a world from its assets.
    code = (
        "import saccl.paths, saccl.sim.world, saccl.task.catalog; "
        "p = saccl.paths.assets_dir(); assert 'site' in str(p), p; "
        "saccl.sim.world.World(); print(saccl.task.catalog.load_scenario('fixed').name)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={"PYTHONPATH": str(target)},
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "fixed"
