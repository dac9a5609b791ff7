"""Smoke grasps: the simulated hand lifts each task's scripted grasp out of the foam and holds it."""

import numpy as np
import pytest

from kbgrasp.sim import protocols
from kbgrasp.sim.execution import execute
from kbgrasp.sim.grasp import Grasp
from kbgrasp.knife.dims import PRESETS
from kbgrasp.sim.scene import Placement, build_scene
from kbgrasp.sim.smoke import run_smoke, scripted_grasp
from kbgrasp.tasks import Task


@pytest.mark.parametrize("knife, yaw", [("train-1", 0.0), ("train-2", 130.0), ("train-4", 270.0), ("train-6", 90.0)])
def test_smoke_grasps_hold_for_both_tasks(knife, yaw):
    for trial in run_smoke([PRESETS[knife]], [yaw], list(Task)):
        result = trial.result
        assert result.success, f"{trial.task.value}: {result.stage}: {result.reason}"
        assert result.metrics["lift"]["rise"] > 0.14, "the knife came out of the foam with the hand"
        assert result.metrics["hold"]["slip"] < 0.005
        assert np.degrees(result.metrics["hold"]["rotation"]) < 5.0
        assert result.warnings == {}


def test_the_measured_grasp_is_what_was_executed():
    scene = build_scene(Placement(PRESETS["train-3"], 40.0))
    commanded = scripted_grasp(scene.pose, Task.TOOL_USE)
    result = execute(scene, commanded, protocols.smoke)
    assert result.success
    measured = Grasp.from_vector(result.measured_grasp)
    assert np.allclose(measured.finger_q0, commanded.finger_q0, atol=0.02)
    assert np.allclose(measured.palm_pos, commanded.palm_pos, atol=0.005)
    assert all(0.5 * v < m <= 1.05 * v for m, v in zip(measured.finger_speed, commanded.finger_speed))
    assert max(measured.strain_target) > 0.05, "the gauges read the squeeze"


def test_a_grasp_in_the_air_fails_at_close():
    scene = build_scene(Placement(PRESETS["train-3"], 0.0))
    good = scripted_grasp(scene.pose, Task.DELIVERY)
    high = Grasp(good.finger_q0, good.finger_speed, (good.palm_pos[0], 0.0, good.palm_pos[2] + 0.15),
                 good.palm_quat, good.strain_target)
    result = execute(scene, high, protocols.smoke)
    assert not result.success
    assert result.stage == "close" and "does not touch" in result.reason


def test_board_force_ignores_the_hand_touching_the_board():
    """A hand-board contact must not be read as (or crash) the knife-board force."""
    from kbgrasp.sim.execution import Simulation

    scene = build_scene(Placement(PRESETS["train-3"], 0.0))
    sim = Simulation(scene)
    scene.set_board_collision(True)
    board = scene.model.geom("board")
    # Press the palm face (palm site, approach down) onto the board top.
    top = sim.data.geom_xpos[board.id] + [0, 0, board.size[2]]
    result = sim.ik.solve_best(top - [0, 0, 0.003], [0, 1, 0, 0])  # palm face 3 mm into the top
    sim.set_arm(result.q)
    sim.run(0.2)
    assert sim.hand_touches_board()
    force, parts = sim.board_force()
    assert force == 0.0 and parts == set()
    assert sim.board_touches() == (set(), True)  # the stroke's one-pass check says the same
    scene.set_board_collision(False)


def test_the_board_touch_sensor_reads_what_the_contact_scan_sums():
    """The stroke samples the board's force from its touch sensor every step; with only the
    knife on the board that is the scan of the contact list, to the last bit."""
    from kbgrasp.sim.execution import Simulation

    scene = build_scene(Placement(PRESETS["train-3"], 0.0))
    sim = Simulation(scene, grip="wrap")
    grasp = scripted_grasp(scene.pose, Task.TOOL_USE)
    from kbgrasp.sim.execution import _reach_and_grasp

    _reach_and_grasp(sim, grasp, 0.08)
    sim.set_reference()
    protocols.lift_out(sim, protocols.CUT_LIFT)
    scene.set_board_collision(True)
    pressed = []
    checks = []
    for _ in range(40):  # lower the held knife onto the board and lean on it
        sim.nudge_palm(np.array([0.0, 0.0, -0.002]))
        pressed += sim.run_sampled(sim.control_dt, lambda: (sim.board_force_total(), sim.board_force()[0]))
        checks.append((sim.board_touches(), (sim.board_force()[1], sim.hand_touches_board())))
    scene.set_board_collision(False)
    touching = [(a, b) for a, b in pressed if b > 0.0]
    assert len(touching) > 20, "the edge never reached the board"
    assert all(a == b for a, b in pressed)
    assert not sim.hand_touches_board()
    assert all(one == both for one, both in checks)  # board_touches: the stroke's check, in one pass
    assert any(one[0] == {"blade"} for one, _ in checks)


def test_slip_is_knife_in_palm_against_the_reference_to_the_bit():
    """The slip monitor's written-out arithmetic gives what knife_in_palm, the norm and
    rotation_angle give (slip metrics are compared exactly by the regression fixture)."""
    from kbgrasp.sim.execution import Simulation, _reach_and_grasp
    from kbgrasp.sim.grasp import rotation_angle

    scene = build_scene(Placement(PRESETS["train-2"], 130.0))
    sim = Simulation(scene)
    _reach_and_grasp(sim, scripted_grasp(scene.pose, Task.DELIVERY), 0.08)
    sim.set_reference()
    seen = []
    for _ in range(6):
        sim.move_palm(np.array([0.0, 0.01, 0.02]), 0.1)
        pos, mat = sim.knife_in_palm()
        expected = (float(np.linalg.norm(pos - sim.reference[0])), rotation_angle(sim.reference[1], mat))
        assert sim.slip() == expected
        assert sim.knife_height() == sim.knife_pose()[0][2]
        seen.append(expected)
    assert max(s for s, _ in seen) > 0.0  # the knife did move in the hand: the check compared something
