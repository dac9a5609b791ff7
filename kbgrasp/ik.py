"""Inverse kinematics of the palm site over the seven arm joints, inside joint limits.

mink solves differential IK as a QP with hard joint limits (dm_control's IK ignores
limits, testbed_conventions.md §5). The solve runs on a robot-only model (WAM + hand,
no scene), so the knife's free joint and the scene play no part; the finger joints have
no effect on the palm site and so never move.

A small posture task pulls the redundant DOF toward the seed, so consecutive waypoints of
a path get consecutive (not jumping) solutions.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from kbgrasp.robot import PALM_SITE, arm_qpos_adr, wam_bhand_spec

POSITION_TOL = 5e-4  # [m]
ORIENTATION_TOL = 5e-3  # [rad]
LIMIT_MARGIN = 0.02  # [rad] solutions stay this far inside the joint ranges
_DT = 0.05  # [s] pseudo time step of the differential IK iterations


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray  # (7,) arm joints [rad]
    position_error: float  # [m]
    orientation_error: float  # [rad]
    iterations: int

    @property
    def success(self) -> bool:
        return self.position_error <= POSITION_TOL and self.orientation_error <= ORIENTATION_TOL


@functools.lru_cache(maxsize=1)
def _robot_model() -> mujoco.MjModel:
    return wam_bhand_spec().compile()


class PalmIK:
    """Solve for arm joints that put the palm site at a world pose.

    The world frame is the WAM base frame (the scene puts the robot at the origin).
    """

    def __init__(self, max_iterations: int = 150) -> None:
        self.model = _robot_model()
        self.max_iterations = max_iterations
        self._arm = arm_qpos_adr(self.model)
        self._configuration = mink.Configuration(self.model)
        self._task = mink.FrameTask(PALM_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-4)
        self._posture = mink.PostureTask(self.model, cost=1e-3)
        self._limits = [mink.ConfigurationLimit(self.model, min_distance_from_limits=LIMIT_MARGIN)]

    def solve(self, pos: np.ndarray, quat: np.ndarray, seed: np.ndarray) -> IKResult:
        """Arm joints putting the palm site at ``pos`` [m] with orientation ``quat`` (w, x, y, z).

        Args:
            seed: (7,) arm joints to start from; also the posture the redundancy is pulled to.
        """
        q = self.model.qpos0.copy()
        q[self._arm] = seed
        cfg = self._configuration
        cfg.update(q)
        self._posture.set_target(q)
        target = mink.SE3.from_rotation_and_translation(mink.SO3(np.asarray(quat, float)), np.asarray(pos, float))
        self._task.set_target(target)
        for iteration in range(1, self.max_iterations + 1):
            velocity = mink.solve_ik(cfg, [self._task, self._posture], _DT, "daqp", damping=1e-3, limits=self._limits)
            cfg.integrate_inplace(velocity, _DT)
            error = self._task.compute_error(cfg)
            pos_err, rot_err = float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))
            if pos_err <= POSITION_TOL * 0.2 and rot_err <= ORIENTATION_TOL * 0.2:
                break
        return IKResult(cfg.q[self._arm].copy(), pos_err, rot_err, iteration)

    def palm_pose(self, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: the palm site's world position and quaternion at ``q_arm``."""
        q = self.model.qpos0.copy()
        q[self._arm] = q_arm
        self._configuration.update(q)
        transform = self._configuration.get_transform_frame_to_world(PALM_SITE, "site")
        return transform.translation().copy(), transform.rotation().wxyz.copy()
