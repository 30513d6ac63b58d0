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

from saccl.config import ConfigError, field_doc, load_file, parse_overrides, to_dict  # noqa: E402
from saccl.safeio import (  # noqa: E402
    CliParser,
    check_writable_dir,
    os_error_line,
    pop_invalid_gl_backend,
    user_errors,
)

FLAGS = {  # the shortcut flags, each one config field: its type, range and help come from the field
    "scenario": "scenario",
    "variant": "variant",
    "seed": "seed",
    "episodes": "episodes",
    "out": "out_dir",
    "run-name": "run_name",
    "device": "device",
    "threads": "threads",
    "wall-clock-s": "max_wall_clock_s",
    "target-success": "eval.target_success",
    "record-every": "log.record_every",
    "collector": "collector.kind",
    "num-workers": "collector.num_workers",
    "ray-address": "collector.address",
}
NOT_WITH_RESUME = ("scenario", "variant", "seed", "out", "run-name")


def _help(field: str) -> str:
    """The field's first sentence and its default: the flag says no more than the config does."""
    from saccl.training.config import TrainConfig

    value = TrainConfig()
    for part in field.split("."):
        value = getattr(value, part)
    first = field_doc(TrainConfig, field).split(". ")[0].rstrip(".")
    return f"{first} (default {value}; --set {field}=...)".replace("%", "%%")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Config reference: docs/training.md",
    )
    p.add_argument("--config", type=Path, help="YAML/JSON file with (nested) TrainConfig overrides")
    for flag, field in FLAGS.items():
        p.add_argument(f"--{flag}", dest=field, metavar=field.split(".")[-1].upper(), help=_help(field))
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
    """The run's config: the file, then the flags and ``--set`` overrides, each checked by the field it sets."""
    from saccl.training import load_run_config, make_config

    flags = {f: getattr(args, f) for f in FLAGS.values() if getattr(args, f) is not None}
    if flags.get("eval.target_success", "").lower() == "none":
        flags["eval.target_success"] = "null"  # 'none' disables the early stop, as the help says
    overrides = {**parse_overrides(f"{k}={v}" for k, v in flags.items()), **parse_overrides(args.overrides)}
    if args.resume is not None:
        used = [f"--{f}" for f in NOT_WITH_RESUME if FLAGS[f] in flags] + (
            ["--config"] if args.config else []
        )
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
        print(f"error: {os_error_line(err)}", file=sys.stderr)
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
