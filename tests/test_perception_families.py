"""The estimator on every knife family, in the field world (its board on the table beside the
foam), held to the aims of issue 13 (or the bounds docs/perception.md gives a cause for).

The default suite runs a deterministic sample of the 432 cases of
:func:`kbgrasp.perception.sweep.family_cases` (every 17th: each family, yaws all round, every
spot) and of the presets' 324 (every 27th); benchmarks/perception.py --families / --sweep runs
them all. A rounded handle's T is held to its bound like every other quantity: the robot-side
camera sees the side the far pair does not (it was an expected failure before).
"""

from __future__ import annotations

import numpy as np
import pytest

from kbgrasp.perception import Perceived, perceive
from kbgrasp.perception.sweep import AIMS, BOUNDS, family_cases, preset_cases
from kbgrasp.sim.scene import build_scene
from kbgrasp.sim.trial import perception_error

FAMILY_SAMPLE = [(n, name, p) for n, (name, p) in enumerate(family_cases()) if n % 17 == 7]
PRESET_SAMPLE = [(n, name, p) for n, (name, p) in enumerate(preset_cases()) if n % 27 == 13]


def test_the_bounds_are_at_most_twice_the_aims():
    for key, aim in AIMS.items():
        assert aim <= BOUNDS[key] <= 2 * aim, key


def test_the_sample_covers_every_family_and_spot():
    families = {p.family for _, _, p in FAMILY_SAMPLE}
    assert families == {"chef", "santoku", "bread", "cleaver", "utility"}
    assert len({(p.x, p.y) for _, _, p in FAMILY_SAMPLE}) == 5
    assert len({p.yaw_deg for _, _, p in FAMILY_SAMPLE}) >= 12
    assert len(FAMILY_SAMPLE) >= 24


def _check(n: int, placement) -> None:
    scene = build_scene(placement)
    perceived = perceive(scene, rng=n)  # the benchmark's seed: case n
    assert isinstance(perceived, Perceived), perceived
    error = perception_error(placement, scene.pose.pos, perceived)
    assert abs(error["yaw_deg"]) < 90.0, f"handle and tip flipped: {error}"
    for key, bound in BOUNDS.items():
        assert abs(error[key]) <= bound, f"{key}: {error}"


@pytest.mark.parametrize("n,name,placement", FAMILY_SAMPLE,
                         ids=[f"{name}-yaw{p.yaw_deg:g}-at{p.x},{p.y}" for _, name, p in FAMILY_SAMPLE])
def test_families_within_the_bounds(n, name, placement):
    _check(n, placement)


@pytest.mark.parametrize("n,name,placement", PRESET_SAMPLE,
                         ids=[f"{name}-yaw{p.yaw_deg:g}-at{p.x},{p.y}" for _, name, p in PRESET_SAMPLE])
def test_presets_within_the_bounds(n, name, placement):
    _check(n, placement)


def test_the_board_beside_a_narrow_knife_is_not_the_knife():
    """A narrow bread knife whose board stands as tall as it and 15 mm from the foam (the cases
    that failed when the board and the foam were one cluster): the board's wide level top is
    found and removed, and the knife is made out."""
    from kbgrasp.knife.dims import PRESETS
    from kbgrasp.perception import capture, estimate
    from kbgrasp.perception.estimate import scene_points, wide_tops
    from kbgrasp.sim.scene import Placement, board_frame

    placement = Placement(PRESETS["train-4"], 180.0, 0.9, 0.35, "bread", 6, "field")
    scene = build_scene(placement)
    frames = capture(scene, scene.new_data(), np.random.default_rng(2))
    tops = wide_tops(scene_points(frames)[0])
    board = board_frame(scene.pose)
    assert len(tops) == 1
    rect, extents, top = tops[0]
    assert abs(top - board.top) < 0.003
    assert np.hypot(*(rect[:2, 2] - board.centre[:2])) < 0.01
    seen = estimate(frames)
    assert isinstance(seen, Perceived), seen
    assert seen.diagnostics["wide_tops_removed"] == 1


def test_the_boards_opening_by_distance_transforms_is_scipys():
    """estimate._disk_opening (two distance transforms) gives scipy's opening with the disk, cell for cell."""
    import scipy.ndimage

    from kbgrasp.perception.estimate import _disk, _disk_opening

    rng = np.random.default_rng(3)
    for _ in range(40):
        mask = scipy.ndimage.binary_closing(rng.random((int(rng.integers(20, 90)), int(rng.integers(20, 90))))
                                            < rng.uniform(0.6, 0.97))
        mask[5:30, 5:25] |= rng.random() < 0.5  # a board-sized top now and then
        np.testing.assert_array_equal(_disk_opening(mask, 6.25),
                                      scipy.ndimage.binary_opening(mask, structure=_disk(6.25)))
