"""Recording finished trials: Rerun timelines and MP4s from what a trial returned.

A trial's record carries its placement and physics; the scene to draw is built from
them here (once per placement), never from the command line's knife and yaw. One info
builder gives every command's trials the same fields in the viewer's info panel.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

from kbgrasp.errors import UserError
from kbgrasp.knife.dims import knife_label
from kbgrasp.sim.execution import TrialLog, TrialResult
from kbgrasp.sim.scene import DEFAULT_PHYSICS, Physics, Placement, Scene, build_scene
from kbgrasp.tasks import Task


def trial_info(placement: Placement, task: Task, **extra: Any) -> dict[str, Any]:
    """The fields the viewer's info panel shows for one trial (``extra`` appended)."""
    return {"knife": knife_label(placement.knife), "dims_cm": placement.knife.as_cm,
            "yaw_deg": placement.yaw_deg, "task": task.value, **extra}


@lru_cache(maxsize=4)
def scene_of(placement: Placement, physics: Physics = DEFAULT_PHYSICS) -> Scene:
    """The scene a trial ran in, rebuilt from its record (cached: a slot's attempts share it)."""
    return build_scene(placement, physics)


class TrialRecorder:
    """Logs finished trials into one ``.rrd`` (the driver process only), appending to a file
    that exists. ``resume``: a trial already in the file is skipped (a resumed collection);
    otherwise logging it again is an error."""

    def __init__(self, path: Path, resume: bool = True) -> None:
        from kbgrasp.recording import rerun as recording

        append = path.exists()
        self.resume = resume
        try:
            self.known = set(recording.recorded_trials(path)) if append else set()
            self.writer = recording.RrdWriter(path, append=append)
        except Exception as exc:  # noqa: BLE001 - rerun raises assorted types for a truncated or foreign file
            raise UserError(f"cannot record into {path}: {exc}") from None

    def log(self, trial_id: str, placement: Placement, physics: Physics, log: TrialLog | None,
            result: TrialResult, info: Mapping[str, Any]) -> bool:
        """Record one trial unless it is already in the file or holds no samples."""
        if log is None or not log.time or (self.resume and trial_id in self.known):
            return False
        self.writer.log_trial(trial_id, scene_of(placement, physics), log, result, info)
        self.known.add(trial_id)
        return True

    def close(self) -> None:
        self.writer.close()


def render_video(placement: Placement, physics: Physics, log: TrialLog, path: Path) -> Path:
    """An MP4 of a recorded trial."""
    from kbgrasp.recording.video import render_trial

    return render_trial(scene_of(placement, physics), log, path)
