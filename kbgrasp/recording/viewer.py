"""The Rerun viewer, headless: a screenshot of a recorded trial, or a note saying why not.

The viewer renders with wgpu, which needs a Vulkan driver (Mesa's software Vulkan will
do: ``apt-get install mesa-vulkan-drivers libvulkan1``). It is started on a free port.
"""

from __future__ import annotations

import ctypes.util
import os
import socket
from pathlib import Path
from typing import Any

VULKAN_HINT = "install Mesa's software Vulkan: apt-get install mesa-vulkan-drivers libvulkan1"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nobody listens on now (another viewer may hold the default)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def vulkan_missing() -> bool:
    return ctypes.util.find_library("vulkan") is None


def viewer_screenshot(rrd: Path | None, trial_id: str, at: float, model, png: Path) -> dict[str, Any]:
    """The viewer's own screenshot of ``trial_id`` at sim time ``at``; ``{"png": None, "note": ...}``
    when the viewer cannot run here (no Vulkan, no recording, a viewer failure)."""
    if vulkan_missing():
        return {"png": None, "note": "the Rerun viewer needs Vulkan, and no Vulkan loader was found here; "
                                     + VULKAN_HINT}
    if rrd is None or not rrd.exists():
        return {"png": None, "note": "no recorded trial to show"}
    os.environ.setdefault("RUST_LOG", "error")  # the viewer's INFO lines would bury the caller's output
    try:
        from kbgrasp.recording.rerun import HeadlessViewer

        with HeadlessViewer(rrd, port=free_port(), timeout=120.0) as viewer:
            viewer.show(trial_id, at)
            viewer.body_poses(trial_id, model)  # waits until the trial is loaded
            viewer.screenshot(png)
    except Exception as exc:  # noqa: BLE001 - any viewer failure becomes a note in the report
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"note: no Rerun screenshot ({type(exc).__name__}: {reason[:200]}); the report says so")
        return {"png": None, "note": f"the headless Rerun viewer failed here ({type(exc).__name__}: "
                                     f"{reason[:200]}); it needs Vulkan ({VULKAN_HINT})"}
    return {"png": png, "trial_id": trial_id, "at": at, "note": None}
