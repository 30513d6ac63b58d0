"""Differential-drive control: a commanded world-frame direction and speed become wheel speeds.

The policy says *where to go* (a unit direction in the arena frame) and the speed rule says *how fast*;
this controller turns both into left/right wheel angular speeds, at ``control_hz``, while MuJoCo does the
motion. The robot may drive backwards when the commanded direction is behind it, which saves the ~0.5 s
that a 180 degree turn in place would cost.

Units: m, s, rad, rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from saccl.config import ConfigError, PositiveFloat, check_fields


@dataclass(frozen=True)
class DriveConfig:
    """Heading controller settings."""

    heading_gain_per_s: PositiveFloat = 8.0
    """Proportional turn-rate gain on the heading error, 1/s."""
    max_turn_rate_rad_s: PositiveFloat = 6.0
    """Clip on the commanded body turn rate, rad/s."""
    reverse_enter_rad: float = math.radians(110.0)
    """Drive backwards when |heading error| exceeds this, rad (the target direction is behind the robot)."""
    reverse_exit_rad: float = math.radians(70.0)
    """Switch back to forward when |heading error| falls below this, rad."""
    max_wheel_speed_rad_s: PositiveFloat = 20.0
    """Wheel speed limit (the actuators' ctrlrange), rad/s."""
    control_hz: PositiveFloat = 20.0
    """Controller update rate, Hz; the physics steps in between with held wheel commands."""

    def __post_init__(self) -> None:
        check_fields(self)
        if not 0 < self.reverse_exit_rad <= self.reverse_enter_rad <= math.pi:
            raise ConfigError(
                "need 0 < reverse_exit_rad <= reverse_enter_rad <= pi, got "
                f"{self.reverse_exit_rad} and {self.reverse_enter_rad}",
                path="reverse_enter_rad",
            )


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi) rad."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class DiffDriveController:
    """Heading controller: turn rate proportional to the heading error, forward speed scaled by cos(error)."""

    def __init__(self, config: DriveConfig, wheel_radius_m: float, track_width_m: float) -> None:
        self.config = config
        self.wheel_radius_m = wheel_radius_m
        self.half_track_m = track_width_m / 2.0
        self.reversing = False

    def reset(self) -> None:
        self.reversing = False

    def wheel_speeds(
        self, yaw_rad: float, direction_rad: float | None, speed_m_s: float
    ) -> tuple[float, float]:
        """(left, right) wheel speeds, rad/s, to head along ``direction_rad`` at ``speed_m_s``.

        ``direction_rad=None`` means hold still (zero wheel speeds).
        """
        if direction_rad is None:
            return 0.0, 0.0
        cfg = self.config
        error = wrap_angle(direction_rad - yaw_rad)
        if not self.reversing and abs(error) > cfg.reverse_enter_rad:
            self.reversing = True
        elif self.reversing and abs(error) < cfg.reverse_exit_rad:  # hysteresis against chatter
            self.reversing = False
        sign = 1.0
        if self.reversing:
            error = wrap_angle(error - math.pi)  # steer the robot's back towards the target direction
            sign = -1.0
        turn = max(-cfg.max_turn_rate_rad_s, min(cfg.max_turn_rate_rad_s, cfg.heading_gain_per_s * error))
        forward = sign * speed_m_s * max(0.0, math.cos(error))
        left = (forward - turn * self.half_track_m) / self.wheel_radius_m
        right = (forward + turn * self.half_track_m) / self.wheel_radius_m
        peak = max(abs(left), abs(right))
        if peak > cfg.max_wheel_speed_rad_s:
            # Keep the turn, give up forward speed: heading matters more than pace.
            turn_wheel = turn * self.half_track_m / self.wheel_radius_m
            room = max(0.0, cfg.max_wheel_speed_rad_s - abs(turn_wheel))
            fwd_wheel = max(-room, min(room, forward / self.wheel_radius_m))
            left, right = fwd_wheel - turn_wheel, fwd_wheel + turn_wheel
        return left, right
