"""The estimator's test cases: renders of the presets and of every knife family, at yaws all
round and placements over the field (benchmarks/perception.py runs them all, the tests a
deterministic sample; docs/perception.md reports the distribution).

Each case is (name, placement); every yaw of :data:`YAWS` (every 10 deg) is rendered at one of
the :data:`SPOTS` in turn, the sensor's error seeded by the case's index.
"""

from __future__ import annotations

from collections.abc import Iterator

from kbgrasp.knife.dims import PRESETS
from kbgrasp.knife.families import compatible_families
from kbgrasp.sim.scene import Placement

# The paper's spot and four toward the field's corners (x 0.45-0.95 m, |y| <= 0.45 m).
SPOTS: tuple[tuple[float, float], ...] = ((0.70, 0.0), (0.50, 0.35), (0.90, -0.35), (0.50, -0.35), (0.90, 0.35))
YAWS: tuple[float, ...] = tuple(float(10 * i) for i in range(36))
# The aims of issue 13 (|perceived - true|): dims and the box centre's distance [mm], yaw [deg].
AIMS: dict[str, float] = {"length_mm": 5.0, "width_mm": 5.0, "thickness_mm": 3.0, "position_mm": 5.0,
                          "yaw_deg": 3.0}


def preset_cases(yaws: tuple[float, ...] = YAWS) -> Iterator[tuple[str, Placement]]:
    """The 9 presets (the paper's shape, the paper world) at every yaw, the spots in turn."""
    for k, name in enumerate(PRESETS):
        for i, yaw in enumerate(yaws):
            x, y = SPOTS[(i + k) % len(SPOTS)]
            yield name, Placement(PRESETS[name], yaw, x, y)


def family_cases(yaws: tuple[float, ...] = YAWS) -> Iterator[tuple[str, Placement]]:
    """Every family each preset allows, at every yaw (shape seed: the yaw's index), the spots in
    turn, in the field world (its cutting board on the table beside the foam)."""
    n = 0
    for name, dims in PRESETS.items():
        for family in compatible_families(dims):
            for i, yaw in enumerate(yaws):
                x, y = SPOTS[n % len(SPOTS)]
                n += 1
                yield f"{name}/{family}", Placement(dims, yaw, x, y, family, i, "field")
# What the tests enforce: the aims, or (docs/perception.md, "Where the bounds are looser",
# gives each cause) looser, never more than twice the aim.
BOUNDS: dict[str, float] = {"length_mm": 10.0, "width_mm": 5.0, "thickness_mm": 6.0, "position_mm": 10.0,
                            "yaw_deg": 6.0}
