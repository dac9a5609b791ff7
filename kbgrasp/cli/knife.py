"""``kbgrasp knife``: build a procedural knife, print its bbox and mass, optionally write its mesh."""

from __future__ import annotations

import argparse
from pathlib import Path

from kbgrasp.cli.options import add_knife, knives_or_default
from kbgrasp.files import check_output, write_atomic
from kbgrasp.knife.dims import knife_label

DEFAULT_KNIFE = "train-1"
MESH_FORMATS = ("stl", "obj")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "knife",
        help="build a knife from its bounding box; print bbox and mass, write its mesh",
        description=(
            "Build the procedural knife for a preset or for L,W,T in cm (blade, bolster, handle; "
            "see docs/knives.md), print its mesh's bounding box [cm] and its mass [g], and "
            "with --out write the visual mesh in the knife frame (origin at the bbox centre, "
            "+x to the tip, +z from edge to spine) in metres."
        ),
    )
    add_knife(parser, default=DEFAULT_KNIFE, repeatable=False)
    parser.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help="write the visual mesh here; the extension picks the format: .stl or .obj",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out: Path | None = args.out
    if out is not None:
        _mesh_format(out)  # reject a bad extension or an unwritable path before building anything
        check_output(out, "--out")
    from kbgrasp.knife.geometry import build_knife

    geom = build_knife(knives_or_default(args.knife, (DEFAULT_KNIFE,))[0])
    if out is not None:
        write_mesh(geom, out)
    print(describe(geom))
    if out is not None:
        print(f"wrote {out}")
    return 0


def describe(geom) -> str:
    """One line: the knife's name, its mesh bbox [cm] and mass [g], total and per part."""
    from kbgrasp.knife.geometry import PARTS

    length, thickness, width = (100 * geom.mesh.extents).tolist()
    parts = ", ".join(f"{part} {1000 * geom.part_mass[part]:.1f}" for part in PARTS)
    return (
        f"{knife_label(geom.dims)}: bbox {length:.2f} x {width:.2f} x {thickness:.2f} cm (L x W x T), "
        f"mass {1000 * geom.mass:.1f} g ({parts})"
    )


def write_mesh(geom, path: Path) -> None:
    """Write the visual mesh to ``path`` as STL or OBJ, by its extension.

    Raises:
        ValueError: the extension is neither .stl nor .obj.
        UserError: the file cannot be written.
    """
    data = geom.mesh.export(file_type=_mesh_format(path))
    write_atomic(path, data.encode() if isinstance(data, str) else data, "--out")


def _mesh_format(path: Path) -> str:
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in MESH_FORMATS:
        given = f"extension {path.suffix!r}" if path.suffix else "no extension"
        raise ValueError(f"--out {path}: {given}; the mesh format must be .stl or .obj")
    return suffix
