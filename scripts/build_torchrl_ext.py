#!/usr/bin/env python
"""Rebuild TorchRL's C++ extension ``torchrl._torchrl`` against the installed torch.

The torchrl wheel's prebuilt ``_torchrl*.so`` does not load against torch==2.13.0 ("undefined
symbol"), and then ``PrioritizedSampler`` raises "SumSegmentTreeFp32 is not available". The
wheel ships the C++ sources (``torchrl/csrc/pybind.cpp``, ``utils.cpp`` and headers), so we compile
them with ``torch.utils.cpp_extension`` and install the result into the torchrl package directory,
keeping the original as ``<name>.so.orig``.

Idempotent: if the extension already works, it prints so and exits 0 in about a second.
Run with the interpreter of the environment to fix, e.g. ``.venv/bin/python scripts/build_torchrl_ext.py``.
Options: ``--force`` rebuilds even when the extension works.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import traceback
from pathlib import Path

SOURCES = ("pybind.cpp", "utils.cpp")

CHECK_CODE = """
import torch  # noqa: F401  (torch's shared libraries must be loaded first)
import torchrl._torchrl as ext
from torchrl._torchrl import SumSegmentTreeFp32, MinSegmentTreeFp32
t = SumSegmentTreeFp32(16)
t[3] = 2.0
t[5] = 1.0
assert abs(t.query(0, 16) - 3.0) < 1e-6, t.query(0, 16)
m = MinSegmentTreeFp32(16)
m[2] = 0.5
assert abs(m.query(0, 16) - 0.5) < 1e-6
print(ext.__file__)
"""


def log(msg: str) -> None:
    print(f"[build_torchrl_ext] {msg}", flush=True)


@contextlib.contextmanager
def output_to(log_path: Path):
    """Send this process's stdout/stderr (and the compilers') to a file; on error, show its tail."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log_path, "w") as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
    ok = False
    try:
        yield
        ok = True
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])
        if not ok:
            tail = log_path.read_text(errors="replace").splitlines()[-40:]
            sys.stderr.write("[build_torchrl_ext] build output (last 40 lines):\n" + "\n".join(tail) + "\n")


def check_extension() -> tuple[bool, str]:
    """Import the extension and build a segment tree in a fresh interpreter."""
    env = dict(os.environ, RL_WARNINGS="0")
    proc = subprocess.run(
        [sys.executable, "-c", CHECK_CODE], capture_output=True, text=True, env=env, check=False
    )
    out = (proc.stdout + proc.stderr).strip()
    return proc.returncode == 0, out


def torchrl_dir() -> Path:
    spec = importlib.util.find_spec("torchrl")  # does not import torchrl
    if spec is None or not spec.submodule_search_locations:
        sys.exit("[build_torchrl_ext] ERROR: torchrl is not installed in " + sys.executable)
    return Path(list(spec.submodule_search_locations)[0])


def build(pkg_dir: Path) -> Path:
    csrc = pkg_dir / "csrc"
    missing = [s for s in SOURCES if not (csrc / s).is_file()]
    if missing:
        sys.exit(f"[build_torchrl_ext] ERROR: the torchrl wheel lacks C++ sources {missing} in {csrc}")

    os.environ.setdefault("MAX_JOBS", "2")
    os.environ.setdefault("CXX", "g++")
    os.environ.setdefault("CC", "gcc")

    try:
        import setuptools  # noqa: F401  (torch.utils.cpp_extension needs it)
    except ImportError:
        sys.exit("[build_torchrl_ext] ERROR: setuptools is missing; `pip install setuptools` first")
    from setuptools import setup
    from torch.utils.cpp_extension import BuildExtension, CppExtension

    ext_suffix = sysconfig.get_config_var("EXT_SUFFIX")  # e.g. .cpython-311-x86_64-linux-gnu.so
    with tempfile.TemporaryDirectory(prefix="torchrl_ext_") as tmp:
        tmp_path = Path(tmp)
        # Copy the sources so that nothing is written into site-packages during the build.
        src_dir = tmp_path / "csrc"
        shutil.copytree(csrc, src_dir)
        ext = CppExtension(
            name="torchrl._torchrl",
            sources=[str(src_dir / s) for s in SOURCES],
            include_dirs=[str(src_dir)],
            extra_compile_args={"cxx": ["-O3", "-g0", "-Wno-comment"]},  # -g0: no 20 MB of debug info
        )
        build_lib = tmp_path / "lib"
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            with output_to(tmp_path / "build.log"):
                setup(
                    name="torchrl_ext_rebuild",
                    ext_modules=[ext],
                    cmdclass={"build_ext": BuildExtension},
                    script_args=[
                        "-q",
                        "build_ext",
                        "--build-temp",
                        str(tmp_path / "build"),
                        "--build-lib",
                        str(build_lib),
                    ],
                )
        except SystemExit as e:  # setuptools reports compiler failures this way
            sys.exit(f"[build_torchrl_ext] ERROR: compiling torchrl._torchrl failed: {e}")
        except Exception as e:
            traceback.print_exc()
            sys.exit(f"[build_torchrl_ext] ERROR: compiling torchrl._torchrl failed: {type(e).__name__}: {e}")
        finally:
            os.chdir(cwd)
        built = build_lib / "torchrl" / f"_torchrl{ext_suffix}"
        if not built.is_file():
            found = sorted(str(p) for p in build_lib.rglob("*.so"))
            sys.exit(f"[build_torchrl_ext] ERROR: build produced no {built.name}; found {found}")

        target = pkg_dir / built.name
        if target.exists():
            backup = target.with_name(target.name + ".orig")
            if not backup.exists():  # keep the wheel's original, never a rebuilt one
                shutil.copy2(target, backup)
                log(f"backed up original extension to {backup}")
        # Write next to the target and rename: atomic, and safe if the old .so is mapped somewhere.
        staging = target.with_name(target.name + ".new")
        shutil.copy2(built, staging)
        os.replace(staging, target)
        return target


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--force", action="store_true", help="rebuild even if the extension works")
    args = parser.parse_args()

    ok, out = check_extension()
    if ok and not args.force:
        log(f"torchrl._torchrl works (segment trees OK): {out.splitlines()[-1]}")
        return 0
    if not ok:
        last = out.splitlines()[-1] if out else "(no output)"
        log(f"torchrl._torchrl is broken: {last[:300]}")

    pkg_dir = torchrl_dir()
    import torch

    log(
        f"compiling {', '.join(SOURCES)} from {pkg_dir / 'csrc'} against torch {torch.__version__} "
        f"(MAX_JOBS={os.environ.get('MAX_JOBS', '2')}, takes ~90 s on 2 cores)"
    )
    t0 = time.perf_counter()
    target = build(pkg_dir)
    log(f"installed {target} (build took {time.perf_counter() - t0:.0f} s)")

    ok, out = check_extension()
    if not ok:
        sys.stderr.write(
            "[build_torchrl_ext] ERROR: the rebuilt torchrl._torchrl still does not work; "
            "PrioritizedSampler / TensorDictPrioritizedReplayBuffer will fail.\n" + out + "\n"
        )
        return 1
    log("verified: torchrl._torchrl imports and segment trees work")
    return 0


if __name__ == "__main__":
    sys.exit(main())
