"""How much an evaluation runs: the sizes of its experiments (light to import: the
command line shows the defaults without loading the simulator)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from kbgrasp.knife.dims import NOVEL_KNIVES, PRESETS, TRAINING_YAWS_DEG, KnifeDims
from kbgrasp.tasks import Task


# Methods of the comparison: nearest candidate, k-means, k-medoids, random candidate, ours
# without and with updates, and the two ablations (nearest by yaw only, by dims only).
COMPARISON_METHODS = 8
# Our codebook in the build's pose variants besides psi (bearing, position: kbgrasp.psi.POSE_VARIANTS),
# which join the comparison when it runs in more than the paper's world.
POSE_VARIANT_METHODS = 2
# Knives of the held-out family (santoku) the field world's evaluation adds, field_placements each
# (kbgrasp.world.evaluation_placements' default; a module constant, so the sizes' JSON is what it was).
FIELD_HELD_OUT = 3


@dataclass(frozen=True)
class Sizes:
    """How much each experiment runs (docs/evaluation.md has the defaults' cost)."""

    knives: tuple[KnifeDims, ...] = tuple(PRESETS[k] for k in NOVEL_KNIVES)
    yaws: tuple[float, ...] = TRAINING_YAWS_DEG
    tasks: tuple[Task, ...] = tuple(Task)
    off_grid_offset_deg: float = 5.0
    sweep_knives: int = 10  # random knives inside the training box, and as many outside it
    sweep_yaws: int = 4  # random yaws per sweep knife
    margin: float = 0.15  # how far beyond the training box the outside knives may go (fraction)
    robust_stride: int = 1  # robustness runs every robust_stride-th yaw of the comparison
    dims_noise_cm: float = 0.5
    yaw_noise_deg: float = 5.0
    frictions: tuple[float, ...] = (0.8, 1.2)
    timestep: float = 0.002  # [s], half the default (kbgrasp.sim.scene.Physics: 4 ms)
    curve_block: int = 24  # trials per learning-curve block
    curve_orders: int = 3  # seeded random orders of the learning curve
    field_placements: int = 36  # held-out placements per comparison knife in the field world (each x tasks)

    def __post_init__(self) -> None:
        for name in ("sweep_knives", "sweep_yaws", "curve_orders", "field_placements"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.robust_stride < 1 or self.curve_block < 1:
            raise ValueError("robust_stride and curve_block must be >= 1")
        if not (self.knives and self.yaws and self.tasks):
            raise ValueError("the comparison needs at least one knife, yaw and task")
        if self.margin < 0 or self.dims_noise_cm < 0 or self.yaw_noise_deg < 0:
            raise ValueError("margin and noise levels must be >= 0")
        if self.timestep <= 0 or any(f <= 0 for f in self.frictions):
            raise ValueError("timestep and friction scales must be > 0")

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["knives"] = [list(k.as_cm) for k in self.knives]
        d["tasks"] = [t.value for t in self.tasks]
        return d

    def trials(self, worlds: tuple[str, ...] = ("paper",), planners: int = 0) -> int:
        """How many trials an evaluation of these sizes runs (``plan`` makes them) in
        ``worlds``, with ``planners`` user planners beside ours. With more than the paper's
        world the comparison adds the pose variants, and the paper world ours on the field
        world's family knives at its spot (the family rows)."""
        side_by_side = tuple(worlds) != ("paper",)
        methods = COMPARISON_METHODS + planners + (POSE_VARIANT_METHODS if side_by_side else 0)
        field_trials = (len(self.knives) + FIELD_HELD_OUT) * self.field_placements * len(self.tasks)
        queries = len(self.knives) * len(self.yaws) * len(self.tasks)
        robust = len(self.knives) * len(self.yaws[::self.robust_stride]) * len(self.tasks)
        sweep = 2 * self.sweep_knives * self.sweep_yaws * len(self.tasks)
        total = 0
        if "paper" in worlds:
            total += methods * queries + queries + sweep + (2 + len(self.frictions)) * robust \
                + self.curve_orders * queries
        if "field" in worlds:
            total += methods * field_trials
            if "paper" in worlds:
                total += field_trials
        return total


# The full study (``--full``): the Table IV knives at all 36 training yaws, 3 616 trials.
FULL = Sizes()
# The first run's size (the default): the same experiments on 4 yaws, 2 sweep knives, one
# learning order -- every part of the report is there, at about a twelfth of the cost.
QUICK = Sizes(yaws=(0.0, 90.0, 180.0, 270.0), sweep_knives=2, sweep_yaws=1, robust_stride=2, curve_block=6,
              curve_orders=1, field_placements=4)


@dataclass(frozen=True)
class DemoSize:
    """What ``kbgrasp demo`` runs: the collection's and the replay's yaws, the evaluation's sizes."""

    name: str
    collect_yaws: tuple[float, ...]  # the six Table III knives x these x both tasks
    replay_yaws: tuple[float, ...]  # the three Table IV knives x these x both tasks, with updates
    evaluation: Sizes
    video_fps: int = 25  # the report's MP4s (software rendering: a third of the quick demo's time at 25)
    field_placements: int = 36  # the field world's collection: the six Table III knives x these x both tasks
    claims_seeds: int = 10  # the claims' convergence and Fig. 4/5 studies (issue 14: >= 10 seeds)
    # delta by leave-one-knife-out: the held-out knife at these yaws x both tasks (empty: not run)
    validation_yaws: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.field_placements < 0 or self.claims_seeds < 1:
            raise ValueError("field_placements must be >= 0 and claims_seeds >= 1")


DEMO_FULL = DemoSize("full", TRAINING_YAWS_DEG, TRAINING_YAWS_DEG, FULL,
                     validation_yaws=TRAINING_YAWS_DEG[::6])
DEMO_QUICK = DemoSize("quick", TRAINING_YAWS_DEG[::3], TRAINING_YAWS_DEG[::6], QUICK, video_fps=10,
                      field_placements=4)


# -- the worlds an evaluation runs in (kbgrasp.evaluation.worlds runs them) ---------------------------


WORLDS = ("paper", "field")


def parse_worlds(text: str) -> tuple[str, ...]:
    """``paper``, ``field``, ``paper,field`` or ``both`` -> the worlds, in :data:`WORLDS` order.

    Raises:
        ValueError: an unknown world.
    """
    names: set[str] = set()
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if part == "both":
            names.update(WORLDS)
        elif part in WORLDS:
            names.add(part)
        else:
            raise ValueError(f"unknown world {part!r} (paper, field, or both)")
    if not names:
        raise ValueError("no world given (paper, field, or both)")
    return tuple(w for w in WORLDS if w in names)


def field_world() -> Any:
    """:mod:`kbgrasp.world`, if this build has the field world's evaluation placements.

    Raises:
        UserError: it has not.
    """
    from kbgrasp.errors import UserError

    try:
        import kbgrasp.world as world
    except ImportError:
        world = None
    if world is None or not hasattr(world, "evaluation_placements"):
        raise UserError("--world field: this build has no field world yet (kbgrasp.world.evaluation_placements)")
    return world


def check_worlds(worlds: Sequence[str]) -> None:
    """Refuse, before any work, a world this build cannot run."""
    if "field" in worlds:
        field_world()
