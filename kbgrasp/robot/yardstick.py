"""The yardstick of every cost figure: how fast MuJoCo steps the bare WAM on this machine.

Machines of one kind differ up to 6x in raw speed, so wall times alone mislead. Costs are
stated in bare-arm-step equivalents instead: wall time x the bare arm's steps/s measured
in the same run (``models/wam.xml`` at its ``home`` key, no contacts). The arm file is
pinned by its SHA-256 so that the yardstick cannot drift: should the file change, the
measurement refuses (update ``WAM_SHA256`` in the same commit and say so).
"""

from __future__ import annotations

import hashlib
import time

from kbgrasp.paths import MODELS_DIR

WAM_XML = MODELS_DIR / "wam.xml"
WAM_SHA256 = "4fd742bd004da2c89bafa03f4c79df7ef6facaf38e23e57e05008c255fae6864"
STEPS = 2000
REPEATS = 7


class YardstickChanged(RuntimeError):
    """models/wam.xml is not the file the yardstick was pinned to."""


def bare_arm_steps_per_second(repeats: int = REPEATS) -> float:
    """Best of ``repeats`` runs of ``STEPS`` steps of the bare arm from its ``home`` key."""
    import mujoco

    digest = hashlib.sha256(WAM_XML.read_bytes()).hexdigest()
    if digest != WAM_SHA256:
        raise YardstickChanged(f"{WAM_XML} changed (sha256 {digest[:12]}, pinned {WAM_SHA256[:12]}); "
                               "bare-arm-step figures would no longer compare")
    model = mujoco.MjModel.from_xml_path(str(WAM_XML))
    data = mujoco.MjData(model)
    best = 0.0
    for _ in range(repeats):
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=STEPS)
        best = max(best, STEPS / (time.perf_counter() - start))
    return best


def describe(bare_steps_per_s: float) -> str:
    return f"bare arm (models/wam.xml, sha256 {WAM_SHA256[:12]}): {bare_steps_per_s:,.0f} steps/s"
