"""Where the project's assets live. The one place that resolves asset paths.

In a source checkout (or an editable install) the MJCF lives in the top-level ``assets/`` folder; in a
built wheel the same folder is packaged as ``saccl/assets`` (see ``pyproject.toml``).
"""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def assets_dir() -> Path:
    for candidate in (_PKG / "assets", _PKG.parent / "assets"):
        if (candidate / "mjcf" / "robot.xml").is_file():
            return candidate
    raise FileNotFoundError(
        f"saccl assets not found next to {_PKG} (looked for assets/mjcf/robot.xml); reinstall the package"
    )


def mjcf_dir() -> Path:
    return assets_dir() / "mjcf"


ROBOT_XML = "robot.xml"
ARENA_XML = "arena.xml"


def robot_xml() -> Path:
    return mjcf_dir() / ROBOT_XML


def arena_xml() -> Path:
    return mjcf_dir() / ARENA_XML


def policies_dir() -> Path:
    """The trained policies that ship with saccl (``<name>.pt`` with its card ``<name>.json``)."""
    return assets_dir() / "policies"


def shipped_names(folder: Path | None = None) -> list[str]:
    """Names of the shipped policies (those with a card)."""
    folder = folder or policies_dir()
    return sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else []


def shipped_policy(name: str, folder: Path | None = None) -> Path | None:
    """The policy file of the shipped policy ``name``, or None if there is none of that name."""
    folder = folder or policies_dir()
    file = folder / f"{name}.pt"
    return file if name in shipped_names(folder) and file.is_file() else None


def scenes_dir() -> Path:
    """Shipped scene files: scenarios with their surveys (``assets/scenes/``, e.g. the paper's real scene)."""
    return assets_dir() / "scenes"


def logs_dir() -> Path:
    """Shipped example robot logs with their site files (``assets/logs/``; docs/deploy.md)."""
    return assets_dir() / "logs"


def testsets_dir() -> Path:
    """``eval/testsets/`` of the source checkout (the shipped test sets are not in a wheel)."""
    return _PKG.parent / "eval" / "testsets"
