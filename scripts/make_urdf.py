#!/usr/bin/env python3
"""Regenerate a URDF from its MJCF source (the MJCF is the single source of truth).

    .venv/bin/python scripts/make_urdf.py                                   # models/wam.xml -> models/wam.urdf
    .venv/bin/python scripts/make_urdf.py models/wam_bhand.xml models/wam_bhand.urdf
    .venv/bin/python scripts/make_urdf.py --velocity 2.0 --joint-velocity hand/spread=6.3 IN OUT

Mesh geoms, if any, are written as STL files into ``<OUT stem>_meshes/`` next to the URDF.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kbgrasp.paths import MODELS_DIR  # noqa: E402
from kbgrasp.robot.urdf import DEFAULT_VELOCITY, export_urdf  # noqa: E402


def _joint_velocity(text: str) -> tuple[str, float]:
    name, sep, value = text.rpartition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected JOINT=VALUE, got {text!r}")
    return name, float(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write a URDF generated from an MJCF model.")
    parser.add_argument("mjcf", type=Path, nargs="?", default=MODELS_DIR / "wam.xml", help="input MJCF")
    parser.add_argument("urdf", type=Path, nargs="?", default=None, help="output URDF (default: MJCF with .urdf)")
    parser.add_argument("--velocity", type=float, default=DEFAULT_VELOCITY,
                        help=f"URDF velocity limit for every joint [rad/s] (default {DEFAULT_VELOCITY})")
    parser.add_argument("--joint-velocity", type=_joint_velocity, action="append", default=[], metavar="JOINT=V",
                        help="per-joint velocity limit, repeatable")
    args = parser.parse_args(argv)
    out = args.urdf or args.mjcf.with_suffix(".urdf")
    path = export_urdf(args.mjcf, out, velocity=args.velocity, velocities=dict(args.joint_velocity))
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
