"""Write test sets: the paper's three shipped protocols, or one from any scenario and a seed.

    python eval/make_testset.py --paper                    # (re)writes eval/testsets/{free,fixed,unknown}.json
    python eval/make_testset.py --sites                    # (re)writes eval/testsets/{sites_obstacles,sites_snr}.json
    python eval/make_testset.py --world                    # (re)writes eval/testsets/world_*.json
    python eval/make_testset.py --multi                    # (re)writes eval/testsets/multi_*.json
    python eval/make_testset.py --scenario fixed --n 50 --seed 7 --out my_fixed.json \\
        --set source.intensity_cpm=[3000,8000] --set min_start_source_distance_m=5
    python eval/make_testset.py --scenario unknown --seed 1 --out mu.json \\
        --group mu_low:40:unknown_obstacles.mu_per_m=10 --group mu_high:40:unknown_obstacles.mu_per_m=20

``--set`` overrides apply to every group; a ``--group LABEL:N[:KEY=VALUE;KEY=VALUE...]`` adds a subgroup
with its own overrides. Scenario fields and ranges: docs/scenarios.md; file format: docs/evaluation.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import CliParser, check_writable_dir, int_in, pop_invalid_gl_backend, user_errors  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--paper", action="store_true", help="write the three shipped protocols into --out-dir")
    p.add_argument(
        "--sites",
        action="store_true",
        help="write the sites' shipped sets (sites_obstacles, sites_snr) into --out-dir",
    )
    p.add_argument(
        "--world",
        action="store_true",
        help="write the world family's shipped sets (world_6m, ..., world_rooms) into --out-dir",
    )
    p.add_argument(
        "--multi",
        action="store_true",
        help="write the several-source sets (multi_free, multi_fixed, multi_unknown) into --out-dir",
    )
    p.add_argument(
        "--out-dir",
        type=Path,
        default=None,
        help="with --paper/--sites/--world/--multi: folder (default eval/testsets)",
    )
    p.add_argument("--scenario", help="built-in scenario name or scenario file")
    p.add_argument("--name", help="test-set name (default: the scenario's name)")
    p.add_argument(
        "--n", type=int_in(1, 100_000), default=None, help="cases when no --group is given (default 100)"
    )
    p.add_argument("--seed", type=int_in(0, 2**63 - 1), default=None, help="(default 0)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override (repeatable)"
    )
    p.add_argument(
        "--group", action="append", default=[], metavar="LABEL:N[:K=V;K=V]", help="a subgroup (repeatable)"
    )
    p.add_argument("--description", default="")
    p.add_argument("--out", type=Path, help="output .json")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    pop_invalid_gl_backend()  # nothing here renders: a bad MUJOCO_GL must not stop the import of mujoco
    try:
        args = parse_args(argv)
    except SystemExit as done:  # --help, or a usage error (already printed as one line)
        return int(done.code or 0)
    from saccl.config import ConfigError, parse_overrides
    from saccl.task.testset import (
        MULTI_TESTSETS,
        PAPER_TESTSETS,
        SITES_TESTSETS,
        WORLD_TESTSETS,
        GroupSpec,
        generate_testset,
        save_testset,
        shipped_testset,
        shipped_testsets_dir,
    )

    shipped_sets = args.paper or args.sites or args.world or args.multi
    own = [
        f
        for f, v in (
            ("--scenario", args.scenario),
            ("--name", args.name),
            ("--n", args.n),
            ("--seed", args.seed),
            ("--set", args.set),
            ("--group", args.group),
            ("--description", args.description),
            ("--out", args.out),
        )
        if v not in (None, [], "")
    ]
    try:
        if shipped_sets and own:
            raise ConfigError(
                "not with --paper/--sites/--world/--multi, which write the shipped sets as they are defined "
                "(use --out-dir for another folder)",
                own[0],
            )
        if args.out_dir is not None and not shipped_sets:
            raise ConfigError(
                "only with --paper/--sites/--world/--multi (one set goes to --out)", "--out-dir"
            )
        if shipped_sets:
            out_dir = args.out_dir or shipped_testsets_dir()
            check_writable_dir(out_dir, "--out-dir")
            names = [
                *(PAPER_TESTSETS if args.paper else ()),
                *(SITES_TESTSETS if args.sites else ()),
                *(WORLD_TESTSETS if args.world else ()),
                *(MULTI_TESTSETS if args.multi else ()),
            ]
            for name in names:
                path = save_testset(shipped_testset(name), out_dir / f"{name}.json")
                print(f"wrote {path}")
            return 0
        if not args.scenario or not args.out:
            print("error: give --paper, --sites, --world, --multi, or --scenario and --out", file=sys.stderr)
            return 2
        if args.out.is_dir():
            raise ConfigError(f"{args.out} is a folder; give the .json file to write", "--out")
        check_writable_dir(args.out.parent, "--out")
        common = parse_overrides(args.set)
        groups = []
        for text in args.group:
            label, _, rest = text.partition(":")
            n_text, _, over = rest.partition(":")
            if not label or not n_text.isdigit():
                raise ConfigError(f"expected LABEL:N[:KEY=VALUE;...], got {text!r}", "--group")
            if not 1 <= int(n_text) <= 100_000:
                raise ConfigError(f"{text!r}: N must be in [1, 100000], got {n_text}", "--group")
            extra = parse_overrides([o for o in over.split(";") if o.strip()])
            groups.append(GroupSpec(label, int(n_text), args.scenario, {**common, **extra}))
        if groups and args.n is not None:
            raise ConfigError("not with --group, whose LABEL:N gives each group's cases", "--n")
        if not groups:
            groups = [GroupSpec("all", args.n or 100, args.scenario, common)]
        name = args.name or groups[0].resolved().name
        ts = generate_testset(name, groups, args.seed or 0, description=args.description)
        print(f"wrote {save_testset(ts, args.out)} ({len(ts)} cases, groups {', '.join(ts.groups)})")
    except (*user_errors(), ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
