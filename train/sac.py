#!/usr/bin/env python
"""Train SACCL (or an ablation variant) on the radiation-source search task.

    python train/sac.py --scenario fixed                      # the paper's method, default budget
    python train/sac.py --scenario fixed --variant sac_cl --seed 1
    python train/sac.py --config my.yaml --set sac.actor_lr=1e-3 --set eval.every_episodes=50
    python train/sac.py --resume runs/fixed__saccl__0__20261213-101500 [--episodes 10000]
    python train/sac.py --print-config --variant sac_lstm     # the resolved config, as YAML

Every setting lives in ``saccl.training.TrainConfig`` (``docs/training.md`` lists them); flags and
``--set key=value`` only override it. Bad keys or values, and missing or corrupt checkpoints, end with a
one-line error and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.config import ConfigError, load_file, parse_overrides, to_dict  # noqa: E402
from saccl.safeio import (  # noqa: E402
    CliParser,
    check_writable_dir,
    float_in,
    int_in,
    pop_invalid_gl_backend,
    user_errors,
)

FLAG_FIELDS = {  # CLI flag -> config field
    "scenario": "scenario",
    "variant": "variant",
    "seed": "seed",
    "episodes": "episodes",
    "out": "out_dir",
    "run_name": "run_name",
    "device": "device",
    "threads": "threads",
    "wall_clock_s": "max_wall_clock_s",
    "target_success": "eval.target_success",
    "record_every": "log.record_every",
    "collector": "collector.kind",
    "num_workers": "collector.num_workers",
    "ray_address": "collector.address",
}
NOT_WITH_RESUME = ("scenario", "variant", "seed", "out", "run_name", "config")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Config reference: docs/training.md",
    )
    p.add_argument("--config", type=Path, help="YAML/JSON file with (nested) TrainConfig overrides")
    p.add_argument("--scenario", help="built-in scenario (free, fixed, unknown) or a scenario file")
    p.add_argument("--variant", help="sac | sac_cl | sac_lstm | saccl | saccl_belief (default) | custom")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1))
    p.add_argument("--episodes", type=int_in(1), help="episode budget (default 3000)")
    p.add_argument("--out", help="parent directory of run directories (default runs/)")
    p.add_argument("--run-name", dest="run_name", help="run directory name instead of the generated one")
    p.add_argument("--device", help="cpu (default) or cuda[:N]")
    p.add_argument(
        "--threads", type=int_in(1, 1024), help="torch.set_num_threads (default 1; 2 only on an idle machine)"
    )
    p.add_argument(
        "--wall-clock-s", dest="wall_clock_s", type=float_in(1e-3, 1e9), help="stop after this many seconds"
    )
    p.add_argument(
        "--target-success",
        dest="target_success",
        help="early-stop at this validation success rate (default 1.0: a perfect validation; 'none' to disable)",
    )
    p.add_argument(
        "--record-every",
        dest="record_every",
        type=int_in(0),
        metavar="N",
        help="record every N-th training episode to RUN_DIR/recordings/*.rrd (default 0 = off)",
    )
    p.add_argument(
        "--collector",
        choices=("process", "local", "ray"),
        help="who steps the env: a collector process (default), this process (local) or Ray workers",
    )
    p.add_argument(
        "--num-workers", dest="num_workers", type=int_in(1, 1024), help="Ray env workers (default 2)"
    )
    p.add_argument("--ray-address", dest="ray_address", help="Ray cluster to join (default: a local Ray)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="dotted override, e.g. --set sac.actor_lr=1e-3 (repeatable)",
    )
    p.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue a run from its newest checkpoint")
    p.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    return p.parse_args(argv)


def build_config(args: argparse.Namespace):
    from saccl.training import load_run_config, make_config

    overrides = parse_overrides(args.overrides)
    for flag, field in FLAG_FIELDS.items():
        value = getattr(args, flag)
        if value is None:
            continue
        if flag == "target_success":
            try:
                value = None if str(value).lower() in ("none", "null") else float(value)
            except ValueError:
                raise ConfigError(f"--target-success: expected a number or 'none', got {value!r}") from None
        overrides[field] = value
    if args.resume is not None:
        used = [f"--{f.replace('_', '-')}" for f in NOT_WITH_RESUME if getattr(args, f, None) is not None]
        if used:
            raise ConfigError(
                f"{', '.join(used)} cannot be combined with --resume (the run keeps its own config)"
            )
        return load_run_config(args.resume, overrides)
    base = load_file(args.config) if args.config is not None else None
    variant = overrides.pop("variant", None)
    try:
        return make_config(base, overrides, variant=variant)
    except ConfigError as err:
        raise (err.in_file(args.config) if args.config is not None and not err.source else err) from None


def print_summary(summary: dict) -> None:
    ev = summary["final_eval"]
    lines = [
        f"run:        {summary['run_dir']}",
        f"stopped:    {summary['stop_reason']} after {summary['episodes']} episodes, {summary['env_steps']} env steps, "
        f"{summary['updates']} updates, {summary['wall_clock_s'] / 60:.1f} min",
    ]
    if ev is None:
        lines.append("validation: none yet (stopped before the first one)")
    else:
        lines.append(
            f"validation: success {ev['success_rate']:.3f} on {ev['n_cases']} cases, final error "
            f"{ev['mean_error_m']:.2f} m, {ev['mean_steps']:.1f} steps, path {ev['mean_path_length_m']:.1f} m "
            f"(episode {ev['episode']})"
        )
    if summary.get("best_eval"):
        b = summary["best_eval"]
        lines.append(f"best:       success {b['success_rate']:.3f} at episode {b['episode']}")
    target = summary["target_success"]
    if target is not None:
        lines.append(f"target:     {target:g} {'reached' if summary['reached_target'] else 'not reached'}")
    lines.append(f"curriculum: {summary['curriculum']['stage']}")
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except SystemExit as done:  # --help, or a usage error (already printed as one line)
        return int(done.code or 0)
    gl_problem = pop_invalid_gl_backend()  # before anything imports mujoco
    from saccl.training import train
    from saccl.training.workers import WorkerError

    thread_errors: list[BaseException] = []
    # TensorBoard writes from a thread of its own: on a full disk it would print a traceback there; the
    # main thread's next write fails too and names its file, so keep the thread's error for the end.
    default_hook = threading.excepthook

    def keep_os_errors(hook: threading.ExceptHookArgs) -> None:
        if isinstance(hook.exc_value, OSError):
            thread_errors.append(hook.exc_value)
        else:  # a bug in a thread is still reported in full
            default_hook(hook)

    threading.excepthook = keep_os_errors

    try:
        cfg = build_config(args)
        if args.print_config:
            print(yaml.safe_dump(to_dict(cfg), sort_keys=False), end="")
            return 0
        renders = cfg.log.record_every and cfg.log.record_frames_every  # only recorded frames render
        if gl_problem and renders:
            raise ConfigError(gl_problem, "--record-every")
        if renders:  # no GL context: one line now, before the run folder exists
            from saccl.sim.rendering import check_rendering

            check_rendering()
        check_writable_dir(args.resume if args.resume is not None else Path(cfg.out_dir), "--out")
        summary = train(cfg, resume=args.resume)
    except user_errors() as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the disk, mid-run (a checkpoint's own failures are CheckpointErrors)
        print(f"error: {err.filename or 'I/O'}: {err.strerror or err}", file=sys.stderr)
        return 2
    except WorkerError as err:  # a background process failed or died (not bad input): the checkpoints stay
        print(f"error: {err}; resume with --resume RUN_DIR", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted; resume with --resume RUN_DIR (from the newest checkpoint)", file=sys.stderr)
        return 130
    print_summary(summary)
    print(f"summary:    {Path(summary['run_dir']) / 'summary.json'}")
    for err in thread_errors:  # the run itself finished; say what the background writer lost
        print(f"warning: a background writer (TensorBoard) failed: {str(err)[:200]}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
