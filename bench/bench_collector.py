#!/usr/bin/env python
"""Env steps per second of ``train()`` with each collector: the learner stepping the env itself (``local``,
the default until 2026-12-20) against a collector process beside it (``process``, the default now).

    python bench/bench_collector.py                          # default config (saccl_belief, fixed), 3 rounds
    python bench/bench_collector.py --steps 6000 --rounds 2 --kinds local process --set sac.utd_ratio=0.5
    git worktree add /tmp/before 6020db5 && python bench/bench_collector.py --before /tmp/before   # + that tree's code

Each round runs ``train()`` once per kind, in turn (so a load change on the shared machine hits both), for
``--steps`` env steps after a warm-up of ``--warmup`` random steps (``sac.random_steps`` and
``sac.learning_starts``), without validation or checkpoints, with ``--threads`` torch threads in the
learner, each in a fresh Python process. ``--before TREE`` adds a first kind, ``before``: the ``local`` loop
of another checkout (its own code and defaults, e.g. the commit before the collector process). It prints
one Markdown row per run, then the median env steps/s per kind and the ratio to the first kind. Steps/s
counts the steps after the warm-up over the time after it, from ``metrics/episodes.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from saccl.config import parse_overrides  # noqa: E402
from saccl.safeio import CliParser, int_in, run_cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CHILD = """
import json, sys
from saccl.training import make_config, train
if __name__ == "__main__":
    summary = train(make_config(overrides=json.loads(sys.argv[1])))
    print("SUMMARY " + json.dumps({"run_dir": summary["run_dir"], "updates": summary["updates"],
        "episodes": summary["episodes"], "update_ms": summary["timing_this_session"]["update_ms"]}))
"""


def parse_args() -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="fixed")
    p.add_argument("--kinds", nargs="+", choices=("local", "process"), default=["local", "process"])
    p.add_argument(
        "--steps", type=int_in(100), default=4000, help="timed env steps per run (after the warm-up)"
    )
    p.add_argument("--warmup", type=int_in(1), default=1000, help="random env steps before the timed part")
    p.add_argument("--rounds", type=int_in(1), default=3)
    p.add_argument("--threads", type=int_in(1), default=1)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--before", type=Path, help="another checkout: measure its local loop first, as 'before'")
    return p.parse_args()


def one_run(args: argparse.Namespace, kind: str, out: str, name: str) -> dict[str, float]:
    over = parse_overrides(args.overrides)
    over.update(
        {
            "scenario": args.scenario,
            "threads": args.threads,
            "out_dir": out,
            "run_name": name,
            "max_env_steps": args.warmup + args.steps,
            "episodes": 10**6,
            "log.progress": False,
            "log.tensorboard": False,
            "checkpoint.every_episodes": 0,
            "replay.save_in_checkpoint": False,
            "eval.every_episodes": 10**6,
            "eval.n_cases": 1,
            "eval.target_success": None,
            "sac.random_steps": args.warmup,
            "sac.learning_starts": args.warmup,
        }
    )
    if kind != "before":
        over["collector.kind"] = kind
    tree = args.before if kind == "before" else ROOT
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.NamedTemporaryFile("w", suffix=".py", dir=out, delete=False) as f:
        f.write(CHILD)
    done = subprocess.run(
        [sys.executable, f.name, json.dumps(over)],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
        check=False,
    )
    line = next((ln for ln in done.stdout.splitlines() if ln.startswith("SUMMARY ")), None)
    if done.returncode != 0 or line is None:
        raise SystemExit(
            f"error: {kind} run failed: {(done.stderr or done.stdout).strip().splitlines()[-1:]}"
        )
    summary = json.loads(line[len("SUMMARY ") :])
    with open(Path(summary["run_dir"]) / "metrics" / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    first = next(r for r in rows if int(r["env_steps"]) >= args.warmup)
    last = rows[-1]
    steps = int(last["env_steps"]) - int(first["env_steps"])
    seconds = float(last["wall_s"]) - float(first["wall_s"])
    return {**summary, "env_steps_per_s": steps / seconds}


def main() -> int:
    args = parse_args()
    kinds = (["before"] if args.before is not None else []) + list(args.kinds)
    per_kind: dict[str, list[float]] = {k: [] for k in kinds}
    print("| round | collector | env steps/s | updates | episodes | update (ms) |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as out:
        for r in range(args.rounds):
            for kind in kinds:
                m = one_run(args, kind, out, f"{kind}_{r}")
                per_kind[kind].append(m["env_steps_per_s"])
                print(
                    f"| {r} | {kind} | {m['env_steps_per_s']:.1f} | {m['updates']} | {m['episodes']} | "
                    f"{m['update_ms']:.2f} |",
                    flush=True,
                )
    base = statistics.median(per_kind[kinds[0]])
    for kind, values in per_kind.items():
        med = statistics.median(values)
        print(f"{kind}: median {med:.1f} env steps/s over {len(values)} runs, {med / base:.2f}x {kinds[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
