"""Inverse kinematics of the palm site over the seven arm joints, inside joint limits.

mink solves differential IK as a QP with hard joint limits (dm_control's IK ignores
limits, models/README.md, "Inverse kinematics: why mink"). The solve runs on a robot-only model (WAM + hand,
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

from kbgrasp.robot.spec import PALM_SITE, arm_qpos_adr, wam_bhand_spec

POSITION_TOL = 5e-4  # [m]
ORIENTATION_TOL = 5e-3  # [rad]
LIMIT_MARGIN = 0.02  # [rad] solutions stay this far inside the joint ranges
_DT = 0.05  # [s] pseudo time step of the differential IK iterations
STALL_WINDOW = 10  # iterations: a solve whose error fell by less than STALL_FRACTION over this many stops
STALL_FRACTION = 1e-3
GOOD_MARGIN = 0.3  # [rad] solve_best stops at the first solution this far inside every limit
_WRIST_SEEDS = ((0.0, 0.0), (0.0, 1.57), (0.0, -1.57), (1.0, 0.0), (-1.0, 0.0), (0.0, 2.9), (0.0, -2.9),
                (-1.57, 1.57), (-1.57, -1.57))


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
        self._arm_joints = np.array([self.model.joint(f"j{i}").id for i in range(1, 8)])
        self._palm_site = self.model.site(PALM_SITE).id
        self._dof = np.array([self.model.joint(f"j{i}").dofadr[0] for i in range(1, 8)])
        self._configuration = mink.Configuration(self.model)
        self._task = mink.FrameTask(PALM_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-4)
        self._posture = mink.PostureTask(self.model, cost=1e-3)
        self._limits = [mink.ConfigurationLimit(self.model, min_distance_from_limits=LIMIT_MARGIN)]
        self._jac = np.zeros((6, self.model.nv))  # nudge's palm Jacobian, rows: position, rotation
        self._twist = np.zeros(6)
        self._damping = 1e-6 * np.eye(6)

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
        history: list[float] = []  # position error + orientation error x 0.1 m/rad, per iteration
        for iteration in range(1, self.max_iterations + 1):
            velocity = mink.solve_ik(cfg, [self._task, self._posture], _DT, "daqp", damping=1e-3, limits=self._limits)
            cfg.integrate_inplace(velocity, _DT)
            error = self._task.compute_error(cfg)
            pos_err, rot_err = float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))
            if pos_err <= POSITION_TOL * 0.2 and rot_err <= ORIENTATION_TOL * 0.2:
                break
            # Stuck (a joint limit in the way, or converged as far as the damping lets it):
            # the iterations left would only repeat this error (models/README.md, "Inverse kinematics").
            history.append(pos_err + 0.1 * rot_err)
            if len(history) > STALL_WINDOW and history[-STALL_WINDOW - 1] - history[-1] <= STALL_FRACTION * history[-STALL_WINDOW - 1]:
                break
        return IKResult(cfg.q[self._arm].copy(), pos_err, rot_err, iteration)

    def joint_margin(self, q_arm: np.ndarray) -> float:
        """[rad] the smallest distance of any arm joint to its range's ends."""
        low, high = self.model.jnt_range[self._arm_joints].T
        return float(np.min(np.minimum(q_arm - low, high - q_arm)))

    def solve_best(self, pos: np.ndarray, quat: np.ndarray) -> IKResult:
        """The solution farthest from the joint limits over a fixed set of seeds.

        Seeds: the ``home`` posture with J1 turned toward the target, combined with wrist
        rolls (J7) and wrist yaws (J5) that cover the hand's roll about the approach axis.
        Deterministic: the same target always gives the same answer.
        """
        home = self.model.key_qpos[self.model.key("home").id][self._arm]
        best, best_margin = None, -np.inf
        for j5, j7 in _WRIST_SEEDS:
            seed = home.copy()
            seed[0] = np.arctan2(pos[1], pos[0])
            seed[4], seed[6] = j5, j7
            result = self.solve(pos, quat, seed)
            if not result.success:
                if best is None or (not best.success and result.position_error < best.position_error):
                    best = result
                continue
            margin = self.joint_margin(result.q)
            if margin > best_margin:
                best, best_margin = result, margin
            if margin > GOOD_MARGIN:
                break
        return best

    def nudge(self, q_arm: np.ndarray, dpos: np.ndarray) -> np.ndarray:
        """Arm joints that move the palm by a small ``dpos`` [m] (world), orientation held.

        One damped least-squares step on the palm Jacobian: for force loops that shift the
        target a little every control update, where a full solve would be wasted.
        """
        data = self._configuration.data
        data.qpos[:] = self.model.qpos0
        data.qpos[self._arm] = q_arm
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_comPos(self.model, data)
        full = self._jac
        mujoco.mj_jacSite(self.model, data, full[:3], full[3:], self._palm_site)
        jac = full[:, self._dof]  # world-aligned
        twist = self._twist
        twist[:3] = dpos
        dq = jac.T @ np.linalg.solve(jac @ jac.T + self._damping, twist)
        return q_arm + dq

    def palm_pose(self, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: the palm site's world position and quaternion at ``q_arm``."""
        q = self.model.qpos0.copy()
        q[self._arm] = q_arm
        self._configuration.update(q)
        transform = self._configuration.get_transform_frame_to_world(PALM_SITE, "site")
        return transform.translation().copy(), transform.rotation().wxyz.copy()
