"""Why the robot's wheels are spheres: the turn rate of sphere and cylinder wheels against the ideal.

    python bench/bench_wheels.py [--wheel-speed 8] [--seconds 3]

Each case holds the two wheel speeds (rad/s) on the bare world (no controller), lets the robot settle
for 1 s, then measures its mean yaw rate over ``--seconds`` s against the rolling-without-slip ideal
``r (w_right - w_left) / track`` (r 0.08 m, track 0.34 m; assets/mjcf/robot.xml). The cylinder variant
changes only the two wheel geoms (radius 0.08 m, half-width 0.02 m, the same 0.5 kg); a cylinder touches
the floor along its edge at two points, and its scrub shows as a turn rate under the ideal.
"""

from __future__ import annotations

import argparse
import math
import platform

import mujoco

from saccl.safeio import CliParser, float_in, run_cli
from saccl.sim.world import ROBOT_PREFIX, World

RADIUS_M, TRACK_M = 0.08, 0.34
TURNS = {"spin": (-1.0, 1.0), "tight arc": (0.0, 1.0), "arc": (0.5, 1.0), "wide arc": (0.8, 1.0)}
"""Wheel speeds (left, right) as fractions of ``--wheel-speed``."""


class CylinderWheels(World):
    """The same world with cylinder wheels, their axis along the wheel hinge (y)."""

    @staticmethod
    def _compose(*args) -> mujoco.MjSpec:
        spec = World._compose(*args)
        for side in ("left", "right"):
            g = spec.geom(f"{ROBOT_PREFIX}{side}_wheel")
            g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [RADIUS_M, 0.02, 0.0]
            g.quat = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]  # z onto y
        return spec


def yaw_rate_ratio(world: World, left: float, right: float, seconds: float) -> float:
    """Measured over ideal yaw rate, with both wheels held at ``left``/``right`` rad/s."""
    world.set_robot_pose(5.0, 5.0, 0.0)
    world.set_wheel_speeds(left, right)
    dt = world.model.opt.timestep
    world.step(round(1.0 / dt))
    yaw, turned = world.robot_pose()[2], 0.0
    for _ in range(round(seconds / dt)):
        world.step()
        new = world.robot_pose()[2]
        turned += math.remainder(new - yaw, math.tau)
        yaw = new
    return (turned / seconds) / (RADIUS_M * (right - left) / TRACK_M)


def main(argv: list[str] | None = None) -> int:
    parser = CliParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--wheel-speed", type=float_in(0.5, 20.0), default=8.0, help="rad/s (default 8)")
    parser.add_argument(
        "--seconds", type=float_in(0.5, 60.0), default=3.0, help="measured span, s (default 3)"
    )
    args = parser.parse_args(argv)
    worlds = {
        "sphere": World((10.0, 10.0), obstacle_slots=0),
        "cylinder": CylinderWheels((10.0, 10.0), obstacle_slots=0),
    }
    print(f"# mujoco {mujoco.__version__}, {platform.processor() or platform.machine()}")
    print(f"# yaw rate over the ideal, wheels at {args.wheel_speed} rad/s")
    print("| turn (left, right) | " + " | ".join(worlds) + " |")
    print("|---|" + "---|" * len(worlds))
    for name, (fl, fr) in TURNS.items():
        w = args.wheel_speed
        ratios = [yaw_rate_ratio(world, fl * w, fr * w, args.seconds) for world in worlds.values()]
        print(f"| {name} ({fl:g}, {fr:g}) | " + " | ".join(f"{r:.3f}" for r in ratios) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
