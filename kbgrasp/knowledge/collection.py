"""Collect task-oriented grasp candidates: sample grasps for a (knife, yaw, task) slot and
execute them until one succeeds (Section VI-B of the paper: one candidate per slot).

The sampler draws around the task's template grasp (:mod:`kbgrasp.sim.templates`);
every number comes from a generator seeded by (seed, slot), so a slot's attempts do not
depend on which worker runs it or in what order (docs/collection.md states the
distribution). A successful attempt becomes a candidate psi = (T, D, O, G): the task
bits, the knife's bbox dims [cm], the knife's nominal orientation in the robot base
frame (a quaternion with w >= 0, :func:`kbgrasp.psi.yaw_quat`), and G as measured
while the grasp executed.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from kbgrasp import interrupt
from kbgrasp.knife.dims import KnifeDims
from kbgrasp.knowledge import DEFAULT_MAX_ATTEMPTS
from kbgrasp.knowledge.keys import slot_key
from kbgrasp.psi import PSI_WIDTH, task_code
from kbgrasp.sim import templates
from kbgrasp.sim.execution import TrialLog, TrialResult
from kbgrasp.sim.grasp import Grasp
from kbgrasp.sim.scene import KNIFE_DISTANCE, DEFAULT_PHYSICS, KnifePose, Physics, Placement, build_scene
from kbgrasp.sim.templates import pinch_depth, pinch_x_range, side_wrap, top_pinch, wrap_x_range
from kbgrasp.sim.trial import run_trial
from kbgrasp.tasks import Task


# Sampling (docs/collection.md). The first attempt of a slot jitters the task's template
# grasp a little; retries draw from the wide ranges, so a slot whose template fails still
# finds a grasp. Narrow first attempts keep the candidates of one task alike, as a person
# teaching one grasp per task would: the codebook's grasp layer then groups them.
JITTER = {"x": 0.005, "preshape": 0.02, "speed": 0.05, "strain": 0.05, "depth": 0.1, "standoff": 0.0003}
PRESHAPE_PINCH = (1.25, 1.45)  # [rad]
PRESHAPE_WRAP = (1.15, 1.40)  # [rad]
PRESHAPE_SPREAD = 0.03  # [rad] per-finger deviation from the grasp's common preshape
SPEED = (1.0, 2.4)  # [rad/s]
STRAIN = (0.3, 0.6)  # [N m]
PINCH_DEPTH_SCALE = (0.5, 1.0)  # of the template's contact depth below the spine
WRAP_STANDOFF = (0.0105, 0.0125)  # [m] palm face to handle face (the knuckles stand 11 mm proud)


@dataclass(frozen=True)
class Slot:
    """One (knife, yaw, task) combination; the paper has 6 x 36 x 2 of them. In the field
    world the knife also stands at (``x``, ``y``) [m] (its yaw axis, kbgrasp.world) and has a
    family's shape (``family``, ``shape_seed``: hidden state, never told to a planner)."""

    knife: KnifeDims
    yaw_deg: float
    task: Task
    x: float = KNIFE_DISTANCE
    y: float = 0.0
    world: str = "paper"
    family: str = "paper"
    shape_seed: int = 0

    @classmethod
    def of(cls, placement: Placement, task: Task) -> Slot:
        return cls(placement.knife, placement.yaw_deg, Task(task), placement.x, placement.y, placement.world,
                   placement.family, int(placement.shape_seed))

    @cached_property
    def placement(self) -> Placement:
        return Placement(self.knife, self.yaw_deg, x=self.x, y=self.y, world=self.world,
                         family=self.family, shape_seed=self.shape_seed)

    @property
    def key(self) -> str:
        """A stable text key, e.g. ``29.6,8.4,2.8|30|delivery`` (:func:`kbgrasp.knowledge.keys.slot_key`);
        a field-world slot's key also holds its position, and a family knife's its family and
        shape seed (``...|shape@chef,5120``); a paper-shaped knife's key has no shape part."""
        position = (self.x, self.y) if self.world != "paper" else None
        shape = (self.family, self.shape_seed) if self.family != "paper" else None
        return slot_key(self.knife.as_cm, self.yaw_deg, self.task.value, position, shape)


def slot_rng(seed: int, slot: Slot) -> np.random.Generator:
    """The slot's own generator: a function of the seed and the slot key only."""
    digest = hashlib.sha256(slot.key.encode()).digest()
    return np.random.default_rng([seed, int.from_bytes(digest[:8], "little")])


def camera_rng(seed: int, slot: Slot) -> np.random.Generator:
    """The sensor noise of the slot's capture (``--perception camera``): a function of the seed
    and the slot key only, apart from the sampler's generator."""
    digest = hashlib.sha256(slot.key.encode()).digest()
    return np.random.default_rng([seed, 13, int.from_bytes(digest[:8], "little")])


def sample_grasp(rng: np.random.Generator, pose: KnifePose, task: Task, attempt: int = 0) -> Grasp:
    """Draw one grasp suited to ``task`` for the knife standing at ``pose``.

    ``attempt`` 0 jitters the template (:data:`JITTER`); later attempts draw from the wide
    ranges, with F3 on either face of the blade for the pinch.
    """
    g = pose.geometry
    side = pose.robot_facing_side()
    if attempt == 0:
        jitter = {k: rng.uniform(-v, v) for k, v in JITTER.items()}
        speeds = tuple(templates.CLOSING_SPEED + jitter["speed"] + np.zeros(3))
        strains = tuple(templates.STRAIN_TARGET + jitter["strain"] + np.zeros(3))
        if task is Task.DELIVERY:
            exposed = g.spine_z - g.edge_z - pose.slot_depth
            grasp = top_pinch(g, exposed, x=templates.default_pinch_x(g) + jitter["x"], f3_side=side,
                              depth=pinch_depth(g, exposed) * (1 + jitter["depth"]))
            preshape = templates.PINCH_PRESHAPE + jitter["preshape"] + np.zeros(3)
        else:
            low, high = wrap_x_range(g)
            x = float(np.clip(g.handle_center[0], low, high)) + jitter["x"]
            grasp = side_wrap(g, side, x=x, standoff=templates.KNUCKLE_PROTRUSION + 0.0005 + jitter["standoff"])
            preshape = templates.WRAP_PRESHAPE + jitter["preshape"] + np.zeros(3)
        return Grasp(tuple(preshape), speeds, grasp.palm_pos, grasp.palm_quat, strains)
    speeds = tuple(rng.uniform(*SPEED, size=3))
    strains = tuple(rng.uniform(*STRAIN, size=3))
    if task is Task.DELIVERY:
        exposed = g.spine_z - g.edge_z - pose.slot_depth
        preshape = rng.uniform(*PRESHAPE_PINCH) + rng.uniform(-PRESHAPE_SPREAD, PRESHAPE_SPREAD, size=3)
        grasp = top_pinch(g, exposed, x=rng.uniform(*pinch_x_range(g)), f3_side=int(rng.choice([-1, 1])),
                          depth=pinch_depth(g, exposed) * rng.uniform(*PINCH_DEPTH_SCALE))
    else:
        preshape = rng.uniform(*PRESHAPE_WRAP) + rng.uniform(-PRESHAPE_SPREAD, PRESHAPE_SPREAD, size=3)
        grasp = side_wrap(g, side, x=rng.uniform(*wrap_x_range(g)), standoff=rng.uniform(*WRAP_STANDOFF))
    return Grasp(tuple(preshape), speeds, grasp.palm_pos, grasp.palm_quat, strains)


def candidate_psi(slot: Slot, measured_grasp: np.ndarray) -> np.ndarray:
    """psi = (T, D, O, G) of a successful attempt, in the layout of :mod:`kbgrasp.psi`."""
    psi = np.concatenate([task_code(slot.task), slot.knife.as_cm, slot.placement.quat, measured_grasp])
    assert psi.shape == (PSI_WIDTH,)
    return psi


@dataclass
class Attempt:
    index: int
    grasp: np.ndarray  # (16,) as commanded
    result: TrialResult
    log: TrialLog | None = None


@dataclass
class SlotOutcome:
    slot: Slot
    seed: int
    attempts: list[Attempt] = field(default_factory=list)
    psi: np.ndarray | None = None  # (24,) the candidate, None if every attempt failed
    physics: Physics = DEFAULT_PHYSICS
    position: np.ndarray | None = None  # (3,) [m] the knife's bbox centre in the base frame (the position block)
    machine: dict = field(default_factory=dict)  # what ran it (kbgrasp.machine.machine_info), per attempt

    @property
    def success(self) -> bool:
        return self.psi is not None


def collect_slot(slot: Slot, seed: int, max_attempts: int = DEFAULT_MAX_ATTEMPTS,
                 record: bool = False, physics: Physics = DEFAULT_PHYSICS, camera: bool = False) -> SlotOutcome:
    """Sample and execute grasps for ``slot`` until one succeeds or ``max_attempts`` ran.

    Args:
        record: keep each attempt's :class:`TrialLog` (for Rerun recordings).
        physics: the simulator's settings (what is placed comes from ``slot``).
        camera: ``--perception camera``: the knife is perceived once per slot (the sensor noise
            from :func:`camera_rng`) and every attempt's hand is placed from the perceived pose
            (the physics on the true knife; G is sampled as before and stored as measured); a
            knife not made out is one attempt failed at stage "perception".

    The scene is built once; each attempt is a :func:`~kbgrasp.sim.trial.run_trial` on it.
    A stop request (SIGINT/SIGTERM, :mod:`kbgrasp.interrupt`) ends the slot between two
    attempts with :class:`~kbgrasp.interrupt.Interrupted`: an unfinished slot is not stored.
    """
    if max_attempts < 1:
        raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
    scene = build_scene(slot.placement, physics)
    rng = slot_rng(seed, slot)
    outcome = SlotOutcome(slot, seed, physics=physics, position=np.array(scene.pose.pos, dtype=float))
    seen = None
    if camera:
        from kbgrasp.perception import perceive

        seen = perceive(scene, None, camera_rng(seed, slot))
    for index in range(max_attempts):
        interrupt.check()
        grasp = sample_grasp(rng, scene.pose, slot.task, index)
        trial = run_trial(scene, slot.task, grasp, record=record, perceived=seen)
        if camera:  # the attempt says what it acted on (the knowledge base's layout is unchanged)
            trial.result.metrics["perception"] = {"mode": "camera", **(trial.perception_row() or {})}
        if getattr(seen, "reason", None) is not None:
            outcome.attempts.append(Attempt(index, grasp.as_vector(), trial.result, trial.log))
            break
        result, log = trial.result, trial.log
        outcome.attempts.append(Attempt(index, grasp.as_vector(), result, log))
        if result.success:
            outcome.psi = candidate_psi(slot, result.measured_grasp)
            break
    return outcome
