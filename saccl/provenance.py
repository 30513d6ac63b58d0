"""Where a number came from: the source commit and the machine that computed it.

Run summaries, score caches, policy cards and benchmark reports record both, because the same seed gives
the same numbers on one machine but not across CPUs (docs/evaluation.md).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["commit_date", "machine_description", "source_commit"]


def source_commit() -> str | None:
    """The git commit of the source checkout saccl runs from (``+dirty`` with uncommitted changes), or
    None outside a git checkout (an installed wheel)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        )
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def commit_date(path: Path) -> str | None:
    """The date (YYYY-MM-DD) of the last commit that added or changed ``path`` (renames followed) when git
    tracks it unchanged; None for a file git does not track, one changed since, or outside a git checkout."""
    import subprocess

    git = ["git", "-C", str(path.parent)]
    try:
        changed = subprocess.run(
            [*git, "status", "--porcelain", "--", path.name], capture_output=True, text=True, timeout=10
        )
        last = subprocess.run(
            # --follow and A/M only: a commit that merely moved the file (results/ from eval/) is not its date
            [*git, "log", "-1", "--follow", "--diff-filter=AM", "--format=%cs", "--", path.name],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if changed.returncode != 0 or changed.stdout.strip():
        return None
    return last.stdout.strip() or None


def machine_description() -> str:
    """CPU model, core count, OS, and the versions that affect the numbers."""
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = [f"Python {platform.python_version()}"]
    for mod in ("numpy", "mujoco", "torch"):
        try:
            versions.append(f"{mod} {__import__(mod).__version__}")
        except ImportError:
            pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; " + ", ".join(versions)
