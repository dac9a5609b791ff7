"""Perception: the cameras' calibration, the sensor model, the estimator's aims, acting on it.

The default suite runs a subset of the sweep (presets x yaws x spots of the field); the whole
sweep (9 presets x 36 yaws) is benchmarks/perception.py --sweep, whose distribution
docs/perception.md reports.
"""

from __future__ import annotations

import numpy as np
import pytest

from kbgrasp.knife.dims import PRESETS
from kbgrasp.perception import Perceived, PerceptionFailure, capture, estimate, perceive, rig_for
from kbgrasp.perception.render import sensor_depth
from kbgrasp.perception.sweep import AIMS, BOUNDS
from kbgrasp.sim.cameras import CAMERAS, D435
from kbgrasp.sim.scene import Placement, build_scene
from kbgrasp.sim.smoke import scripted_grasp
from kbgrasp.sim.trial import perception_error, run_trial
from kbgrasp.tasks import Task

# The aims of issue 13, and where a bound is looser (docs/perception.md says why; never
# more than twice the aim): kbgrasp.perception.sweep.BOUNDS. The paper's shape is held to
# the aims but for L (its tip).
PAPER_BOUNDS = {**AIMS, "length_mm": BOUNDS["length_mm"]}


@pytest.fixture(scope="module")
def paper_scene():
    return build_scene(Placement(PRESETS["train-1"], 40.0))


def test_intrinsics_match_the_rendered_depth(paper_scene):
    """A world point projected with our K and extrinsics lands where the rendered depth says it is."""
    data = paper_scene.new_data()
    rig = rig_for(paper_scene.model)
    top_of_handle = paper_scene.pose.to_world(paper_scene.pose.geometry.handle_center
                                              + [0, 0, 0.5 * paper_scene.pose.geometry.handle_height])
    for mount in CAMERAS:
        depth = rig.true_depth(data, mount)
        (u, v), z = mount.project(top_of_handle[None])[0][0], mount.project(top_of_handle[None])[1][0]
        assert 0 <= u < mount.sensor.width and 0 <= v < mount.sensor.height
        assert abs(depth[int(v), int(u)] - z) < 0.01  # the handle's top, not the table behind it


def test_window_is_the_full_images_pixels(paper_scene):
    data = paper_scene.new_data()
    rig = rig_for(paper_scene.model)
    mount = CAMERAS[0]
    full = rig.true_depth(data, mount)
    u0, v0, w, h = rig.find_window(data, mount)
    assert w * h < 0.2 * full.size  # the point of the window
    np.testing.assert_allclose(rig.true_depth(data, mount, (u0, v0, w, h)), full[v0:v0 + h, u0:u0 + w], atol=1e-5)


def test_the_floor_drawn_as_a_box_gives_the_planes_depth(paper_scene, monkeypatch):
    """The perception passes draw each plane (the floor) as a box out past the sensor's range
    (MuJoCo's plane is some 10^4 quads): every pixel the sensor can measure has the plane's depth."""
    data = paper_scene.new_data()
    rig = rig_for(paper_scene.model)
    mount = CAMERAS[1]
    boxed = rig.true_depth(data, mount, scale=2)
    monkeypatch.setattr(rig, "_planes_as_boxes", lambda mount: None)
    plane = rig.true_depth(data, mount, scale=2)
    seen = (plane <= mount.sensor.max_range) | (boxed <= mount.sensor.max_range)
    assert seen.mean() > 0.5 and (plane[seen] > 1.3).mean() > 0.3  # much of it is the floor
    np.testing.assert_allclose(boxed[seen], plane[seen], atol=1e-5)


def test_no_site_is_drawn(paper_scene):
    """Sites are markers (the knife's centre of mass, its box centre), nothing a camera sees."""
    import mujoco

    rig = rig_for(paper_scene.model)
    assert paper_scene.model.nsite > 0
    rig._update(paper_scene.new_data(), CAMERAS[0], depth=True)
    kinds = {int(rig.scene.geoms[i].objtype) for i in range(rig.scene.ngeom)}
    assert int(mujoco.mjtObj.mjOBJ_SITE) not in kinds and int(mujoco.mjtObj.mjOBJ_GEOM) in kinds


def test_sensor_model_is_seeded_and_follows_the_sheet():
    mount = CAMERAS[0]
    depth = np.full((200, 300), 1.0, dtype=np.float32)
    a = sensor_depth(depth, mount, np.random.default_rng(5))
    b = sensor_depth(depth, mount, np.random.default_rng(5))
    c = sensor_depth(depth, mount, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    band = int(np.ceil(D435.left_band_px(1.0)))
    assert (a[:, :band - 1] == 0).all() and (a[:, band + 1:] > 0).all()  # the left band at 1 m
    rms = np.sqrt(np.mean((a[:, band + 1:] - 1.0) ** 2))
    assert rms == pytest.approx(D435.depth_rms(1.0), rel=0.1)  # 2.5 mm at 1 m (and the 1 mm rounding)
    assert np.allclose(np.round(a / 0.001) * 0.001, a, atol=1e-6)
    far = sensor_depth(np.full((10, 10), 4.0, np.float32), mount, np.random.default_rng(0), u0=500)
    assert (far == 0).all()  # beyond the maximum range
    step = np.ones((20, 20), np.float32)
    step[:, 10:] = 1.2
    edge = sensor_depth(step, mount, np.random.default_rng(0), u0=500)
    assert (edge[:, 9:11] == 0).all()  # both sides of a depth edge dropped


CASES = [  # (knife, yaw, x, y): presets, yaws all round, spots over the field
    ("train-1", 0.0, 0.70, 0.0), ("train-2", 50.0, 0.50, 0.35), ("train-3", 130.0, 0.90, -0.35),
    ("train-4", 200.0, 0.50, -0.35), ("train-5", 250.0, 0.90, 0.35), ("train-6", 310.0, 0.70, 0.0),
    ("novel-1", 90.0, 0.60, 0.20), ("novel-2", 170.0, 0.80, -0.15), ("novel-3", 340.0, 0.70, 0.0),
    ("train-1", 100.0, 0.45, 0.45), ("novel-3", 220.0, 0.95, -0.45),  # the field's corners
]


@pytest.mark.parametrize("knife,yaw,x,y", CASES)
def test_estimate_within_the_aims(knife, yaw, x, y):
    placement = Placement(PRESETS[knife], yaw, x, y)
    scene = build_scene(placement)
    perceived = perceive(scene, rng=int(yaw))
    assert isinstance(perceived, Perceived), perceived
    error = perception_error(placement, scene.pose.pos, perceived)
    assert abs(error["yaw_deg"]) < 90.0, f"handle and tip flipped: {error}"
    for key, bound in PAPER_BOUNDS.items():
        assert abs(error[key]) <= bound, f"{key}: {error}"
    # The yaw axis of Placement, through the paper shape's heel, comes back too.
    assert np.hypot(perceived.x - x, perceived.y - y) < 0.012


def test_the_field_worlds_board_is_seen_and_told_from_the_knife():
    """The field world's board lies on the table beside the foam (as tall as the knife): it is
    drawn, and the estimator still takes the knife (a board's top is wider than a knife's)."""
    placement = Placement(PRESETS["train-4"], 160.0, 0.7, 0.0, world="field")
    scene = build_scene(placement)
    frames = capture(scene, scene.new_data(), np.random.default_rng(1))
    paper = build_scene(Placement(PRESETS["train-4"], 160.0, 0.7, 0.0))
    paper_frames = capture(paper, paper.new_data(), np.random.default_rng(1))
    assert frames[0].depth.size > paper_frames[0].depth.size  # the board widens the window
    perceived = estimate(frames)
    assert isinstance(perceived, Perceived), perceived
    error = perception_error(placement, scene.pose.pos, perceived)
    for key, bound in PAPER_BOUNDS.items():
        assert abs(error[key]) <= bound, f"{key}: {error}"


def test_same_seed_same_estimate(paper_scene):
    a, b = perceive(paper_scene, rng=11), perceive(paper_scene, rng=11)
    assert (a.dims, a.center, a.yaw_deg) == (b.dims, b.center, b.yaw_deg)


def test_no_knife_in_view_is_a_failure_with_a_reason():
    off_table = build_scene(Placement(PRESETS["train-1"], 0.0, 2.0, 0.0))
    failure = perceive(off_table, rng=0)
    assert isinstance(failure, PerceptionFailure)
    assert "no object" in failure.reason
    record = run_trial(off_table, Task.DELIVERY, scripted_grasp(off_table.pose, Task.DELIVERY), perceived=failure)
    assert not record.result.success
    assert (record.result.stage, record.result.reason) == ("perception", failure.reason)
    assert record.perception_row()["failure"] == failure.reason


def test_only_the_robot_in_view_is_a_failure(paper_scene):
    """Frames with nothing on the table (the knife's window blanked) say so, never crash."""
    frames = capture(paper_scene, paper_scene.new_data(), np.random.default_rng(0))
    blank = [type(f)(f.mount, np.zeros_like(f.depth), f.origin) for f in frames]
    assert isinstance(estimate(blank), PerceptionFailure)
    assert isinstance(estimate([]), PerceptionFailure)


def test_hand_is_placed_from_the_perceived_pose(paper_scene):
    """The same grasp succeeds from the camera's estimate, and fails when the estimate is 4 cm off:
    the hand goes where the robot believes the knife is, the physics holds the true one."""
    perceived = perceive(paper_scene, rng=3)
    grasp = scripted_grasp(paper_scene.pose, Task.DELIVERY)
    seen = run_trial(paper_scene, Task.DELIVERY, grasp, perceived=perceived)
    assert seen.result.success, seen.result.reason
    row = seen.perception_row()
    assert row["true"]["yaw_deg"] == 40.0 and row["perceived"]["dims_cm"] == list(perceived.dims.as_cm)
    normal = np.array([-np.sin(np.radians(40.0)), np.cos(np.radians(40.0)), 0.0])
    off = Perceived(perceived.dims, tuple(np.add(perceived.center, 0.04 * normal)), perceived.yaw_deg,
                    perceived.x, perceived.y, perceived.points)
    missed = run_trial(paper_scene, Task.DELIVERY, grasp, perceived=off)
    assert not missed.result.success
    assert missed.perception_row()["error"]["position_mm"] > 35.0


def test_a_rebound_rig_draws_what_a_fresh_one_draws(paper_scene):
    """The rig of one scene, rebound to another knife's scene, uploads that knife's mesh."""
    from kbgrasp.perception.render import CameraRig

    rig_for(paper_scene.model)
    other = build_scene(Placement(PRESETS["novel-3"], 250.0, 0.8, 0.25))
    data = other.new_data()
    rebound = rig_for(other.model)
    assert rebound.model is other.model
    seen = rebound.true_depth(data, CAMERAS[1])
    fresh = CameraRig(other.model)
    try:
        np.testing.assert_array_equal(fresh.true_depth(data, CAMERAS[1]), seen)
    finally:
        fresh.close()


def test_a_rig_makes_every_cameras_ray_tables_when_it_is_made(paper_scene, monkeypatch):
    """The ray tables (~50 ms a camera) are made once per process with the rig, the on-demand
    cameras' too: no trial's perception pays for them (the first robot-side view did)."""
    from kbgrasp.perception import render

    monkeypatch.setattr(render, "_RAYS", {})
    rig = render.CameraRig(paper_scene.model)
    try:
        def recompute(mount):
            raise AssertionError(f"{mount.name}'s rays computed after the rig was made")

        monkeypatch.setattr(render, "pixel_rays", recompute)
        for mount in CAMERAS:
            assert render.ray_heights(mount).shape == (mount.sensor.height, mount.sensor.width)
            if not mount.on_demand:
                render.coarse_rays(mount)
        assert any(m.on_demand for m in CAMERAS)
    finally:
        rig.close()


def test_two_faces_only_when_cameras_on_both_sides_saw_them(monkeypatch):
    """A rounded handle seen by cameras on one side only: its points straddle the axis through
    the top (the near side and a far shoulder), which is not two side faces."""
    import importlib

    est = importlib.import_module("kbgrasp.perception.estimate")  # the module (the package exports the function)
    monkeypatch.setattr(est, "_dropped_width", lambda *args, **kwargs: 0.0)
    rng = np.random.default_rng(0)
    side = np.concatenate([rng.normal(-0.008, 0.0005, 200), rng.normal(0.003, 0.0005, 60)])
    top = rng.uniform(-0.006, 0.004, 200)
    diag: dict = {}
    est._thickness(side, top, [], np.zeros(3), diag, plane=None, two_sides=True)
    assert diag["thickness_from"] == "two faces"
    diag = {}
    est._thickness(side, top, [], np.zeros(3), diag, plane=None, two_sides=False)
    assert diag["thickness_from"] != "two faces"


def _field_points() -> np.ndarray:
    xs, ys, zs = np.linspace(0.45, 0.95, 11), np.linspace(-0.45, 0.45, 19), (0.01, 0.08, 0.15)
    return np.array([(x, y, z) for x in xs for y in ys for z in zs])


def test_every_camera_sees_the_whole_field_and_the_robot_side_past_the_arm():
    """Every camera holds the whole field (x 0.45-0.95 m, |y| <= 0.45 m, up to 15 cm) in its image
    within the sensor's range; the standing pair's lines of sight clear the arm at home
    everywhere, each robot-side camera's on its own half and 10 cm past the middle, and every
    field point is clear for one of the two (the estimator asks only for one whose line clears)."""
    from kbgrasp.perception.known import clear_of_robot
    from kbgrasp.sim.cameras import ON_DEMAND, STANDING

    field = _field_points()
    assert len(STANDING) == 2 and len(ON_DEMAND) == 2
    for mount in CAMERAS:
        uv, z = mount.project(field)
        s = mount.sensor
        assert ((uv[:, 0] >= 0) & (uv[:, 0] < s.width) & (uv[:, 1] >= 0) & (uv[:, 1] < s.height)).all(), mount.name
        assert ((z > s.min_range) & (z < s.max_range)).all(), mount.name
    for mount in STANDING:
        assert all(clear_of_robot(mount.pos, p) for p in field), mount.name
    clear = {m.name: np.array([clear_of_robot(m.pos, p) for p in field]) for m in ON_DEMAND}
    for mount in ON_DEMAND:
        own = np.sign(mount.pos[1]) * field[:, 1] >= -0.10
        assert clear[mount.name][own].all(), mount.name
    assert np.logical_or(*clear.values()).all()
    # The slab test itself: through the arm's upper link, and beside it.
    assert not clear_of_robot((0.1, 0.6, 0.8), (0.45, -0.45, 0.08))
    assert clear_of_robot((0.1, 0.6, 0.8), (0.45, 0.45, 0.08))


def test_a_handle_seen_from_one_side_is_looked_at_from_the_other():
    """A rounded (oval) handle lying across the line to the robot: the far pair sees one side of
    it, the estimator asks for the robot-side camera on the other side (its window over the
    handle only), and T is within its aim (it came out 8.4 mm thin from one side). The standing
    cameras' frames, and so their noise draws, are those of a capture without it."""
    from kbgrasp.perception import perceive_frames
    from kbgrasp.perception.sweep import family_cases

    n, (_, placement) = 63, list(family_cases())[63]  # train-2/cleaver, yaw 270, at (0.5, -0.35)
    assert placement.family == "cleaver" and placement.yaw_deg == 270.0
    scene = build_scene(placement)
    assert scene.pose.geometry.shape.section in ("oval", "round")
    seen, frames = perceive_frames(scene, scene.new_data(), np.random.default_rng(n))
    assert isinstance(seen, Perceived), seen
    assert seen.diagnostics["other_side"] == "depth_robot_right"
    assert seen.diagnostics["thickness_from"] == "two faces"
    error = perception_error(placement, scene.pose.pos, seen)
    assert abs(error["thickness_mm"]) <= AIMS["thickness_mm"], error
    third = frames[-1]
    assert third.mount.name == "depth_robot_right" and 0 < third.depth.size < 0.05 * 1280 * 720
    alone = capture(scene, scene.new_data(), np.random.default_rng(n))
    assert len(alone) == 2
    for a, b in zip(alone, frames[:2]):
        np.testing.assert_array_equal(a.depth, b.depth)
    # estimate() given the frames perceive_frames saw takes the same view instead of asking.
    again = estimate(frames)
    assert (again.dims, again.center, again.yaw_deg) == (seen.dims, seen.center, seen.yaw_deg)


def test_one_scene_update_per_capture_draws_the_same_depth(paper_scene):
    """Within a capture the depth scene is updated once and only the camera (and the floor's box,
    centred under it) moves from pass to pass: every camera's depth is that of its own update."""
    data = paper_scene.new_data()
    rig = rig_for(paper_scene.model)
    window = (400, 200, 300, 250)
    own = [rig.true_depth(data, mount, window) for mount in CAMERAS]
    rig.hold(data)
    try:
        held = [rig.true_depth(data, mount, window) for mount in reversed(CAMERAS)][::-1]
    finally:
        rig.hold(None)
    for a, b in zip(own, held):
        np.testing.assert_array_equal(a, b)


def test_the_table_draws_no_depth_error():
    """Pixels on the table's plane draw no error (they never reach the cloud); what stands on it does."""
    from kbgrasp.perception.render import pixel_rays

    mount = CAMERAS[0]
    u0, v0, h, w = 500, 500, 40, 60
    rays = pixel_rays(mount)[v0:v0 + h, u0:u0 + w]
    table = (-mount.pos[2] / rays[..., 2]).astype(np.float32)  # each ray's depth at z = 0
    seen = sensor_depth(table, mount, np.random.default_rng(0), u0, v0)
    ok = seen > 0
    assert ok.mean() > 0.9
    np.testing.assert_allclose(seen[ok], np.round(table[ok] / 0.001) * 0.001, atol=1e-6)
    raised = (table - 0.05 / np.abs(rays[..., 2])).astype(np.float32)  # 5 cm above the table
    noisy = sensor_depth(raised, mount, np.random.default_rng(0), u0, v0)
    assert np.sqrt(np.mean((noisy[noisy > 0] - raised[noisy > 0]) ** 2)) > 0.5 * D435.depth_rms(1.0)


def test_the_filter_at_some_pixels_is_the_whole_images_filter_there():
    """``_smooth_at`` (the neighbours gathered at once) gives the whole image's filter
    (``smooth_depth``, a loop over the offsets) at every valid pixel, to the bit: it could
    differ by the order of its additions."""
    from kbgrasp.perception.estimate import _smooth_at, smooth_depth

    rng = np.random.default_rng(5)
    for _ in range(10):
        h, w = (int(n) for n in rng.integers(20, 200, 2))
        depth = (1.0 + 0.05 * rng.standard_normal((h, w))).astype(np.float32)
        depth[rng.random((h, w)) < 0.2] = 0.0  # invalid pixels
        depth[rng.random((h, w)) < 0.1] += 0.02  # another surface, past the jump
        v, u = np.nonzero(depth > 0)
        assert np.array_equal(_smooth_at(depth, v, u), smooth_depth(depth)[v, u])


def _bar(x0: float, x1: float, y: float, top: float, step: float = 0.002) -> np.ndarray:
    """Points of a thin bar along x from x0 to x1 at y, its top at ``top`` (a knife's part)."""
    xs = np.arange(x0, x1, step)
    zs = np.arange(top - 0.01, top + 1e-9, step)
    return np.array([(x, y, z) for x in xs for z in zs])


def test_a_handle_cut_off_by_a_gap_is_joined_and_a_piece_beside_is_not():
    """The knife's object gets the narrow pieces that continue its top's line past an end (a
    handle the depth's gap cut off), never one beside it, one far past its end or one turned."""
    from kbgrasp.perception.estimate import _pieces_on_its_line

    parts = {0: _bar(0.0, 0.20, 0.0, 0.06),          # the blade (and its foam): the object
             1: _bar(0.215, 0.32, 0.0, 0.055),       # the handle, 15 mm past the blade's end
             2: _bar(0.05, 0.15, 0.05, 0.06),        # beside the blade, 5 cm off its line
             3: _bar(0.27, 0.37, 0.0, 0.06)}         # on its line, 7 cm past its end
    turned = _bar(0.0, 0.10, 0.0, 0.06)
    angle = np.radians(30.0)
    turned[:, :2] = turned[:, :2] @ np.array([[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)]])
    parts[4] = turned + (0.21, 0.0, 0.0)             # at the end, but 30 deg off the line
    pts = np.concatenate(list(parts.values()))
    labels = np.concatenate([np.full(len(p), k) for k, p in parts.items()])
    narrow = {}
    for k in parts:
        xy = pts[labels == k, :2]
        centre = xy.mean(axis=0)
        narrow[k] = (centre, np.linalg.svd(xy - centre)[2][0], float(pts[labels == k, 2].max()))
    assert _pieces_on_its_line(pts, labels, 0, narrow) == [1]


def test_a_knife_split_by_a_gap_in_its_points_is_made_out_whole():
    """train-3 at yaw 190 at (0.5, 0.35), noise seed 5: a gap in the depth at the bolster cuts
    the handle off the blade's cluster; without the join the blade and foam alone were taken
    (L 122 mm short, T 16 mm short)."""
    placement = Placement(PRESETS["train-3"], 190.0, 0.5, 0.35)
    scene = build_scene(placement)
    seen = perceive(scene, scene.new_data(), np.random.default_rng(5))
    assert isinstance(seen, Perceived), seen
    assert seen.diagnostics.get("pieces_joined", 0) >= 1
    err = perception_error(placement, scene.pose.pos, seen)
    assert all(abs(err[k]) <= BOUNDS[k] for k in AIMS), err
