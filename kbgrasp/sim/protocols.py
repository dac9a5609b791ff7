"""What a held knife must survive: the smoke test, delivery and tool use.

Each protocol is a function of a :class:`kbgrasp.sim.execution.Simulation` whose grasp has
closed; it moves the arm, records metrics under ``sim.metrics[stage]`` and raises
:class:`~kbgrasp.sim.execution.StageFailure` when a test fails.

Every protocol starts by pulling the knife out of the foam slowly (EXTRACT_HEIGHT at a
peak of 5.6 cm/s): a fast pull-out jerks the knife in the hand as the blade leaves the
slot (with a 1 s, 15 cm lift the heaviest knife slid up to 11 mm in the wrap; slowly,
none did).
"""

from __future__ import annotations

import numpy as np

from kbgrasp.sim.execution import Simulation, StageFailure
from kbgrasp.sim.scene import BOARD_DROP, CUT_LIFT, board_frame

EXTRACT_HEIGHT = 0.03  # [m]
EXTRACT_TIME = 0.8  # [s]
UP = np.array([0.0, 0.0, 1.0])

LIFT_HEIGHT = 0.15  # [m] in total, extraction included (every protocol)
LIFT_TIME = 0.8  # [s] after the extraction
SMOKE_HOLD = 3.0  # [s]
SMOKE_MAX_DROP = 0.005  # [m]
SMOKE_MAX_ROTATION = np.radians(5.0)


def lift_out(sim: Simulation, height: float = LIFT_HEIGHT, duration: float = LIFT_TIME,
             every_chunk=None) -> None:
    """Stage ``lift``: extract slowly, then lift to ``height`` [m] above the grasp;
    ``every_chunk(t)`` runs after each control update (slip and contact monitors)."""
    sim.stage = "lift"
    z0 = sim.knife_pose()[0][2]
    sim.move_palm(EXTRACT_HEIGHT * UP, EXTRACT_TIME, every_chunk)
    sim.move_palm((height - EXTRACT_HEIGHT) * UP, duration, every_chunk)
    drop, rotation = sim.slip()
    rise = sim.knife_pose()[0][2] - z0
    sim.metrics["lift"] = {"rise": rise, "slip": drop, "rotation": rotation}


def smoke(sim: Simulation) -> None:
    """The smoke grasp: lift 15 cm out of the foam, hold 3 s; the knife must stay put in the
    hand (drop < 5 mm, rotation < 5 deg, measured from the lift start)."""
    lift_out(sim)
    sim.stage = "hold"
    sim.run(SMOKE_HOLD)
    drop, rotation = sim.slip()
    sim.metrics["hold"] = {"slip": drop, "rotation": rotation}
    if drop >= SMOKE_MAX_DROP or rotation >= SMOKE_MAX_ROTATION:
        raise StageFailure("hold", f"the knife moved {drop * 1000:.1f} mm / {np.degrees(rotation):.1f} deg in the hand")


# -- delivery: lift the blade-grasped knife, carry it to a hand-over pose, hold ------------

CARRY_DISTANCE = 0.30  # [m] sideways (the easy direction for the WAM: models/README.md, "Reach", carry direction)
CARRY_TIME = 1.5  # [s]
HANDOVER_HOLD = 2.0  # [s]
MAX_SLIP = 0.01  # [m] knife motion in the hand, delivery and tool use
MAX_ROTATION = np.radians(10.0)
OUT_OF_FOAM_MARGIN = 0.005  # [m] the edge this far above the slot counts as out


def require_hand_on(sim: Simulation, part: str) -> None:
    """Fail at ``close`` unless the hand touches the knife on ``part`` only."""
    touched = {p for p, other, force, _ in sim.knife_contacts() if sim.is_hand_geom(other) and force > 0.1}
    if part not in touched:
        raise StageFailure("close", f"the hand does not touch the {part}")
    if touched - {part}:
        raise StageFailure("close", f"the hand touches the {', '.join(sorted(touched - {part}))}, not only the {part}")


class SlipMonitor:
    """Worst knife motion in the hand, sampled after every control update."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.worst = (0.0, 0.0)

    def __call__(self, _t: float = 0.0) -> None:
        slip, rotation = self.sim.slip()
        self.worst = (max(self.worst[0], slip), max(self.worst[1], rotation))

    def check(self) -> None:
        slip, rotation = self.worst
        self.sim.metrics.setdefault("slip", {}).update({"max_slip": slip, "max_rotation": rotation})
        if slip >= MAX_SLIP or rotation >= MAX_ROTATION:
            raise StageFailure(self.sim.stage, f"the knife moved {slip * 1000:.1f} mm / "
                                               f"{np.degrees(rotation):.1f} deg in the hand")


def _foreign_contacts(sim: Simulation) -> set[str]:
    return {other for _, other, force, _ in sim.knife_contacts(hand=False) if force > 0.0}


def delivery(sim: Simulation) -> None:
    """Blade from the top, lifted out, carried 30 cm sideways, held 2 s at the hand-over pose.

    Passes when the hand touched only the blade, the knife moved < 1 cm and < 10 deg in the
    hand (worst sample from the lift start on), and once out of the foam it touched nothing
    but the hand.
    """
    require_hand_on(sim, "blade")
    monitor = SlipMonitor(sim)
    edge_z0 = sim.knife_height()
    out_height = sim.scene.pose.slot_depth + OUT_OF_FOAM_MARGIN
    touched: set[str] = set()

    def watch(t: float) -> None:
        monitor(t)
        if sim.knife_height() - edge_z0 > out_height:
            touched.update(_foreign_contacts(sim))

    lift_out(sim, every_chunk=watch)
    monitor.check()

    sim.stage = "carry"
    side = _carry_direction(sim)
    sim.move_palm(side * CARRY_DISTANCE, CARRY_TIME, watch)
    sim.stage = "handover"
    sim.run(HANDOVER_HOLD, every_chunk=watch)
    sim.metrics["carry"] = {"direction_y": float(side[1]), "distance": CARRY_DISTANCE}
    if touched:
        raise StageFailure(sim.stage, f"out of the foam the knife touched {', '.join(sorted(touched))}")
    monitor.check()


def carry_directions(placement) -> tuple[np.ndarray, np.ndarray]:
    """The two sideways carries: across the bearing from the base to the knife's yaw axis
    (world +y and -y where the knife stands straight ahead, as in the paper's world)."""
    bearing = np.arctan2(placement.y, placement.x)
    across = np.array([-np.sin(bearing), np.cos(bearing), 0.0])
    return across, -across


def _carry_direction(sim: Simulation) -> np.ndarray:
    """Sideways (across the bearing to the knife), whichever keeps the arm farther from its
    joint limits."""
    pos, quat = sim.ik.palm_pose(sim.arm_command())
    best, best_margin = None, -np.inf
    for direction in carry_directions(sim.scene.placement):
        result = sim.ik.solve(pos + CARRY_DISTANCE * direction, quat, sim.arm_command())
        margin = sim.ik.joint_margin(result.q) if result.success else -np.inf
        if margin > best_margin:
            best, best_margin = direction, margin
    if best is None:
        raise StageFailure("carry", "no sideways hand-over pose within reach")
    return best


# -- tool use: lift the handle-wrapped knife, press the edge on the board and draw ---------

CUT_FORCE = 5.0  # [N] the stroke must hold at least this
CUT_FORCE_TARGET = 8.0  # [N] the force loop's set point, above CUT_FORCE so its ripple stays above
CONTACT_FORCE = 0.2  # [N] the edge has reached the board
DESCENT_SPEED = 0.1  # [m/s]
FORCE_GAIN = 0.01  # [m/(N s)] integral force loop on the palm height (twice the prototype's 0.005, models/README.md "Cutting board friction", to settle in PRESS_TIME)
MAX_NUDGE = 0.0015  # [m] per control update
PRESS_TIME = 0.6  # [s] ramp to the set point and settle (1.0 s held no better: min force 5.8 vs 5.6 N)
# The draw runs at constant speed (5 cm/s): with a min-jerk profile (peak 9.4 cm/s) the
# edge of the heavy knives hopped off the board for tens of ms in mid-draw.
DRAW_DISTANCE = 0.05  # [m] along the blade, toward the handle (away from the board's end)
DRAW_TIME = 1.0  # [s]
MIN_FORCE_FRACTION = 0.95  # of the draw's samples at or above CUT_FORCE


def tool_use(sim: Simulation) -> None:
    """Handle wrapped, lifted out, then a cutting stroke on the board: edge pressed with
    >= 5 N for 1 s while drawn 5 cm. Passes when the hand touched only the handle, the
    force held (>= 5 N in 95 % of the 2 ms samples of the draw, never zero), only the
    blade touched the board, the hand never did, and the knife moved < 1 cm and < 10 deg
    in the hand."""
    require_hand_on(sim, "handle")
    monitor = SlipMonitor(sim)
    lift_out(sim, CUT_LIFT, every_chunk=monitor)
    monitor.check()

    if sim.scene.placement.world == "field":
        _to_board(sim, monitor)
        monitor.check()
        max_descent = BOARD_GAP + 0.03
    else:
        max_descent = BOARD_DROP + 0.03
    sim.stage = "stroke"
    sim.scene.set_board_collision(True)
    try:
        _stroke(sim, monitor, max_descent)
    finally:
        sim.scene.set_board_collision(False)
    monitor.check()


# The field world's board lies on the table beside the foam (kbgrasp.sim.scene.board_frame):
# the lifted knife is carried across to it, then lowered to BOARD_GAP above it, and the
# stroke's descent finds the board from there.
BOARD_CARRY_TIME = 0.8  # [s]
BOARD_LOWER_TIME = 0.8  # [s]
BOARD_GAP = 0.015  # [m]


def board_moves(pose) -> tuple[np.ndarray, np.ndarray]:
    """The two palm moves [m, world] that take the lifted knife over the field world's
    board: across, then down to BOARD_GAP above it (planned from the knife's nominal pose)."""
    board = board_frame(pose)
    edge_height = pose.foam_top - pose.slot_depth + CUT_LIFT
    return board.offset.copy(), -(edge_height - board.top - BOARD_GAP) * UP


def _to_board(sim: Simulation, monitor: SlipMonitor) -> None:
    sim.stage = "carry"
    across, down = board_moves(sim.scene.pose)

    def watch(t: float) -> None:
        monitor(t)
        _check_board(sim)

    sim.move_palm(across, BOARD_CARRY_TIME, watch)
    sim.move_palm(down, BOARD_LOWER_TIME, watch)


def _stroke(sim: Simulation, monitor: SlipMonitor, max_descent: float = BOARD_DROP + 0.03) -> None:
    dt = sim.control_dt
    descended = 0.0
    while sim.board_force()[0] < CONTACT_FORCE:
        if descended > max_descent:
            raise StageFailure("stroke", "the edge never reached the board")
        sim.nudge_palm(-DESCENT_SPEED * dt * UP)
        descended += DESCENT_SPEED * dt
        sim.run(dt, every_chunk=monitor)
        _check_board(sim)

    def force_step(extra: np.ndarray) -> list[float]:
        forces = sim.run_sampled(dt, sim.board_force_total)
        error = CUT_FORCE_TARGET - float(np.mean(forces))
        dz = float(np.clip(-FORCE_GAIN * error * dt, -MAX_NUDGE, MAX_NUDGE))
        sim.nudge_palm(dz * UP + extra)
        monitor()
        _check_board(sim)
        return forces

    for _ in range(int(round(PRESS_TIME / dt))):
        force_step(np.zeros(3))
    knife_x = sim.knife_pose()[1][:, 0]
    toward_handle = -np.array([knife_x[0], knife_x[1], 0.0]) / np.linalg.norm(knife_x[:2])
    samples: list[float] = []
    n = int(round(DRAW_TIME / dt))
    for _ in range(n):
        samples.extend(force_step(DRAW_DISTANCE / n * toward_handle))
    forces = np.array(samples)
    fraction = float(np.mean(forces >= CUT_FORCE))
    sim.metrics["stroke"] = {"descent": descended, "mean_force": float(forces.mean()), "min_force": float(forces.min()),
                             "force_fraction": fraction, "samples": float(len(forces))}
    if forces.min() <= 0.0:
        raise StageFailure("stroke", "the edge lost the board during the draw")
    if fraction < MIN_FORCE_FRACTION:
        raise StageFailure("stroke", f"the force held >= {CUT_FORCE:g} N in only {100 * fraction:.0f} % of the draw")


def _check_board(sim: Simulation) -> None:
    touching, hand = sim.board_touches()
    if touching - {"blade"}:
        raise StageFailure(sim.stage, f"the board touched the {', '.join(sorted(touching - {'blade'}))}")
    if hand:
        raise StageFailure(sim.stage, "the hand hit the board")
