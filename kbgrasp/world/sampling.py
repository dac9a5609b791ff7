"""The field world's seeded placements: for collection and held out for evaluation.

A placement (x, y, yaw) is drawn uniformly over the field world's region of the table,
yaw uniform over [0, 360), and kept only when it lies in the measured reachable set
(:mod:`kbgrasp.world.reach`). Each placement's knife also gets a family's shape
(:mod:`kbgrasp.knife.families`): a family drawn among those its dims allow and a shape
seed. Collection never draws :data:`~kbgrasp.knife.families.HELD_OUT_FAMILY` and draws its
shape seeds from :data:`TRAINING_SHAPE_SEEDS`; evaluation draws from
:data:`EVALUATION_SHAPE_SEEDS` (seeds collection never uses) and adds knives of the held-out
family. docs/world.md gives every number with its source.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence

import numpy as np

from kbgrasp.errors import UserError
from kbgrasp.knife.dims import NOVEL_KNIVES, PRESETS, TRAINING_KNIVES, KnifeDims
from kbgrasp.knife.families import FAMILIES, HELD_OUT_FAMILY, SHAPE_SEED_LIMIT, draw_family
from kbgrasp.sim.scene import Placement
from kbgrasp.world import World
from kbgrasp.world.reach import BOX_HIGH_CM, BOX_LOW_CM, ReachSet

# -- the field world's distributions (docs/world.md) -----------------------------------------

# The region of the table a placement is drawn from: bearings within +-60 deg of straight
# ahead (past that J1 starts to bind: docs/world.md, "Real counters and the WAM's reach"), distances the
# sweep covers, and the table's extent (kbgrasp.sim.scene.TABLE_HALF, TABLE_CENTER_X).
BEARING_MAX_DEG = 60.0
REGION_X = (0.0, 1.0)  # [m] world x of the yaw axis (inside the table, which spans -0.3 ... 1.1)
REGION_Y = (-0.55, 0.55)  # [m] (the table spans -0.6 ... 0.6)
POSITION_STEP_M = 0.001  # drawn positions are rounded to 1 mm,
YAW_STEP_DEG = 0.1  # and yaws to 0.1 deg, as the tables write them
PLACEMENTS_PER_KNIFE = 36  # the paper's 36 yaws per knife, as 36 placements
FIELD_KNIVES = TRAINING_KNIVES  # collection: the six Table III knives
EVALUATION_KNIVES = NOVEL_KNIVES  # held out: the three Table IV knives
BEYOND_MARGIN = 0.15  # random dims "beyond the box": up to 15 % past its bounds (the evaluation's margin)
MAX_DRAWS = 100_000  # rejection sampling gives up after this many draws per placement

# Knife shapes (docs/world.md, "Knife families"). The shape seeds are split in two halves
# of draw_family's [0, 2^31): collection's seeds and evaluation's never meet, whatever the
# seeds of the two runs. A knife whose dims no training family allows keeps the paper shape.
TRAINING_SHAPE_SEEDS = (0, SHAPE_SEED_LIMIT // 2)  # [low, high)
EVALUATION_SHAPE_SEEDS = (SHAPE_SEED_LIMIT // 2, SHAPE_SEED_LIMIT)
HELD_OUT_PER_EVALUATION = 3  # knives of the held-out family an evaluation adds (as many as Table IV's)
PAPER_SHAPE = ("paper", 0)  # the shape of a knife no family can have

# Purposes of the seeded streams: a training placement and an evaluation placement never
# share a generator; a knife's shapes come from a stream apart from its poses.
_TRAINING, _EVALUATION, _DIMS, _TRAINING_SHAPES, _EVALUATION_SHAPES, _HELD_OUT_DIMS = 1, 2, 3, 4, 5, 6


class PlacementError(UserError, ValueError):
    """A placement outside the field world's reachable set."""


def in_region(x: float, y: float) -> bool:
    """(x, y) [m] lies in the region placements are drawn from (bearing and table)."""
    return (REGION_X[0] <= x <= REGION_X[1] and REGION_Y[0] <= y <= REGION_Y[1]
            and abs(math.degrees(math.atan2(y, x))) <= BEARING_MAX_DEG)


def reachable(x: float, y: float, yaw_deg: float) -> bool:
    """(x, y, yaw) is in the field world: in the region and in the measured reachable set."""
    return in_region(x, y) and ReachSet.load().contains(x, y, yaw_deg)


def check_placement(placement: Placement) -> Placement:
    """``placement`` itself, if the field world can hold it.

    Raises:
        PlacementError: its (x, y, yaw) is outside the reachable set (or the region).
    """
    if not reachable(placement.x, placement.y, placement.yaw_deg):
        raise PlacementError(f"placement x={placement.x:g} m, y={placement.y:g} m, yaw={placement.yaw_deg:g} deg "
                             "is outside the field world's reachable set (docs/world.md, docs/img/reach_map.png)")
    return placement


def _rng(seed: int, purpose: int, name: str) -> np.random.Generator:
    digest = hashlib.sha256(name.encode()).digest()
    return np.random.default_rng([seed, purpose, int.from_bytes(digest[:8], "little")])


def _knife_name(knife: KnifeDims) -> str:
    return ",".join(f"{v:.3f}" for v in knife.as_cm)


def draw_pose(rng: np.random.Generator) -> tuple[float, float, float]:
    """One (x [m], y [m], yaw [deg]) by rejection: uniform over the region's box and
    over [0, 360), rounded, kept when :func:`reachable`."""
    reach = ReachSet.load()
    low, high = reach.r_range
    x_lo, x_hi = REGION_X[0], min(REGION_X[1], high)
    for _ in range(MAX_DRAWS):
        x, y = rng.uniform(x_lo, x_hi), rng.uniform(*REGION_Y)
        yaw = rng.uniform(0.0, 360.0)
        x, y = round(x / POSITION_STEP_M) * POSITION_STEP_M, round(y / POSITION_STEP_M) * POSITION_STEP_M
        yaw = round(yaw / YAW_STEP_DEG) * YAW_STEP_DEG % 360.0
        x, y, yaw = round(x, 3), round(y, 3), round(yaw, 1)
        if low - 1e-9 <= math.hypot(x, y) and reachable(x, y, yaw):
            return x, y, yaw
    raise RuntimeError(f"no reachable placement in {MAX_DRAWS} draws")


def field_placement(knife: KnifeDims, x: float, y: float, yaw_deg: float,
                    family: str = "paper", shape_seed: int = 0) -> Placement:
    return Placement(knife, yaw_deg, x=x, y=y, world=World.FIELD.value, family=family, shape_seed=shape_seed)


def draw_shape(rng: np.random.Generator, knife: KnifeDims, evaluation: bool = False,
               family: str | None = None) -> tuple[str, int]:
    """(family, shape seed) of one placement's knife: the family uniform among those its dims
    allow other than :data:`HELD_OUT_FAMILY` (or ``family`` itself when given), the seed
    uniform in :data:`TRAINING_SHAPE_SEEDS` (``evaluation``: :data:`EVALUATION_SHAPE_SEEDS`).
    A knife no such family can have keeps :data:`PAPER_SHAPE` (docs/world.md says why).
    Always two draws from ``rng``, so a stream's later knives never depend on an earlier outcome."""
    low, high = EVALUATION_SHAPE_SEEDS if evaluation else TRAINING_SHAPE_SEEDS
    if family is not None:
        FAMILIES[family].check(knife)
        rng.integers(len(FAMILIES))  # the draw a family would have taken
        return family, low + int(rng.integers(high - low))
    try:
        name, seed = draw_family(knife, rng, exclude=(HELD_OUT_FAMILY,))
    except ValueError:
        rng.integers(len(FAMILIES)), rng.integers(SHAPE_SEED_LIMIT)
        return PAPER_SHAPE
    return name, low + seed % (high - low)


def draw_placement(rng: np.random.Generator, knife: KnifeDims, check_knife: bool = True,
                   shape: tuple[str, int] = PAPER_SHAPE) -> Placement:
    """A placement of ``knife`` (of ``shape``: family, shape seed): :func:`draw_pose` from the
    set, and (``check_knife``) kept only if the template grasps of both tasks are kinematically
    feasible for this knife, in its own shape, at this very placement
    (:func:`kbgrasp.world.reach.feasible`). The set's grid cells are interpolated between
    nodes and measured with paper-shaped corner knives: 2 of 200 draws from the set alone
    failed the stroke's path (docs/world.md), and a family's handle ends elsewhere, so every
    placement a collection or evaluation gets is checked itself."""
    from kbgrasp.world.reach import feasible

    for _ in range(1000):
        placement = field_placement(knife, *draw_pose(rng), *shape)
        if not check_knife or feasible(placement):
            return placement
    raise RuntimeError(f"no feasible placement for knife {_knife_name(knife)} ({shape[0]}) in 1000 draws")


def training_placements(seed: int, knives: Sequence[KnifeDims] | None = None,
                        per_knife: int = PLACEMENTS_PER_KNIFE, check_knife: bool = True,
                        families: bool = True) -> list[Placement]:
    """The field world's collection placements: ``per_knife`` for each knife (default the
    six Table III knives), each knife's drawn from its own seeded streams (adding a knife
    changes no other knife's placements), each checked for its knife (:func:`draw_placement`).

    ``families``: each placement's knife gets its own family and shape seed (:func:`draw_shape`:
    never the held-out family, seeds from :data:`TRAINING_SHAPE_SEEDS`); False keeps the paper
    shape (the field world's positions with the paper's knives)."""
    knives = list(knives) if knives is not None else [PRESETS[k] for k in FIELD_KNIVES]
    out = []
    for knife in knives:
        rng = _rng(seed, _TRAINING, _knife_name(knife))
        shapes = _rng(seed, _TRAINING_SHAPES, _knife_name(knife))
        for _ in range(per_knife):
            shape = draw_shape(shapes, knife) if families else PAPER_SHAPE
            out.append(draw_placement(rng, knife, check_knife, shape))
    return out


def held_out_knives(rng: np.random.Generator, n: int) -> list[KnifeDims]:
    """``n`` random knives (dims to 0.1 cm) uniform over what both the held-out family's
    ranges and the field world's dims box allow (L 24.0-32.2, W 3.8-5.6, T 1.5-2.6 cm for
    the santoku)."""
    spec = FAMILIES[HELD_OUT_FAMILY]
    family = np.array([spec.length_cm, spec.width_cm, spec.thickness_cm])  # (3, 2)
    lo = np.maximum(family[:, 0], BOX_LOW_CM)
    hi = np.minimum(family[:, 1], BOX_HIGH_CM)
    knives: list[KnifeDims] = []
    for _ in range(1000 * max(n, 1)):
        if len(knives) == n:
            break
        dims = np.clip(np.round(rng.uniform(lo, hi), 1), lo, hi)
        try:
            knife = KnifeDims(*map(float, dims))
        except ValueError:
            continue
        if spec.allows(knife):
            knives.append(knife)
    if len(knives) < n:
        raise ValueError(f"could not draw {n} knives of the held-out family {HELD_OUT_FAMILY}")
    return knives


def box_knives(rng: np.random.Generator, n: int, beyond: bool) -> list[KnifeDims]:
    """``n`` random knives (dims to 0.1 cm) uniform inside the field world's dims box, or
    (``beyond``) in the box stretched by :data:`BEYOND_MARGIN` and not inside it."""
    return knives_in_box(rng, n, np.array(BOX_LOW_CM), np.array(BOX_HIGH_CM), BEYOND_MARGIN, beyond)


def knives_in_box(rng: np.random.Generator, n: int, lo: np.ndarray, hi: np.ndarray, margin: float,
                  beyond: bool, beyond_word: str = "beyond") -> list[KnifeDims]:
    """``n`` buildable knives (dims rounded to 0.1 cm) drawn uniformly inside the dims box
    [``lo``, ``hi``] [cm], or (``beyond``) in the box stretched by ``margin`` of each bound and
    not inside it (rejection sampling); ``beyond_word`` names the outer region in the error."""
    from kbgrasp.knife.geometry import build_knife

    out_lo, out_hi = (lo * (1 - margin), hi * (1 + margin)) if beyond else (lo, hi)
    knives: list[KnifeDims] = []
    for _ in range(1000 * max(n, 1)):
        if len(knives) == n:
            break
        dims = np.round(rng.uniform(out_lo, out_hi), 1)
        inside = bool(np.all((dims >= lo) & (dims <= hi)))
        if inside == beyond:
            continue
        try:
            knife = KnifeDims(*map(float, dims))
            build_knife(knife)
        except ValueError:
            continue
        knives.append(knife)
    if len(knives) < n:
        raise ValueError(f"could not draw {n} buildable knives {beyond_word if beyond else 'inside'} the box")
    return knives


def evaluation_placements(seed: int, knives: Sequence[KnifeDims] | None = None, per_knife: int = 12,
                          random_inside: int = 0, random_beyond: int = 0,
                          check_knife: bool = True, held_out: int = HELD_OUT_PER_EVALUATION,
                          families: bool = True) -> list[Placement]:
    """Held-out placements of the field world for evaluation.

    Args:
        knives: the knives to place (default: the three Table IV knives), ``per_knife`` each.
        random_inside, random_beyond: how many more knives of random dims to add, inside
            the field world's dims box and beyond it (:func:`box_knives`), ``per_knife`` each.
        check_knife: keep a drawn pose only if the template grasps of both tasks are
            feasible for *this* knife, in its own shape, at it (kinematics,
            :func:`draw_placement`); a knife beyond the box is not covered by the set's corner knives.
        held_out: how many knives of the held-out family (:data:`HELD_OUT_FAMILY`) to add, of
            random dims inside its ranges and the box (:func:`held_out_knives`), ``per_knife`` each.
        families: False keeps every knife in the paper shape (and adds no held-out family).

    Every placement's knife gets a family and a shape seed (:func:`draw_shape`): the held-out
    family's knives that family, every other knife a training family its dims allow (or the
    paper shape where none does); every seed from :data:`EVALUATION_SHAPE_SEEDS`, which
    collection never draws. The placement carries its family and seed
    (:func:`placement_record` gives them for a trial's JSON row). Drawn from streams of their
    own (never the training placements' generators), seeded: the same arguments give the
    same placements.
    """
    knives = list(knives) if knives is not None else [PRESETS[k] for k in EVALUATION_KNIVES]
    dims_rng = _rng(seed, _DIMS, "random knives")
    knives += box_knives(dims_rng, random_inside, beyond=False) + box_knives(dims_rng, random_beyond, beyond=True)
    plan: list[tuple[KnifeDims, str | None]] = [(k, None) for k in knives]
    if families and held_out:
        plan += [(k, HELD_OUT_FAMILY) for k in held_out_knives(_rng(seed, _HELD_OUT_DIMS, "held-out"), held_out)]
    out = []
    for knife, family in plan:
        name = _knife_name(knife) + (f"|{family}" if family else "")
        rng = _rng(seed, _EVALUATION, name)
        shapes = _rng(seed, _EVALUATION_SHAPES, name)
        for _ in range(per_knife):
            shape = draw_shape(shapes, knife, evaluation=True, family=family) if families else PAPER_SHAPE
            out.append(draw_placement(rng, knife, check_knife, shape))
    return out


def placement_record(placement: Placement) -> dict:
    """What a trial's JSON row says of its placement: world, position [m], yaw [deg], the
    knife's dims [cm], and its hidden shape (family, shape seed, whether the family is held
    out of collection), so an evaluation can report success per family."""
    return {
        "world": placement.world,
        "x_m": float(placement.x),
        "y_m": float(placement.y),
        "yaw_deg": float(placement.yaw_deg),
        "knife_cm": [float(v) for v in placement.knife.as_cm],
        "family": placement.family,
        "shape_seed": int(placement.shape_seed),
        "held_out_family": placement.family == HELD_OUT_FAMILY,
    }
