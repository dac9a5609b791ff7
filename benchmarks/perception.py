#!/usr/bin/env python3
"""Perception: how well the cameras see the knives, and what seeing costs against a trial.

    MUJOCO_GL=egl LP_NUM_THREADS=1 .venv/bin/python benchmarks/perception.py            # both
    MUJOCO_GL=egl LP_NUM_THREADS=1 .venv/bin/python benchmarks/perception.py --sweep --write

``--sweep``: the 9 presets at 36 yaws (every 10 deg), each yaw at one of five spots of the
field (the paper's spot and four toward the field's corners, in turn), the sensor's error seeded
per case; prints the distribution of each error (median, 95th percentile, worst) against the
aims and the tests' bounds, the cases over them, and with ``--write`` puts the table into
docs/perception.md. ``--families``: the same for every knife family each preset allows, at the
36 yaws, in the field world (its board on the table), 432 cases
(:mod:`kbgrasp.perception.sweep` holds both case lists; the tests run a sample of them).

``--cost``: scripted trials (both tasks, three knives, four yaws) and, in the same process,
capture + estimate of each trial's scene with one render thread (set LP_NUM_THREADS=1 before
running, for Mesa's llvmpipe); prints the ratio of the mean perception time to the mean trial
wall time (target <= 0.15), and the bare-arm yardstick of this run.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from kbgrasp.knife.dims import PRESETS  # noqa: E402
from kbgrasp.perception import Perceived, perceive, perceive_frames  # noqa: E402
from kbgrasp.sim.scene import Placement, build_scene  # noqa: E402
from kbgrasp.sim.trial import perception_error  # noqa: E402

from kbgrasp.perception.sweep import AIMS, BOUNDS, family_cases, preset_cases  # noqa: E402

DOC = ROOT / "docs" / "perception.md"


def sweep_cases():
    return preset_cases()


def run_case(placement: Placement, seed: int) -> tuple[dict[str, float] | None, str, float]:
    scene = build_scene(placement)
    start = time.perf_counter()
    perceived = perceive(scene, scene.new_data(), np.random.default_rng(seed))
    seconds = time.perf_counter() - start
    if not isinstance(perceived, Perceived):
        return None, perceived.reason, seconds
    return perception_error(placement, scene.pose.pos, perceived), "", seconds


def distribution(errors: list[dict[str, float]]) -> dict[str, tuple[float, float, float]]:
    out = {}
    for key in AIMS:
        values = np.abs([e[key] for e in errors])
        out[key] = (float(np.median(values)), float(np.percentile(values, 95)), float(values.max()))
    return out


def sweep(write: bool, families: bool = False) -> int:
    errors, failures, overs, over = [], [], [], {k: 0 for k in AIMS}
    flips = 0
    start = time.perf_counter()
    cases = family_cases() if families else sweep_cases()
    over_bound = {k: 0 for k in AIMS}
    for n, (name, placement) in enumerate(cases):
        err, reason, _ = run_case(placement, seed=n)
        if err is None:
            failures.append(f"{name} yaw {placement.yaw_deg:g} at ({placement.x}, {placement.y}): {reason}")
            continue
        errors.append(err)
        flips += abs(err["yaw_deg"]) > 90.0
        for key, aim in AIMS.items():
            over[key] += abs(err[key]) > aim
            over_bound[key] += abs(err[key]) > BOUNDS[key]
        if any(abs(err[key]) > aim for key, aim in AIMS.items()):
            overs.append(f"{name} yaw {placement.yaw_deg:g} at ({placement.x}, {placement.y}): "
                         + ", ".join(f"{k} {v:+.1f}" for k, v in err.items()))
    cases = len(errors) + len(failures)
    dist = distribution(errors)
    what = ("every family a preset allows (chef, santoku, bread, cleaver, utility) x 36 yaws, five spots in turn, "
            "the field world" if families else "9 presets x 36 yaws, five spots in turn")
    lines = [f"{cases} cases ({what}), {len(failures)} failed, "
             f"{flips} handle/tip flips; |error| of the rest:", "",
             "| quantity | aim | tests' bound | median | 95th percentile | worst | over the aim | over the bound |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for key, aim in AIMS.items():
        med, p95, worst = dist[key]
        unit = "deg" if key == "yaw_deg" else "mm"
        lines.append(f"| {key.rsplit('_', 1)[0]} | {aim:g} {unit} | {BOUNDS[key]:g} | {med:.1f} | {p95:.1f} | "
                     f"{worst:.1f} | {over[key]} | {over_bound[key]} |")
    text = "\n".join(lines)
    print(text)
    for f in failures:
        print("failed:", f)
    for o in overs:
        print("over an aim:", o)
    print(f"({time.perf_counter() - start:.0f} s)")
    if write:
        name = "families" if families else "sweep"
        write_block(name, f"{text}\n\nMeasured by `benchmarks/perception.py --{name} --write`.")
    return 0


def write_block(name: str, text: str) -> None:
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    doc = DOC.read_text()
    block = f"{begin}\n{text}\n{end}"
    DOC.write_text(re.sub(f"{re.escape(begin)}.*?{re.escape(end)}", lambda _: block, doc, flags=re.S))
    print(f"wrote {DOC}")


def cost(write: bool = False) -> int:
    from kbgrasp.robot.yardstick import bare_arm_steps_per_second
    from kbgrasp.sim.smoke import scripted_grasp
    from kbgrasp.sim.trial import run_trial
    from kbgrasp.tasks import Task

    load_start = os.getloadavg()[0]
    bare = bare_arm_steps_per_second()
    trial_times, seeing_times = [], []
    # The first scene pays for the GL context and the robot model (once per process); not counted.
    warm = build_scene(Placement(PRESETS["train-1"], 0.0))
    perceive(warm, warm.new_data(), np.random.default_rng(0))
    for n, (knife, yaw) in enumerate((k, y) for k in ("train-1", "train-5", "novel-3") for y in (20, 110, 200, 290)):
        scene = build_scene(Placement(PRESETS[knife], float(yaw)))
        start = time.perf_counter()
        perceived = perceive(scene, scene.new_data(), np.random.default_rng(n))
        seeing_times.append(time.perf_counter() - start)
        for task in Task:
            record = run_trial(scene, task, scripted_grasp(scene.pose, task),
                               perceived=perceived if isinstance(perceived, Perceived) else None)
            trial_times.append(record.result.wall_time)
    seeing, trial = float(np.mean(seeing_times)), float(np.mean(trial_times))
    lines = [f"bare arm {bare:.0f} steps/s in this run (LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')})",
             f"mean trial wall time {trial:.3f} s ({trial * bare:.3g} bare-arm steps), {len(trial_times)} trials",
             f"mean render + estimate {seeing:.3f} s ({seeing * bare:.3g} bare-arm steps), {len(seeing_times)} scenes "
             f"(median {np.median(seeing_times):.3f} s, slowest {max(seeing_times):.3f} s: a once-per-process cost "
             "inside a scene shows here)",
             f"ratio render+estimate / trial = {seeing / trial:.3f} (target <= 0.15)"]
    print("\n".join(lines))
    if write:
        write_block("cost", "Cost, measured by `LP_NUM_THREADS=1 python benchmarks/perception.py --cost --write` "
                    "(scripted trials of both tasks on three knives at four yaws, and each scene's capture + "
                    "estimate, in one process; the ratio, not the seconds, is the figure: the machine's 1-minute "
                    f"load was {load_start:.1f} at the start and {os.getloadavg()[0]:.1f} at the end):\n\n" + "\n".join(f"- {line}" for line in lines))
    return 0


def box_corners(center, rotation, dims_m) -> np.ndarray:
    half = 0.5 * np.asarray(dims_m)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return np.asarray(center) + (signs * half) @ np.asarray(rotation).T


def draw_box(draw, mount, corners, colour) -> None:
    uv, _ = mount.project(corners)
    for i in range(8):
        for j in range(i + 1, 8):
            if bin(i ^ j).count("1") == 1:  # corners that differ in one sign share an edge
                draw.line([tuple(uv[i]), tuple(uv[j])], fill=colour, width=2)


def figures(out: Path) -> int:
    """docs/img/perception_camera.png (a camera's colour image, the estimate drawn in green and
    the truth in white) and perception_viewer.png (the recording in the headless Rerun viewer)."""
    from PIL import Image, ImageDraw

    from kbgrasp.recording import rerun as recording
    from kbgrasp.recording.viewer import free_port, vulkan_missing
    from kbgrasp.sim.smoke import scripted_grasp
    from kbgrasp.sim.trial import run_trial
    from kbgrasp.tasks import Task

    out.mkdir(parents=True, exist_ok=True)
    placement = Placement(PRESETS["train-3"], 120.0, 0.6, -0.2)
    scene = build_scene(placement)
    perceived, frames = perceive_frames(scene, scene.new_data(), np.random.default_rng(0), rgb=True)
    print("estimate:", perceived.dims, np.round(perceived.center, 4), round(perceived.yaw_deg, 2),
          perception_error(placement, scene.pose.pos, perceived))
    frame = frames[0]
    image = Image.fromarray(frame.rgb)
    draw = ImageDraw.Draw(image)
    draw_box(draw, frame.mount, box_corners(scene.pose.pos, scene.pose.rotation, placement.knife.as_m), (240, 240, 240))
    draw_box(draw, frame.mount, box_corners(*perceived.pose(), perceived.dims.as_m), (40, 220, 80))
    u0, v0 = frame.origin
    h, w = frame.depth.shape
    draw.rectangle([u0, v0, u0 + w, v0 + h], outline=(230, 200, 40), width=1)  # the full-resolution window
    image.save(out / "perception_camera.png")
    print(f"wrote {out / 'perception_camera.png'}")
    record = run_trial(scene, Task.TOOL_USE, scripted_grasp(scene.pose, Task.TOOL_USE), record=True,
                       perceived=perceived)
    print("trial:", "success" if record.result.success else f"{record.result.stage}: {record.result.reason}")
    if vulkan_missing():
        print("no Vulkan here: no viewer screenshot")
        return 0
    import tempfile

    trial = "train-3/yaw120/tool-use/seen"
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "seen.rrd"
        with recording.RrdWriter(rrd) as writer:
            writer.log_trial(trial, scene, record.log, record.result, {"knife": "train-3", "yaw_deg": 120.0},
                             frames, perceived)
        with recording.HeadlessViewer(rrd, port=free_port(), timeout=120.0) as viewer:
            viewer.show(trial, record.log.time[0])
            viewer.body_poses(trial, scene.model)
            viewer.screenshot(out / "perception_viewer.png")
    print(f"wrote {out / 'perception_viewer.png'}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    parser.add_argument("--sweep", action="store_true")
    parser.add_argument("--cost", action="store_true")
    parser.add_argument("--families", action="store_true", help="the sweep over the knife families, field world")
    parser.add_argument("--write", action="store_true", help="put the figures into docs/perception.md")
    parser.add_argument("--figures", type=Path, metavar="DIR", help="a camera image with the estimate, and the "
                        "recording in the headless viewer, into DIR (docs/img)")
    args = parser.parse_args()
    if args.figures:
        return figures(args.figures)
    if args.families:
        return sweep(args.write, families=True)
    both = not (args.sweep or args.cost)
    if args.cost or both:
        cost(args.write)
    if args.sweep or both:
        sweep(args.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
