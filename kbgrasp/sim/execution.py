"""Execute a grasp on a knife in the scene and test what the task needs.

A trial runs these stages (each can fail with a reason):

1. ``reach``: IK puts the palm at the pre-grasp pose, ``approach_distance`` back along the
   approach; the arm starts there at rest with the fingers preshaped.
2. ``approach``: the palm moves straight to the grasp pose.
3. ``close``: each finger closes at its speed until its strain gauge reaches its target or
   it stalls (:class:`kbgrasp.robot.hand.BarrettHandController`), then the grip settles.
4. the protocol's stages (:mod:`kbgrasp.sim.protocols`): lift out of the foam, carry, hold, cut...

The knife's pose in the palm frame is taken as the reference when the lift starts; the
protocols judge slip against it. A simulation fault (NaN, MuJoCo's instability warnings)
fails the trial with its reason. Nothing here draws random numbers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from kbgrasp.sim.grasp import Grasp, pose_in_frame
from kbgrasp.robot.hand import BarrettHandController, FingerState
from kbgrasp.sim.ik import PalmIK
from kbgrasp.sim.motion import JointPath, PathError, straight_path
from kbgrasp.robot.spec import HAND_PREFIX, PALM_SITE, arm_actuator_ids, arm_qpos_adr
from kbgrasp.sim.scene import BOARD_GEOM, BOARD_TOUCH, KNIFE_BODY, Scene

CONTROL_PERIOD = 0.02  # [s] one arm control update (and fault check, log sample): 5 physics steps at 4 ms
SETTLE_TIME = 0.2  # [s] at the pre-grasp pose
APPROACH_TIME = 0.8  # [s]
CLOSE_TIMEOUT = 2.0  # [s]
SQUEEZE_TIME = 0.3  # [s] after the fingers stop
APPROACH_PUSH_LIMIT = 0.005  # [m] the approach may move the knife this much at most
# MuJoCo warnings that mean the simulation is no longer trustworthy.
FAULT_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
)


class StageFailure(Exception):
    """A stage's test failed; ``stage`` names it, the message says why."""

    def __init__(self, stage: str, reason: str) -> None:
        super().__init__(reason)
        self.stage = stage
        self.reason = reason


@dataclass
class TrialLog:
    """Samples of the trial, one per control update, for recordings and plots."""

    time: list[float] = field(default_factory=list)
    stage: list[str] = field(default_factory=list)
    qpos: list[np.ndarray] = field(default_factory=list)
    strain: list[np.ndarray] = field(default_factory=list)
    contacts: list[list[tuple[str, str, float, np.ndarray]]] = field(default_factory=list)


@dataclass
class TrialResult:
    success: bool
    stage: str  # the failed stage, or "done"
    reason: str
    metrics: dict[str, dict[str, float]]
    warnings: dict[str, int]
    sim_time: float  # [s]
    wall_time: float  # [s]
    step_time: float  # [s] wall time spent inside mj_step
    measured_grasp: np.ndarray | None  # (16,) G as executed, None if the fingers never closed


class Simulation:
    """One trial's live state: model, data, hand controller and the measurements protocols use."""

    def __init__(self, scene: Scene, log: TrialLog | None = None, grip: str = "pinch") -> None:
        self.scene = scene
        self.model = scene.model
        self.data = scene.new_data()
        self.hand = BarrettHandController(self.model, HAND_PREFIX)
        self.ik = PalmIK()
        self.log = log
        self.physics = scene.physics
        self.grip = grip  # "pinch" (the blade between fingertips) or "wrap" (the handle in the hand)
        self.stage = "reach"
        self.metrics: dict[str, dict[str, float]] = {}
        self.step_time = 0.0
        self._arm_q = arm_qpos_adr(self.model)
        self._arm_act = arm_actuator_ids(self.model)
        self._knife = self.model.body(KNIFE_BODY).id
        self._palm = self.model.site(PALM_SITE).id
        self._hand_geom_mask = np.array([self.model.geom(i).name.startswith(HAND_PREFIX)
                                         for i in range(self.model.ngeom)], dtype=bool)
        self._part_of = {gid: part for part, ids in scene.knife_geom_ids.items() for gid in ids}
        self.reference: tuple[np.ndarray, np.ndarray] | None = None
        self._board = self.model.geom(BOARD_GEOM).id
        scene.set_board_collision(False)
        self._geom_names = [self.model.geom(i).name for i in range(self.model.ngeom)]
        self._knife_geom_mask = np.zeros(self.model.ngeom, dtype=bool)
        self._knife_geom_mask[list(self._part_of)] = True
        self._board_mask = np.zeros(self.model.ngeom, dtype=bool)
        self._board_mask[self._board] = True
        self._board_touch = int(self.model.sensor(BOARD_TOUCH).adr[0])
        self._wrench = np.zeros(6)
        self._fault_warnings = np.array([int(w) for w in FAULT_WARNINGS])
        self._warning_counts = self.data.warning.number  # a view: MuJoCo counts into it
        self._elliptic = self.model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        # Views into data, made once: each attribute access on MjData builds a new array
        # object, which the per-update monitors would otherwise pay for every call.
        self._qpos = self.data.qpos
        self._ctrl = self.data.ctrl
        self._xpos, self._xmat = self.data.xpos, self.data.xmat
        self._site_xpos, self._site_xmat = self.data.site_xpos, self.data.site_xmat
        arm = self._arm_act
        contiguous = bool(np.all(np.diff(arm) == 1))
        self._arm_ctrl = slice(int(arm[0]), int(arm[-1]) + 1) if contiguous else arm
        self.control_steps = max(1, int(round(CONTROL_PERIOD / self.model.opt.timestep)))

    @property
    def stage(self) -> str:
        """The running stage; entering one applies its solver settings (:meth:`Physics.noslip_for`)."""
        return self._stage

    @stage.setter
    def stage(self, name: str) -> None:
        self._stage = name
        self.model.opt.noslip_iterations = self.physics.noslip_for(name, self.grip)

    # -- time stepping ----------------------------------------------------------------

    def _step(self, n: int) -> None:
        start = time.perf_counter()
        mujoco.mj_step(self.model, self.data, nstep=n)
        self.step_time += time.perf_counter() - start

    def run(self, duration: float, path: JointPath | None = None, every_chunk=None) -> None:
        """Step ``duration`` [s]; the arm follows ``path`` (started now) if given.

        ``every_chunk(t)`` is called after each control chunk with the time since start.
        """
        period = self.control_dt
        for k in range(max(1, int(round(duration / period)))):
            if path is not None:
                self._ctrl[self._arm_ctrl] = path.at((k + 1) * period)
            self._step(self.control_steps)
            self._check_faults()
            self._record()
            if every_chunk is not None:
                every_chunk((k + 1) * period)

    @property
    def control_dt(self) -> float:
        """[s] one control update."""
        return self.control_steps * self.model.opt.timestep

    def run_sampled(self, duration: float, sample) -> list[float]:
        """Step ``duration`` [s] one physics step at a time, returning ``sample()`` after each."""
        values = []
        for k in range(max(1, int(round(duration / self.model.opt.timestep)))):
            self._step(1)
            values.append(sample())
            if (k + 1) % self.control_steps == 0:
                self._check_faults()
                self._record()
        return values

    def nudge_palm(self, dpos: np.ndarray) -> None:
        """Shift the commanded palm position by a small ``dpos`` [m, world]."""
        self.data.ctrl[self._arm_act] = self.ik.nudge(self.arm_command(), dpos)

    def close_fingers(self, grasp: Grasp) -> dict[str, float]:
        """Close until every finger holds (or the timeout); per-step clutch control.

        Returns the close metrics, with each finger's measured preshape and closing speed:
        the 90th percentile of its inner joint's speed while coupled, i.e. its free-running
        speed (the mean would fold in the time it spends pressing on the knife).
        """
        dt = self.model.opt.timestep
        hand, data = self.hand, self.data
        q_start = hand.inner_angles(data)
        hand.close(grasp.finger_speed, grasp.strain_target)
        speeds: list[list[float]] = [[], [], []]
        inner_dofs = [f.inner_dadr for f in hand.fingers.values()]
        elapsed, k = 0.0, 0
        while hand.closing and elapsed < CLOSE_TIMEOUT:
            hand.update(data, dt)
            self._step(1)
            elapsed += dt
            k += 1
            for i, state in enumerate(hand.states().values()):
                if state is FingerState.COUPLED:
                    speeds[i].append(float(data.qvel[inner_dofs[i]]))
            if k % self.control_steps == 0:
                self._check_faults()
                self._record()
        if hand.closing:
            raise StageFailure("close", f"fingers still closing after {CLOSE_TIMEOUT:.1f} s")
        speed = [float(np.percentile(v, 90)) if v else 0.0 for v in speeds]
        return {"close_time": elapsed, **{f"f{i + 1}_q0": q for i, q in enumerate(q_start)},
                **{f"f{i + 1}_speed": v for i, v in enumerate(speed)}}

    def _check_faults(self) -> None:
        if not math.isfinite(self._qpos.sum()):  # a NaN or inf anywhere makes the sum one
            raise StageFailure(self.stage, "simulation fault: NaN in qpos")
        counts = self._warning_counts[self._fault_warnings]
        if counts.any():
            w = int(self._fault_warnings[np.flatnonzero(counts)[0]])
            raise StageFailure(self.stage, f"simulation fault: MuJoCo warning {mujoco.mjtWarning(w).name}")

    def _record(self) -> None:
        if self.log is None:
            return
        self.log.time.append(float(self.data.time))
        self.log.stage.append(self.stage)
        self.log.qpos.append(self.data.qpos.copy())
        self.log.strain.append(self.hand.strain(self.data))
        self.log.contacts.append(self.knife_contacts())

    # -- measurements ----------------------------------------------------------------

    def arm_q(self) -> np.ndarray:
        return self.data.qpos[self._arm_q].copy()

    def arm_command(self) -> np.ndarray:
        """The arm's current joint targets (where the servos are told to be)."""
        return self.data.ctrl[self._arm_act].copy()

    def move_palm(self, offset: np.ndarray, duration: float, every_chunk=None) -> None:
        """Move the commanded palm pose by ``offset`` [m, world] in a straight line,
        orientation held; starts from the commanded (not the sagging) pose so targets never jump."""
        q = self.arm_command()
        pos, quat = self.ik.palm_pose(q)
        try:
            path = straight_path(self.ik, q, pos, pos + np.asarray(offset, float), quat, duration)
        except PathError as exc:
            raise StageFailure(self.stage, str(exc)) from None
        self.run(duration, path, every_chunk)

    def set_arm(self, q: np.ndarray) -> None:
        """Put the arm at ``q`` at rest, its servos holding there."""
        self.data.qpos[self._arm_q] = q
        self.data.qvel[:] = 0.0
        self.data.ctrl[self._arm_act] = q
        mujoco.mj_forward(self.model, self.data)

    def palm_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.site_xpos[self._palm].copy(), self.data.site_xmat[self._palm].reshape(3, 3).copy()

    def knife_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.xpos[self._knife].copy(), self.data.xmat[self._knife].reshape(3, 3).copy()

    def knife_in_palm(self) -> tuple[np.ndarray, np.ndarray]:
        # On the cached views, not copies: pose_in_frame makes new arrays (the slip monitor
        # calls this after every control update).
        return pose_in_frame(self._xpos[self._knife], self._xmat[self._knife].reshape(3, 3),
                             self._site_xpos[self._palm], self._site_xmat[self._palm].reshape(3, 3))

    def palm_in_knife(self) -> tuple[np.ndarray, np.ndarray]:
        return pose_in_frame(*self.palm_pose(), *self.knife_pose())

    def set_reference(self) -> None:
        """Remember the knife's pose in the palm frame (slip is measured from here)."""
        self.reference = self.knife_in_palm()

    def slip(self) -> tuple[float, float]:
        """Knife motion in the hand since the reference: ([m] at the bbox centre, [rad]).

        The slip monitors call this after every control update, so the norm and
        rotation_angle are written out on plain floats: the same arithmetic in the same
        order, identical to the bit."""
        pos, mat = self.knife_in_palm()
        ref_pos, ref_mat = self.reference
        d = pos - ref_pos
        cos = ((ref_mat.T @ mat).trace() - 1.0) / 2.0
        return math.sqrt(d.dot(d)), float(np.arccos(min(max(cos, -1.0), 1.0)))

    def knife_height(self) -> float:
        """[m] the knife frame's height (the z of :meth:`knife_pose`, without the copies)."""
        return float(self._xpos[self._knife, 2])

    def knife_contacts(self, hand: bool | None = None) -> list[tuple[str, str, float, np.ndarray]]:
        """Contacts on the knife: (knife part, other geom name, normal force [N], world position);
        ``hand`` True/False keeps only those with / without a hand geom (None: all)."""
        if self.data.ncon == 0:
            return []
        pairs = self.data.contact.geom
        on = self._knife_geom_mask[pairs].any(axis=1)
        if hand is not None:
            with_hand = self._hand_geom_mask[pairs].any(axis=1)
            on &= with_hand if hand else ~with_hand
        return [self._contact(i) for i in np.flatnonzero(on)]

    def _contacts_with(self, geom_mask: np.ndarray) -> np.ndarray:
        """Indices of the active contacts that involve a geom where ``geom_mask`` is true."""
        if self.data.ncon == 0:
            return np.empty(0, dtype=int)
        pairs = self.data.contact.geom
        return np.flatnonzero(geom_mask[pairs].any(axis=1))

    def _contact(self, i: int) -> tuple[str, str, float, np.ndarray]:
        contact = self.data.contact[i]
        g1, g2 = int(contact.geom1), int(contact.geom2)
        mine, other = (g1, g2) if g1 in self._part_of else (g2, g1)
        mujoco.mj_contactForce(self.model, self.data, i, self._wrench)
        return self._part_of[mine], self._geom_names[other], float(self._wrench[0]), contact.pos.copy()

    def board_force(self) -> tuple[float, set[str]]:
        """Normal force [N] the cutting board puts on the knife, and the knife parts it touches."""
        found = self._contacts_with(self._board_mask)
        if found.size == 0:
            return 0.0, set()
        pairs = self.data.contact.geom[found]
        on_knife = self._knife_geom_mask[pairs].any(axis=1)  # the board against the hand: hand_touches_board's
        found, pairs = found[on_knife], pairs[on_knife]
        if not self._elliptic:
            total, parts = 0.0, set()
            for i in found:
                part, _, force, _ = self._contact(i)
                total += force
                parts.add(part)
            return total, parts
        # Elliptic cones: a contact's force in its own frame is its efc_force block, normal first
        # (what mj_contactForce copies out), so one gather replaces a call per contact.
        address = self.data.contact.efc_address[found]
        forces = np.where(address >= 0, self.data.efc_force[np.maximum(address, 0)], 0.0).tolist()
        total = 0.0
        for force in forces:
            total += force
        return total, self._knife_parts(pairs)

    def _knife_parts(self, pairs: np.ndarray) -> set[str]:
        """The knife parts of contact geom pairs (K, 2) that each hold a knife geom."""
        return {self._part_of[g1] if g1 in self._part_of else self._part_of[g2] for g1, g2 in pairs.tolist()}

    def board_force_total(self) -> float:
        """[N] the normal force of every contact on the board, read from its touch sensor: what
        :meth:`board_force` sums when only the knife touches the board (the stroke fails
        at the next control update when anything else does)."""
        return float(self.data.sensordata[self._board_touch])

    def board_touches(self) -> tuple[set[str], bool]:
        """The knife parts the board touches, and whether the hand touches it: what
        :meth:`board_force` and :meth:`hand_touches_board` say, from one pass over the
        contacts and no forces (the stroke checks both after every control update)."""
        found = self._contacts_with(self._board_mask)
        if found.size == 0:
            return set(), False
        pairs = self.data.contact.geom[found]
        hand = bool(self._hand_geom_mask[pairs].any())
        return self._knife_parts(pairs[self._knife_geom_mask[pairs].any(axis=1)]), hand

    def hand_touches_board(self) -> bool:
        return self.board_touches()[1]

    def is_hand_geom(self, name: str) -> bool:
        return name.startswith(HAND_PREFIX)

    def measured_grasp(self, close_metrics: dict[str, float]) -> np.ndarray:
        """G as executed: measured preshape, closing speeds, palm pose in the knife frame and gauges."""
        pos, mat = self.palm_in_knife()
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, mat.flatten())
        q0 = [close_metrics[f"f{i}_q0"] for i in (1, 2, 3)]
        speed = [close_metrics[f"f{i}_speed"] for i in (1, 2, 3)]
        return Grasp(tuple(q0), tuple(speed), tuple(pos), tuple(quat), tuple(self.hand.strain(self.data))).as_vector()

    def warnings(self) -> dict[str, int]:
        return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(self.data.warning) if w.number}


def execute(scene: Scene, grasp: Grasp, protocol, approach_distance: float = 0.08,
            log: TrialLog | None = None, grip: str = "pinch",
            knife_frame: tuple[np.ndarray, np.ndarray] | None = None) -> TrialResult:
    """Run ``grasp`` on the scene's knife, then ``protocol(sim)`` (see :mod:`kbgrasp.sim.protocols`);
    ``grip`` ("pinch" or "wrap") picks the held stages' solver settings. The hand is placed
    by G in ``knife_frame`` (box centre, rotation in the world), the knife as perceived; by
    default in the true knife's frame."""
    wall_start = time.perf_counter()
    sim = Simulation(scene, log, grip)
    measured = None
    try:
        _reach_and_grasp(sim, grasp, approach_distance, knife_frame)
        measured = sim.measured_grasp(sim.metrics["close"])
        sim.set_reference()
        protocol(sim)
        success, stage, reason = True, "done", ""
    except StageFailure as failure:
        success, stage, reason = False, failure.stage, failure.reason
    return TrialResult(
        success=success, stage=stage, reason=reason, metrics=sim.metrics, warnings=sim.warnings(),
        sim_time=float(sim.data.time), wall_time=time.perf_counter() - wall_start,
        step_time=sim.step_time, measured_grasp=measured,
    )


def _reach_and_grasp(sim: Simulation, grasp: Grasp, approach_distance: float,
                     knife_frame: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    pose = sim.scene.pose
    origin, rot = (pose.pos, pose.rotation) if knife_frame is None else knife_frame
    grasp_pos = np.asarray(origin) + rot @ np.asarray(grasp.palm_pos, dtype=float)
    grasp_mat = rot @ grasp.palm_rotation
    grasp_quat = np.zeros(4)
    mujoco.mju_mat2Quat(grasp_quat, grasp_mat.flatten())
    pre_pos = grasp_pos - approach_distance * grasp_mat[:, 2]

    sim.stage = "reach"
    result = sim.ik.solve_best(pre_pos, grasp_quat)
    if not result.success:
        raise StageFailure("reach", f"pre-grasp pose out of reach (IK error {result.position_error * 1000:.0f} mm, "
                                    f"{np.degrees(result.orientation_error):.0f} deg)")
    sim.set_arm(result.q)
    sim.hand.preshape(sim.data, 0.0, grasp.finger_q0)
    for finger in sim.hand.fingers.values():  # start preshaped: the fingers move before the arm
        sim.data.qpos[finger.inner_qadr] = finger.inner_target
        sim.data.qpos[finger.outer_qadr] = finger.outer_target
    mujoco.mj_forward(sim.model, sim.data)
    knife_start, _ = sim.knife_pose()
    sim.run(SETTLE_TIME)

    sim.stage = "approach"
    try:
        path = straight_path(sim.ik, result.q, pre_pos, grasp_pos, grasp_quat, APPROACH_TIME)
    except PathError as exc:
        raise StageFailure("approach", str(exc)) from None
    sim.run(APPROACH_TIME, path)
    palm_err = float(np.linalg.norm(sim.palm_pose()[0] - grasp_pos))
    pushed = float(np.linalg.norm(sim.knife_pose()[0] - knife_start))
    sim.metrics["approach"] = {"palm_error": palm_err, "knife_pushed": pushed}
    if pushed > APPROACH_PUSH_LIMIT:
        raise StageFailure("approach", f"the hand pushed the knife {pushed * 1000:.1f} mm before closing")

    sim.stage = "close"
    close = sim.close_fingers(grasp)
    sim.run(SQUEEZE_TIME)
    touching = {part for part, other, force, _ in sim.knife_contacts() if sim.is_hand_geom(other) and force > 0.1}
    close["fingers_holding"] = float(sum(s is FingerState.HELD for s in sim.hand.states().values()))
    close.update({f"strain_{i + 1}": s for i, s in enumerate(sim.hand.strain(sim.data))})
    sim.metrics["close"] = close
    if not touching:
        raise StageFailure("close", "the closed hand does not touch the knife")
