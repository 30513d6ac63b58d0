#!/usr/bin/env python
"""All speed benchmarks in one command, as Markdown for docs/performance.md.

    python bench/run_all.py                    # env, training, profile, SB3 peer (~35 min on 2 cores)
    python bench/run_all.py --quick            # small sizes, to check that everything runs (~5 min)
    python bench/run_all.py --time-to-success  # also 3 seeds x 30 min of time-to-success (~1.5 h more)

Sections, each a script of its own that can be run alone (see its docstring):

1. ``bench_env.py``: env steps/s, reset cost, the physics floor and the step/floor ratio per scenario;
2. ``bench_train.py``: SAC updates/s and env steps/s, separately and together, at 1 thread;
3. ``bench_update.py``: one update, TorchRL's ``SACLoss`` vs the lean ``Learner`` vs plain PyTorch;
4. ``profile_train.py``: py-spy shares of env, policy, replay and update in ``train()``;
5. ``bench_sb3.py``: Stable-Baselines3 SAC against ours, same env, nets, batch and UTD;
6. ``time_to_success.py`` (``--time-to-success``): episodes and wall time to 90% / 95% validation success.

The header records the date, the machine and the package versions; every section prints its own command.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout
from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"


def machine() -> str:
    """``saccl.provenance.machine_description()`` plus memory, load and the bench-only versions."""
    sys.path.insert(0, str(ROOT))
    from saccl.provenance import machine_description

    extra = []
    try:
        kb = int(
            next(
                ln for ln in Path("/proc/meminfo").read_text().splitlines() if ln.startswith("MemTotal")
            ).split()[1]
        )
        extra.append(f"{kb / 2**20:.0f} GiB")
    except (OSError, StopIteration, ValueError):
        pass
    if hasattr(os, "getloadavg"):
        extra.append(f"load average {os.getloadavg()[0]:.2f}")
    for mod in ("torchrl", "stable_baselines3"):
        try:
            extra.append(f"{mod} {__import__(mod).__version__}")
        except ImportError:
            pass
    return machine_description() + "; " + ", ".join(extra)


def section(title: str, script: str, args: list[str]) -> int:
    cmd = [sys.executable, str(BENCH / script), *args]
    shown = " ".join(["python", f"bench/{script}", *args])
    print(f"\n## {title}\n\n```\n{shown}\n```\n", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # keep the results, drop TorchRL's INFO lines and progress bars
    lines = [ln for ln in proc.stdout.splitlines() if "[torchrl][INFO]" not in ln and "\r" not in ln]
    print("\n".join(lines))
    print(f"\n({time.perf_counter() - t0:.0f} s, exit {proc.returncode})", flush=True)
    return proc.returncode


def main(argv: list[str] | None = None) -> int:
    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="small sizes: checks that everything runs")
    p.add_argument("--time-to-success", action="store_true", help="also the 3-seed time-to-success runs")
    p.add_argument("--skip", nargs="*", default=[], choices=["env", "train", "update", "profile", "sb3"])
    args = p.parse_args(argv)
    print("# saccl benchmarks\n")
    print(f"- date: {time.strftime('%Y-%m-%d %H:%M %Z')}")
    print(f"- machine: {machine()}")
    print(
        f"- command: python bench/run_all.py {' '.join(argv if argv is not None else sys.argv[1:])}".rstrip()
    )
    q = args.quick
    rc = 0
    if "env" not in args.skip:
        rc |= section("Environment", "bench_env.py", ["--steps", "300" if q else "3000"])
    if "train" not in args.skip:
        sizes = [
            "--threads",
            "1",
            "--updates",
            "30" if q else "300",
            "--env-steps",
            "100" if q else "1000",
            "--train-steps",
            "300" if q else "3000",
        ]
        rc |= section("Training throughput (defaults: 128x128, batch 128)", "bench_train.py", sizes)
        rc |= section(
            "Training throughput (the paper's 256x256, batch 256)",
            "bench_train.py",
            [*sizes, "--hidden", "256", "--batch", "256"],
        )
    if "update" not in args.skip:
        rc |= section(
            "One update: SACLoss vs Learner vs plain PyTorch",
            "bench_update.py",
            ["--rounds", "2" if q else "10"],
        )
    if "profile" not in args.skip:
        rc |= section("Profile", "profile_train.py", ["--steps", "300" if q else "3000"])
    if "sb3" not in args.skip:
        rc |= section("Peer: Stable-Baselines3 SAC", "bench_sb3.py", ["--steps", "2300" if q else "20000"])
    if args.time_to_success:
        rc |= section(
            "Time to success",
            "time_to_success.py",
            ["--seeds", "0", "1", "2", "--wall-clock-s", "300" if q else "1800"],
        )
    return 1 if rc else 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
