#!/usr/bin/env python
"""Time to success: validation success over wall time, and the shipped test set's score at fixed wall times.

    python bench/time_to_success.py                          # the default run on fixed, seeds 0 1 2, 30 min each
    python bench/time_to_success.py --seeds 0 1 2 --wall-clock-s 540 --set sac.batch_size=256
    python bench/time_to_success.py --analyze runs/tts/fixed__saccl__0 runs/tts/fixed__saccl__1   # no training

Each seed is one ``train/sac.py`` run (1 torch thread per process, the default early stop on a perfect
validation, a wall-clock limit), at most ``--parallel`` at a time (default 1: a run's learner, collector and
validator processes keep the 2 cores of the development machine busy). Afterwards every run's
``metrics/eval.csv`` and ``metrics/episodes.csv`` are read; the time to a level is the run's wall clock
(training, evaluations and checkpoints, as the user waits for them) at the end of the first validation
that reached it (``done_wall_s``, when the learner got a background validation's result). The table gives
each seed and the median and range over seeds; a seed that never reached a level counts as "not reached"
and the median is then reported only if more than half reached it.

The second table is the one that counts: the policy a user holds after 4 / 8 / 15 / 30 minutes (the last
validated snapshot, ``RUN_DIR/snapshots/``, whose validation ended by then; the final policy if the run
stopped earlier) scored on the scenario's shipped test set (``eval/testsets/<scenario>.json``), which no
run sees. Scores are cached in ``RUN_DIR/test_scores.json``.
"""

from __future__ import annotations

import csv
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout
from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[1]
LEVELS = (0.90, 0.95)
TEST_AT_MIN = (4, 8, 15, 30)


def _read(run_dir: Path, name: str) -> list[dict]:
    with open(run_dir / "metrics" / f"{name}.csv", newline="") as f:
        return list(csv.DictReader(f))


def validations(run_dir: Path) -> list[dict]:
    """Each validation of a run: episode, env steps, success rate and the wall clock (s) at its end."""
    walls = {int(r["episode"]): float(r["wall_s"]) for r in _read(run_dir, "episodes")}
    return [
        {
            "episode": int(r["episode"]),
            "env_steps": int(r["env_steps"]),
            "success_rate": float(r["success_rate"]),
            # a background validation's end was logged (done_wall_s); older runs validated in the foreground
            "wall_s": float(r["done_wall_s"])
            if r.get("done_wall_s")
            else walls.get(int(r["episode"]), float("nan")) + float(r["eval_s"]),
        }
        for r in _read(run_dir, "eval")
    ]


def first_reach(run_dir: Path, level: float) -> dict | None:
    """Episode, env steps and wall time (s) at the end of the first validation with success >= level."""
    return next((v for v in validations(run_dir) if v["success_rate"] >= level - 1e-12), None)


def success_at(run_dir: Path, minutes: float) -> float | None:
    """Validation success of the last validation that ended within ``minutes`` of wall clock."""
    done = [v["success_rate"] for v in validations(run_dir) if v["wall_s"] <= 60.0 * minutes]
    return done[-1] if done else None


def run_summary(run_dir: Path) -> dict:
    evals = validations(run_dir)
    eps = _read(run_dir, "episodes")
    return {
        "episodes": int(eps[-1]["episode"]) if eps else 0,
        "wall_s": float(eps[-1]["wall_s"]) if eps else 0.0,
        "best": max((v["success_rate"] for v in evals), default=float("nan")),
        "last": evals[-1]["success_rate"] if evals else float("nan"),
    }


def snapshot_at(run_dir: Path, minutes: float, wall_s: float) -> Path | None:
    """The policy a user holds at ``minutes`` of wall clock in a run of ``wall_s`` seconds: the last
    validated snapshot by then (the final policy when the run had already ended), or None before the first
    validation."""
    if wall_s <= 60.0 * minutes and (run_dir / "policy.pt").exists():
        return run_dir / "policy.pt"
    by_episode = {v["episode"]: v for v in validations(run_dir)}
    best = None
    for snap in sorted((run_dir / "snapshots").glob("policy_ep*.pt")):
        v = by_episode.get(int(snap.stem.removeprefix("policy_ep")))
        if v is not None and v["wall_s"] <= 60.0 * minutes:
            best = snap
    return best


def test_scores(run_dir: Path, scenario: str, at_min: tuple[float, ...] = TEST_AT_MIN) -> dict[str, dict]:
    """Shipped test-set metrics of the policy held at each wall time (cached in the run directory, per
    policy file and modification time: a resumed run rewrites policy.pt)."""
    import json

    from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy, set_single_thread
    from saccl.task.testset import load_testset

    set_single_thread()  # as eval/evaluate.py: the same numbers as a user's evaluation of that policy

    cache_file = run_dir / "test_scores.json"
    cache = json.loads(cache_file.read_text()) if cache_file.exists() else {}
    testset = load_testset(scenario)
    wall_s = run_summary(run_dir)["wall_s"]
    out = {}
    for m in at_min:
        snap = snapshot_at(run_dir, m, wall_s)
        if snap is None or wall_s < 60.0 * m * 0.98 and snap.name != "policy.pt":
            continue  # the run is shorter than m and did not end early: no policy "at m minutes"
        key = f"{snap.name}@{snap.stat().st_mtime_ns}"
        if key not in cache:
            result = evaluate(load_policy(snap), testset, EvalConfig(progress=False, keep_paths=False))
            cache[key] = {k: v for k, v in result.summary()[0].row().items() if k != "group"}
            cache_file.write_text(json.dumps(cache, indent=1))
        out[f"{m:g}"] = {"policy": snap.name, **cache[key]}
    return out


def test_report(runs: list[Path], scenario: str, at_min: tuple[float, ...] = TEST_AT_MIN) -> None:
    print(
        f"\nShipped `{scenario}` test set (100 cases): success / mean steps of the policy held at each wall time"
    )
    print("| run | " + " | ".join(f"at {m:g} min" for m in at_min) + " |")
    print("|---|" + "---|" * len(at_min))
    per_min: dict[str, list[float]] = {f"{m:g}": [] for m in at_min}
    for run in runs:
        scores = test_scores(run, scenario, at_min)
        cells = []
        for m in at_min:
            r = scores.get(f"{m:g}")
            cells.append("-" if r is None else f"{100 * r['success_rate']:.0f}% / {r['mean_steps']:.0f}")
            if r is not None:
                per_min[f"{m:g}"].append(r["success_rate"])
        print(f"| {run.name} | " + " | ".join(cells) + " |")
    for key, vals in per_min.items():
        if vals:
            print(
                f"at {key} min: {len(vals)} runs, min {min(vals):.2f}, median {statistics.median(vals):.2f}, max {max(vals):.2f}"
            )


def launch(args, seed: int, out: Path) -> tuple[subprocess.Popen, Path]:
    name = f"{args.scenario}__{args.variant or 'default'}__{seed}"
    cmd = [
        sys.executable,
        str(ROOT / "train" / "sac.py"),
        "--scenario",
        args.scenario,
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--run-name",
        name,
        "--wall-clock-s",
        str(args.wall_clock_s),
        "--threads",
        "1",
        "--set",
        "log.progress=false",
    ]
    if args.variant:
        cmd += ["--variant", args.variant]
    for s in args.set:
        cmd += ["--set", s]
    log = open(out / f"{name}.log", "w")
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), out / name


def fmt_min(s: float) -> str:
    return f"{s / 60:.1f}"


def report(runs: list[Path], at_min: tuple[float, ...] = (4, 8, 15)) -> None:
    print(
        "| run | "
        + " | ".join(f"{int(lv * 100)}%: episode / env steps / min" for lv in LEVELS)
        + "".join(f" | at {m:g} min" for m in at_min)
        + " | best | last | episodes | min |"
    )
    print("|---|" + "---|" * len(LEVELS) + "---|" * len(at_min) + "---|---|---|---|")
    reached: dict[float, list[dict | None]] = {lv: [] for lv in LEVELS}
    for run in runs:
        cells = []
        for lv in LEVELS:
            r = first_reach(run, lv)
            reached[lv].append(r)
            cells.append(
                "not reached" if r is None else f"{r['episode']} / {r['env_steps']} / {fmt_min(r['wall_s'])}"
            )
        s = run_summary(run)
        for m in at_min:
            v = success_at(run, m) if s["wall_s"] >= 60.0 * m * 0.98 else None  # "-": the run was shorter
            cells.append("-" if v is None else f"{v:.2f}")
        print(
            f"| {run.name} | "
            + " | ".join(cells)
            + f" | {s['best']:.2f} | {s['last']:.2f} | {s['episodes']} | {fmt_min(s['wall_s'])} |"
        )
    for lv in LEVELS:
        got = [r for r in reached[lv] if r is not None]
        n = len(reached[lv])
        if len(got) * 2 > n:
            # a run that did not reach the level is slower than any that did: sort it last
            key = [r["wall_s"] if r else float("inf") for r in reached[lv]]
            eps = [r["episode"] if r else float("inf") for r in reached[lv]]
            med_t, med_e = statistics.median(key), statistics.median(eps)
            rng_t = f"{fmt_min(min(r['wall_s'] for r in got))}-{fmt_min(max(r['wall_s'] for r in got))}"
            rng_e = f"{min(r['episode'] for r in got)}-{max(r['episode'] for r in got)}"
            print(
                f"{int(lv * 100)}%: reached by {len(got)}/{n}; median {fmt_min(med_t)} min (range {rng_t}), "
                f"median {med_e:.0f} episodes (range {rng_e})"
            )
        else:
            print(f"{int(lv * 100)}%: reached by {len(got)}/{n}; no median")


def main(argv: list[str] | None = None) -> int:
    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="fixed")
    p.add_argument("--seeds", type=int_in(0), nargs="+", default=[0, 1, 2])
    p.add_argument(
        "--parallel", type=int_in(1), default=1, help="runs at a time (default 1: a run keeps 2 cores busy)"
    )
    p.add_argument(
        "--wall-clock-s", type=float_in(0.0, 1e12), default=1800.0, help="limit per run, s (default 1800)"
    )
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "tts", help="parent of the run dirs")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config overrides")
    p.add_argument("--variant", default=None, help="training variant (default: train/sac.py's default)")
    p.add_argument("--analyze", type=Path, nargs="+", default=None, help="only report on these run dirs")
    args = p.parse_args(argv)
    from saccl.safeio import check_writable_dir

    if not args.analyze:
        check_writable_dir(args.out, "--out")  # before any run starts
    if args.analyze:
        report(args.analyze)
        test_report(args.analyze, args.scenario)
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    pending, running, done = list(args.seeds), [], []
    t0 = time.perf_counter()
    while pending or running:
        while pending and len(running) < args.parallel:
            seed = pending.pop(0)
            proc, run = launch(args, seed, args.out)
            print(f"started seed {seed}: {run}", flush=True)
            running.append((proc, run))
        time.sleep(5)
        for proc, run in list(running):
            if proc.poll() is not None:
                running.remove((proc, run))
                done.append(run)
                print(
                    f"finished {run.name} (exit {proc.returncode}) at {fmt_min(time.perf_counter() - t0)} min",
                    flush=True,
                )
                if proc.returncode != 0:
                    print(f"  see {args.out / (run.name + '.log')}", flush=True)
    report(sorted(done))
    test_report(sorted(done), args.scenario)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
