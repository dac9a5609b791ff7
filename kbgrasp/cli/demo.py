"""``kbgrasp demo``: the whole pipeline, from grasp collection to ``results/report.md``."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from kbgrasp.cli.options import add_seed, add_workers
from kbgrasp.errors import UserError
from kbgrasp.knowledge.store import check_database_path

DEFAULT_OUT = Path("results")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="collect -> build -> replay the novel knives -> evaluate -> results/report.md",
        description=(
            "The main job. (1) kbgrasp collect: the paper's 432 candidates into DIR/kb.sqlite (what the "
            "file already holds is kept, so a rerun resumes); (2) kbgrasp build: the codebook, rebuilt "
            "from the candidates each time, so replay starts from the codebook as built; (3) kbgrasp "
            "replay: the 216 Table IV trials (3 novel knives x 36 yaws x 2 tasks) with codebook updates, "
            "recorded to DIR/replay.rrd and DIR/replay.json; (4) kbgrasp evaluate: baselines, "
            "generalization, robustness and the learning curve into DIR/evaluation/; (5) DIR/report.md "
            "with the tables, PNG plots, video stills, MP4s of two trials and a Rerun viewer screenshot "
            "(skipped with a note when the viewer cannot start, e.g. without Vulkan). About 8 minutes "
            "on 2 cores from an empty DIR. Headless."
        ),
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help=f"where everything goes (default: {DEFAULT_OUT})")
    add_workers(parser)
    add_seed(parser)
    parser.set_defaults(func=run)


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is not a directory")
    parent = out if out.exists() else out.parent
    if not parent.exists():
        raise UserError(f"--out {out}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: directory {parent} is not writable")


def _subcommand(argv: list[str]) -> int:
    """Run a kbgrasp subcommand in this process, as the command line would."""
    from kbgrasp.cli import build_parser

    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


def _step(title: str) -> float:
    print(f"\n== {title}", flush=True)
    return time.perf_counter()


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    _check_out(out)
    db = out / "kb.sqlite"
    if db.exists():
        check_database_path(db, must_exist=True)
        from kbgrasp.knowledge.store import KnowledgeBase

        with KnowledgeBase.open(db, readonly=True) as kb:  # refuse a foreign file or seed before any work
            if kb.seed is not None and kb.seed != args.seed:
                raise UserError(f"{db} holds a collection made with --seed {kb.seed}, not {args.seed}; "
                                "use that seed, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    common = ["--workers", str(args.workers)]
    steps: dict[str, float] = {}
    started = time.perf_counter()

    t = _step("collect: the 432 candidates (finished slots are kept)")
    collect_status = _subcommand(["collect", "--db", str(db), "--seed", str(args.seed), *common])
    steps["collect"] = time.perf_counter() - t
    if collect_status == 130:  # Ctrl-C: collect kept its finished slots; a rerun resumes
        return 130

    t = _step("build: the codebook")
    _subcommand(["build", "--db", str(db)])
    steps["build"] = time.perf_counter() - t

    t = _step("replay: novel-1..3 x 36 yaws x 2 tasks, with updates")
    rrd, replay_json = out / "replay.rrd", out / "replay.json"
    for old in (rrd, replay_json):  # this run's trials replace the last run's
        old.unlink(missing_ok=True)
    _subcommand(["replay", "--db", str(db), "--rrd", str(rrd), "--json", str(replay_json), *common])
    steps["replay"] = time.perf_counter() - t

    t = _step("evaluate: baselines, generalization, robustness, learning curve")
    evaluation_dir = out / "evaluation"
    _subcommand(["evaluate", "--db", str(db), "--out", str(evaluation_dir), "--seed", str(args.seed), *common])
    steps["evaluate"] = time.perf_counter() - t

    t = _step("report: plots, stills, videos, Rerun screenshot")
    media = make_media(json.loads(replay_json.read_text())["trials"], out)
    steps["media"] = time.perf_counter() - t
    steps["total"] = time.perf_counter() - started

    from kbgrasp.knowledge.store import KnowledgeBase
    from kbgrasp.evaluation.report import write_report

    with KnowledgeBase.open(db, readonly=True) as kb:
        counts = {table: kb.count(table) for table in ("slots", "attempts", "candidates")}
    info: dict[str, Any] = {"seed": args.seed, "workers": args.workers, "cpus": os.cpu_count(),
                            "collect_status": collect_status, "steps_s": steps, "knowledge_base": counts}
    report = write_report(out, info, media)
    print(f"\nwrote {report} ({steps['total'] / 60:.1f} min in all)")
    return 0


# -- media: stills, videos and a Rerun screenshot of replay trials ------------------------------------


def pick_showcase(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The trials the report shows: a tool-use and a delivery success (on different knives
    where possible), and the first failure if there is one."""
    picked: list[dict[str, Any]] = []
    for task in ("tool-use", "delivery"):
        ok = [r for r in rows if r["success"] and r["task"] == task]
        other = [r for r in ok if all(r["name"] != p["name"] for p in picked)]
        if ok:
            picked.append((other or ok)[0])
    failures = [r for r in rows if not r["success"]]
    return picked + failures[:1]


def reexecute(row: dict[str, Any]):
    """The trial of a replay JSON row again, logged: the same query and commanded G give the
    same trial (the simulation is deterministic), whatever the codebook was at the time."""
    from kbgrasp.knife.dims import KnifeDims
    from kbgrasp.planner.replay import Query, execute_grasp
    from kbgrasp.tasks import Task

    query = Query(KnifeDims(*row["knife"]), float(row["yaw_deg"]), Task(row["task"]))
    return execute_grasp(query, row["grasp"], row["code"], record=True)


def stage_ends(stages: list[str]) -> list[int]:
    """The last log sample of each stage, in order."""
    return [i for i in range(len(stages)) if i + 1 == len(stages) or stages[i + 1] != stages[i]]


def make_media(rows: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    """Stills (PNG strips), MP4s and a Rerun viewer screenshot of the showcase trials, into
    ``out/img`` and ``out/video``; what was made, for the report."""
    from kbgrasp.cli.replay import trial_id
    from kbgrasp.evaluation.report import still_strip
    from kbgrasp.sim.scene import SceneConfig, build_scene
    from kbgrasp.recording.video import render_frames, render_trial

    img, video = out / "img", out / "video"
    img.mkdir(exist_ok=True)
    video.mkdir(exist_ok=True)
    shown = []
    for row in pick_showcase(rows):
        trial = reexecute(row)
        tid = trial_id(trial)
        scene = build_scene(SceneConfig(trial.query.knife, trial.query.yaw_deg))
        ends = stage_ends(trial.log.stage)
        frames = render_frames(scene, trial.log, indices=ends)
        labels = [f"{trial.log.stage[i]} end, t = {trial.log.time[i]:.2f} s" for i in ends]
        strip = still_strip(frames, labels, img / f"stills_{tid}.png",
                            f"{tid}: {'success' if trial.result.success else trial.result.reason}")
        mp4 = render_trial(scene, trial.log, video / f"{tid}.mp4")
        shown.append({"row": row, "trial_id": tid, "stills": strip, "mp4": mp4,
                      "same_outcome": trial.result.success == row["success"]
                      and (row["success"] or trial.result.reason == row["failure_reason"]),
                      "log": trial.log, "trial": trial})
    showcase = record_showcase(shown, out / "showcase.rrd")
    return {"shown": shown, "showcase_rrd": showcase,
            "screenshot": rerun_screenshot(showcase, shown, img / "rerun_viewer.png")}


def record_showcase(shown: list[dict[str, Any]], path: Path) -> Path | None:
    """The pictured trials again in a small .rrd of their own (the same trial ids as in
    replay.rrd): the viewer opens it in seconds, where the full replay.rrd is ~120 MB."""
    from kbgrasp.recording import rerun as recording
    from kbgrasp.knife.dims import knife_label
    from kbgrasp.sim.scene import SceneConfig, build_scene

    if not shown:
        return None
    path.unlink(missing_ok=True)
    with recording.RrdWriter(path) as writer:
        for item in shown:
            trial = item["trial"]
            q = trial.query
            info = {"knife": knife_label(q.knife), "dims_cm": q.knife.as_cm, "yaw_deg": q.yaw_deg,
                    "task": q.task.value, "code": trial.code, "executed G": trial.grasp}
            writer.log_trial(item["trial_id"], build_scene(SceneConfig(q.knife, q.yaw_deg)), trial.log,
                             trial.result, info)
    return path


def free_port() -> int:
    """A TCP port nobody listens on now (another viewer may hold the default one)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def vulkan_missing() -> bool:
    import ctypes.util

    return ctypes.util.find_library("vulkan") is None


def rerun_screenshot(rrd: Path | None, shown: list[dict[str, Any]], png: Path) -> dict[str, Any]:
    """The Rerun viewer's own headless screenshot of the first showcase trial half way through
    its lift; a note instead when the viewer cannot run (no Vulkan, ...)."""
    if vulkan_missing():
        return {"png": None, "note": "the Rerun viewer needs Vulkan, and no Vulkan loader was found here; "
                                     "install Mesa's software Vulkan: apt-get install mesa-vulkan-drivers libvulkan1"}
    if not shown or rrd is None or not rrd.exists():
        return {"png": None, "note": "no recorded trial to show"}
    first = shown[0]
    log = first["log"]
    lift = [i for i, s in enumerate(log.stage) if s == "lift"] or list(range(len(log.time)))
    at = log.time[lift[len(lift) // 2]]
    os.environ.setdefault("RUST_LOG", "error")  # the viewer's INFO lines would bury the demo's output
    try:
        from kbgrasp.recording.rerun import HeadlessViewer
        from kbgrasp.sim.scene import SceneConfig, build_scene

        query = SceneConfig(_knife(first["row"]), float(first["row"]["yaw_deg"]))
        with HeadlessViewer(rrd, port=free_port(), timeout=120.0) as viewer:
            viewer.show(first["trial_id"], at)
            viewer.body_poses(first["trial_id"], build_scene(query).model)  # waits until the trial is loaded
            viewer.screenshot(png)
    except Exception as exc:  # noqa: BLE001 - any viewer failure becomes a note in the report
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"note: no Rerun screenshot ({type(exc).__name__}: {reason[:200]}); the report says so")
        return {"png": None, "note": f"the headless Rerun viewer failed here ({type(exc).__name__}: {reason[:200]}); "
                                     "it needs Vulkan (Mesa's software Vulkan will do: apt-get install "
                                     "mesa-vulkan-drivers libvulkan1)"}
    return {"png": png, "trial_id": first["trial_id"], "at": at, "note": None}


def _knife(row: dict[str, Any]):
    from kbgrasp.knife.dims import KnifeDims

    return KnifeDims(*row["knife"])
