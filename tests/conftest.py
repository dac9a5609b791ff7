"""Shared fixtures: MUJOCO_GL for headless runs, a hand on a bench."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
