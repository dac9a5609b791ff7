"""Perception in the loop (issue 13 item 3): with ``--perception camera`` the planner is asked
with what the cameras saw and the hand is placed from it; the noise study places the hand
from its noisy pose; a knife not made out fails at stage perception; a bad mode exits 2."""

from __future__ import annotations

import numpy as np
import pytest

from kbgrasp.cli import main
from kbgrasp.knife.dims import PRESETS
from kbgrasp.perception import Perceived
from kbgrasp.planner.interface import Choice
from kbgrasp.planner.replay import NoisyEstimate, Query, execute_grasp, replay
from kbgrasp.sim.scene import Placement, build_scene, place_knife
from kbgrasp.sim.smoke import scripted_grasp
from kbgrasp.tasks import Task


class Scripted:
    """A planner that grasps the knife it is told of with the smoke test's scripted grasp,
    and keeps every request."""

    def __init__(self) -> None:
        self.requests: list = []
        self.heard: list = []

    def plan(self, request) -> Choice:
        self.requests.append(request)
        told = Placement(PRESETS["train-1"], request.pose.yaw_deg)
        return Choice(scripted_grasp(place_knife(told), request.task).as_vector(), 0)

    def update(self, outcomes) -> None:
        self.heard += list(outcomes)


def test_camera_mode_asks_with_the_estimate_and_rows_carry_it():
    planner = Scripted()
    queries = [Query(PRESETS["train-1"], 40.0, Task.DELIVERY),
               Query(PRESETS["train-1"], 2.0, Task.DELIVERY, Placement(PRESETS["train-1"], 0.0, 2.0, 0.0))]
    trials = list(replay(planner, queries, camera_seed=5))
    assert len(planner.requests) == 1  # the knife off the table is never planned for
    request = planner.requests[0]
    assert isinstance(request.observation, Perceived)
    assert request.dims_cm == tuple(request.observation.dims.as_cm) != tuple(PRESETS["train-1"].as_cm)
    assert request.pose.yaw_deg == request.observation.yaw_deg != 40.0
    seen, lost = trials
    assert seen.result.success, seen.result.reason
    row = seen.perception
    assert row["true"]["yaw_deg"] == 40.0 and row["perceived"]["yaw_deg"] == request.pose.yaw_deg
    assert abs(row["error"]["yaw_deg"]) < 3.0 and row["error"]["position_mm"] < 5.0
    assert (lost.result.stage, lost.perception["perceived"]) == ("perception", None)
    assert "no object" in lost.result.reason and lost.code == -1
    assert len(planner.heard) == 1


def test_the_hand_is_placed_from_the_perceived_query():
    """The noise study's perceived query moves the hand: the same G from a yaw 25 deg off fails
    where the true pose holds the knife."""
    query = Query(PRESETS["train-1"], 40.0, Task.DELIVERY)
    grasp = scripted_grasp(place_knife(query.placement), Task.DELIVERY).as_vector()
    truth = execute_grasp(query, grasp, 0)
    assert truth.result.success and truth.perception is None
    off = execute_grasp(query, grasp, 0, perceived=query.perceived(query.knife, 65.0))
    assert not off.result.success
    assert off.perception["error"]["yaw_deg"] == pytest.approx(25.0)
    assert off.perception["error"]["position_mm"] > 10.0  # the box centre turned about the yaw axis


def test_a_noisy_estimate_turns_the_centre_about_the_yaw_axis():
    query = Query(PRESETS["train-2"], 30.0, Task.TOOL_USE)
    centre = build_scene(query.placement).pose.pos
    same = NoisyEstimate.of(query.perceived(query.knife, 30.0), centre, 30.0)
    assert np.allclose(same.center, centre)
    turned = NoisyEstimate.of(query.perceived(query.knife, 210.0), centre, 30.0)
    axis = np.array([query.x, query.y])
    assert np.allclose(np.subtract(turned.center[:2], axis), -np.subtract(centre[:2], axis))


@pytest.mark.parametrize("command", [["replay", "--db", "x.sqlite"], ["evaluate", "--db", "x.sqlite"],
                                     ["collect", "--db", "x.sqlite"]])
def test_an_unknown_perception_is_one_line_exit_2(command, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main([*command, "--perception", "lidar"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "unknown perception 'lidar'" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.sqlite").exists()


def test_collection_with_the_camera_places_the_hand_from_the_estimate():
    from kbgrasp.knowledge.collection import Slot, collect_slot

    slot = Slot.of(Placement(PRESETS["train-1"], 40.0), Task.DELIVERY)
    seen = collect_slot(slot, 0, max_attempts=1, camera=True)
    truth = collect_slot(slot, 0, max_attempts=1)
    assert np.array_equal(seen.attempts[0].grasp, truth.attempts[0].grasp)  # the same sample
    assert seen.attempts[0].result.stage != "perception"
    lost = collect_slot(Slot.of(Placement(PRESETS["train-1"], 0.0, 2.0, 0.0), Task.DELIVERY), 0, 3, camera=True)
    assert len(lost.attempts) == 1 and lost.attempts[0].result.stage == "perception" and lost.psi is None


def test_failures_follow_the_estimate_error_in_bins():
    from kbgrasp.evaluation.camera import POSITION_BINS, YAW_BINS, error_bins, error_distribution
    from kbgrasp.evaluation.report import perception_section

    def row(yaw, success, err_yaw=None, pos=1.0, method="m"):
        perception = None if err_yaw is None else {"error": {"length_mm": 1.0, "width_mm": -2.0, "thickness_mm": 0.5,
                                                             "position_mm": pos, "yaw_deg": err_yaw}}
        return {"method": method, "knife": [29.2, 6.7, 1.7], "yaw_deg": yaw, "task": "delivery",
                "success": success, "failure_stage": None if success else "lift", "perception": perception}

    camera = [row(0, True, 0.5), row(90, False, 170.0, 30.0), row(180, False), row(270, True, -2.0, 3.0)]
    oracle = {("m", (29.2, 6.7, 1.7), y, "delivery", None, None): row(y, True) for y in (0, 90, 180, 270)}
    bins = {b["bin"]: b for b in error_bins(camera, oracle, "yaw_deg", YAW_BINS)}
    assert bins["90 to 180.01"]["camera_failure"] == 1.0 and bins["90 to 180.01"]["oracle_failure"] == 0.0
    assert bins["0 to 1"]["camera_failure"] == 0.0 and bins["perception failed"]["trials"] == 1
    assert {b["bin"] for b in error_bins(camera, oracle, "position_mm", POSITION_BINS)} >= {"20 and more"}
    dist = error_distribution(camera)
    assert (dist["queries"], dist["perceived"], dist["flips"]) == (4, 3, 1)
    assert dist["yaw_deg"]["worst"] == 170.0 and dist["width_mm"]["median"] == 2.0
    result = {"perception": {"methods": {"m": {"oracle": {"successes": 4, "trials": 4, "rate": 1.0, "low": 0.5,
                                                          "high": 1.0},
                                               "camera": {"successes": 2, "trials": 4, "rate": 0.5, "low": 0.2,
                                                          "high": 0.8}}},
                             "errors": dist, "perception_failures": 1,
                             "failure_by_yaw_error": list(bins.values()),
                             "failure_by_position_error": error_bins(camera, oracle, "position_mm", POSITION_BINS),
                             "cost": {"trials_per_mode": 4, "wall_s": {"oracle": 2.0, "camera": 3.0},
                                      "camera_over_oracle": 1.5}}}
    text = "\n".join(perception_section(result))
    assert "| m | 100.0 % [50.0, 100.0] | 50.0 % [20.0, 80.0] |" in text and "x1.50" in text
