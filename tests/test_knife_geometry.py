"""Procedural knives: bbox, frame, masses, edge profile and collision pieces."""

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kbgrasp.knife import geometry as kg
from kbgrasp.knife.dims import (
    MAX_LENGTH_CM,
    MAX_THICKNESS_CM,
    MAX_WIDTH_CM,
    MIN_LENGTH_CM,
    MIN_THICKNESS_CM,
    MIN_WIDTH_CM,
    PRESETS,
    KnifeDims,
)

BBOX_TOLERANCE_M = 0.5e-3


def expected_bounds(dims: KnifeDims) -> np.ndarray:
    """The bbox the frame convention prescribes: x length, y thickness, z width, centred."""
    length, width, thickness = dims.as_m
    half = np.array([length, thickness, width]) / 2
    return np.array([-half, half])


@st.composite
def valid_dims(draw) -> KnifeDims:
    length = draw(st.floats(MIN_LENGTH_CM, MAX_LENGTH_CM))
    width = draw(st.floats(MIN_WIDTH_CM, min(MAX_WIDTH_CM, length)))
    thickness = draw(st.floats(MIN_THICKNESS_CM, min(MAX_THICKNESS_CM, width)))
    return KnifeDims(length, width, thickness)


@pytest.fixture(scope="module", params=list(PRESETS))
def preset(request) -> kg.KnifeGeometry:
    return kg.build_knife(PRESETS[request.param])


def test_preset_bbox_matches_dims(preset):
    assert np.abs(preset.mesh.bounds - expected_bounds(preset.dims)).max() <= BBOX_TOLERANCE_M
    assert preset.mesh.is_watertight and preset.mesh.body_count == 1


@settings(max_examples=25, deadline=None)
@given(valid_dims())
def test_random_dims_bbox_matches(dims):
    geom = kg.build_knife(dims)
    assert np.abs(geom.mesh.bounds - expected_bounds(dims)).max() <= BBOX_TOLERANCE_M
    assert geom.mesh.is_watertight and geom.mesh.body_count == 1
    assert geom.handle_thickness > geom.bolster_thickness > geom.blade_thickness


def test_preset_mass_is_plausible_and_sum_of_parts(preset):
    assert set(preset.part_mass) == set(kg.PARTS)
    assert 0.080 <= preset.mass <= 0.400
    assert preset.mass == pytest.approx(sum(preset.part_mass.values()), rel=1e-12)
    assert all(mass > 0 for mass in preset.part_mass.values())


def test_part_masses_match_the_drawn_shapes(preset):
    """Blade: straight rectangle plus the area under the u**p curve; bolster: a box; at their densities."""
    length, width, thickness = preset.dims.as_m
    heel, tip = preset.blade_x
    straight = preset.straight_edge_x[1] - heel
    belly = tip - preset.straight_edge_x[1]
    blade_area = straight * width + belly * width * (1 - 1 / (kg.EDGE_CURVE_EXPONENT + 1))
    blade_mass = blade_area * preset.blade_thickness * kg.STEEL_DENSITY
    assert preset.part_mass["blade"] == pytest.approx(blade_mass, rel=2e-3)
    bolster_volume = np.ptp(preset.bolster_x) * np.ptp(preset.bolster_z) * preset.bolster_thickness
    assert preset.part_mass["bolster"] == pytest.approx(bolster_volume * kg.STEEL_DENSITY, rel=1e-9)
    # The union lost nothing: visual volume = sum of part volumes.
    densities = {"blade": kg.STEEL_DENSITY, "bolster": kg.STEEL_DENSITY, "handle": kg.HANDLE_DENSITY}
    part_volume = sum(preset.part_mass[p] / densities[p] for p in kg.PARTS)
    assert preset.mesh.volume == pytest.approx(part_volume, rel=1e-6)


def test_com_and_inertia_agree_with_mujoco_mesh_inertia():
    """An independent computation: MuJoCo's own mesh inertia of the three parts at their densities."""
    geom = kg.build_knife(PRESETS["train-2"])
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="k")
    body.add_freejoint()
    for part in kg.PARTS:
        section = _part_mesh(geom, part)
        mesh = spec.add_mesh(name=part)
        mesh.uservert = section.vertices.flatten()
        mesh.userface = section.faces.flatten()
        density = kg.HANDLE_DENSITY if part == "handle" else kg.STEEL_DENSITY
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=part, density=density)
    model = spec.compile()
    assert model.body_mass[1] == pytest.approx(geom.mass, rel=1e-3)
    np.testing.assert_allclose(model.body_ipos[1], geom.com, atol=1e-5)
    inertia = principal_to_full(model.body_inertia[1], model.body_iquat[1])
    np.testing.assert_allclose(inertia, geom.inertia, rtol=0, atol=1e-3 * np.abs(geom.inertia).max())


def principal_to_full(diagonal: np.ndarray, iquat: np.ndarray) -> np.ndarray:
    """MuJoCo's principal inertia and its frame back to a full tensor in the body frame."""
    axes = np.zeros(9)
    mujoco.mju_quat2Mat(axes, iquat)
    axes = axes.reshape(3, 3)
    return axes @ np.diag(diagonal) @ axes.T


def _part_mesh(geom: kg.KnifeGeometry, part: str):
    """The visual mesh clipped to one part's x range (parts do not overlap in x)."""
    ranges = {"blade": geom.blade_x, "bolster": geom.bolster_x, "handle": geom.handle_x}
    lo, hi = ranges[part]
    cut = geom.mesh.slice_plane([lo, 0, 0], [1, 0, 0], cap=True)
    return cut.slice_plane([hi, 0, 0], [-1, 0, 0], cap=True)


def test_straight_edge_is_flat_at_minus_half_width(preset):
    heel, belly = preset.straight_edge_x
    assert preset.edge_z == -preset.dims.as_m[1] / 2 and preset.spine_z == preset.dims.as_m[1] / 2
    assert heel == preset.blade_x[0]
    assert belly - heel >= 0.25 * np.ptp(preset.blade_x)  # room for a 10 mm foam slot and more
    np.testing.assert_array_equal(preset.z_edge(np.linspace(heel, belly, 50)), preset.edge_z)
    # The mesh really has its edge on that line over the whole straight range.
    # (manifold3d's union moves vertices by up to ~1e-9 m, hence the 1 um tolerance)
    on_edge = preset.mesh.vertices[np.isclose(preset.mesh.vertices[:, 2], preset.edge_z, atol=1e-6)]
    assert on_edge[:, 0].min() <= heel + 1e-6 and on_edge[:, 0].max() >= belly - 1e-6
    # The collision box over it is flat at the same height, so the edge can sit in a slot.
    first = preset.collision[0]
    assert first.name == "blade_0"
    np.testing.assert_allclose(first.bounds[:, 0], (heel, belly), atol=1e-12)
    assert first.bounds[0, 2] == pytest.approx(preset.edge_z, abs=1e-12)


def test_edge_curves_up_to_the_tip_at_the_spine(preset):
    belly, tip = preset.straight_edge_x[1], preset.blade_x[1]
    z = preset.z_edge(np.linspace(belly, tip, 100))
    assert np.all(np.diff(z) > 0)
    assert z[-1] == pytest.approx(preset.spine_z)
    assert tip == pytest.approx(preset.dims.as_m[0] / 2)
    with pytest.raises(ValueError, match="within the blade"):
        preset.z_edge(preset.handle_x[0])


def test_handle_is_the_thickest_part_and_blade_is_thin(preset):
    """Cross-sections of the mesh: the handle spans T, the blade only its 2 mm."""
    y_extent = {}
    for part, (lo, hi) in {"blade": preset.straight_edge_x, "handle": preset.handle_x}.items():
        section = preset.mesh.section(plane_origin=[(lo + hi) / 2, 0, 0], plane_normal=[1, 0, 0])
        y_extent[part] = np.ptp(section.vertices[:, 1])
    assert y_extent["handle"] == pytest.approx(preset.dims.as_m[2], abs=1e-6)
    assert y_extent["blade"] == pytest.approx(preset.blade_thickness, abs=1e-6)
    assert preset.blade_thickness < preset.bolster_thickness < preset.handle_thickness == preset.dims.as_m[2]


def test_parts_line_up_along_the_knife(preset):
    length, width, _ = preset.dims.as_m
    assert preset.handle_x[0] == pytest.approx(-length / 2)
    assert preset.handle_x[1] == pytest.approx(preset.bolster_x[0])
    assert preset.bolster_x[1] == pytest.approx(preset.blade_x[0])
    assert preset.handle_z[1] == pytest.approx(preset.spine_z)
    assert 0 < preset.handle_height <= min(width, kg.HANDLE_MAX_HEIGHT_M) + 1e-12
    assert preset.bolster_z == preset.handle_z
    np.testing.assert_allclose(preset.handle_center, [np.mean(preset.handle_x), 0, np.mean(preset.handle_z)])
    # Balance point between the heel and the middle of the blade, as kitchen knives are.
    assert preset.bolster_x[0] < preset.com[0] < np.mean(preset.blade_x)


def test_collision_pieces_are_labelled_boxes_inside_the_bbox(preset):
    names = [box.name for box in preset.collision]
    assert len(set(names)) == len(names)
    assert {box.part for box in preset.collision} == set(kg.PARTS)
    assert preset.collision_names("bolster") == ("bolster",)
    assert preset.collision_names("handle") == ("handle_0",)
    blades = preset.collision_names("blade")
    assert blades == tuple(f"blade_{i}" for i in range(len(blades)))
    with pytest.raises(ValueError, match="unknown knife part"):
        preset.collision_names("tang")
    bounds = expected_bounds(preset.dims)
    thickness = {"blade": preset.blade_thickness, "bolster": preset.bolster_thickness,
                 "handle": preset.handle_thickness}
    for box in preset.collision:
        assert min(box.half_size) > 0
        assert np.all(box.bounds[0] >= bounds[0] - 1e-12) and np.all(box.bounds[1] <= bounds[1] + 1e-12)
        assert box.half_size[1] == pytest.approx(thickness[box.part] / 2)


def test_blade_boxes_follow_the_edge_within_tolerance(preset):
    blades = [box for box in preset.collision if box.part == "blade"]
    x_ranges = np.array([box.bounds[:, 0] for box in blades])
    np.testing.assert_allclose(x_ranges[1:, 0], x_ranges[:-1, 1], atol=1e-12)  # contiguous strips
    np.testing.assert_allclose([x_ranges[0, 0], x_ranges[-1, 1]], preset.blade_x, atol=1e-12)
    for box in blades:
        assert box.bounds[1, 2] == pytest.approx(preset.spine_z)
        x = np.linspace(*box.bounds[:, 0], 40)
        assert np.abs(preset.z_edge(x) - box.bounds[0, 2]).max() <= kg.EDGE_TOLERANCE_M + 1e-12


def test_boxes_cover_the_mesh_closely(preset):
    """Every mesh vertex is within the edge tolerance of some box; volumes agree within 1 %."""
    lo = np.array([box.bounds[0] for box in preset.collision])
    hi = np.array([box.bounds[1] for box in preset.collision])
    points = preset.mesh.vertices[:, None, :]
    distance = np.linalg.norm(np.maximum(np.maximum(lo - points, 0), points - hi), axis=2).min(axis=1)
    assert distance.max() <= kg.EDGE_TOLERANCE_M + 1e-9
    box_volume = sum(8 * math.prod(box.half_size) for box in preset.collision)
    assert box_volume == pytest.approx(preset.mesh.volume, rel=0.01)


def test_geometry_is_frozen(preset):
    with pytest.raises(AttributeError):
        preset.mass = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        preset.com[0] = 1.0
    with pytest.raises(TypeError):
        preset.part_mass["blade"] = 1.0  # type: ignore[index]
