"""Arm motions: straight palm paths solved by IK and played back with min-jerk timing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kbgrasp.sim.ik import PalmIK


def min_jerk(s: np.ndarray | float) -> np.ndarray:
    """Min-jerk time scaling: 0 -> 1 with zero velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


@dataclass(frozen=True)
class JointPath:
    """Joint waypoints (K, 7) at evenly spaced path parameters, played over ``duration`` [s]."""

    waypoints: np.ndarray
    duration: float

    def at(self, t: float) -> np.ndarray:
        """Joint targets at time ``t`` [s] since the start of the path."""
        s = min(max(t / self.duration, 0.0), 1.0)  # min_jerk on a float, without numpy's scalar overhead
        u = s**3 * (10 - 15 * s + 6 * s**2) * (len(self.waypoints) - 1)
        i = min(int(u), len(self.waypoints) - 2)
        frac = u - i
        return (1 - frac) * self.waypoints[i] + frac * self.waypoints[i + 1]

    @property
    def end(self) -> np.ndarray:
        return self.waypoints[-1]


class PathError(RuntimeError):
    """IK found no solution along a path (unreachable or at a joint limit)."""


def straight_path(
    ik: PalmIK,
    start_q: np.ndarray,
    start_pos: np.ndarray,
    end_pos: np.ndarray,
    quat: np.ndarray,
    duration: float,
    step: float = 0.02,
    max_joint_jump: float = 0.3,
) -> JointPath:
    """A palm path along the straight line start -> end at fixed orientation.

    IK runs at points ``step`` [m] apart, each seeded with the previous solution.

    Raises:
        PathError: a waypoint has no IK solution, or two waypoints are more than
            ``max_joint_jump`` [rad] apart in some joint (a flip of the redundant DOF).
    """
    n = max(2, int(np.ceil(np.linalg.norm(np.subtract(end_pos, start_pos)) / step)) + 1)
    waypoints = [np.asarray(start_q, float)]
    for u in np.linspace(0.0, 1.0, n)[1:]:
        pos = (1 - u) * np.asarray(start_pos) + u * np.asarray(end_pos)
        result = ik.solve(pos, quat, waypoints[-1])
        if not result.success:
            raise PathError(f"no IK solution at {np.round(pos, 3).tolist()} "
                            f"(error {result.position_error * 1000:.1f} mm, {np.degrees(result.orientation_error):.1f} deg)")
        if np.max(np.abs(result.q - waypoints[-1])) > max_joint_jump:
            raise PathError(f"IK solution jumps {np.max(np.abs(result.q - waypoints[-1])):.2f} rad between waypoints")
        waypoints.append(result.q)
    return JointPath(np.array(waypoints), duration)
