"""Options shared by the subcommands, so every command spells them the same way.

``--knife NAME|L,W,T`` (repeatable), ``--yaws DEG,DEG,...``, ``--tasks delivery,tool-use``,
``--db``, ``--rrd``, ``--json``, ``--workers``, ``--seed``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from kbgrasp.knife.dims import PRESETS, KnifeDims, parse_knife
from kbgrasp.tasks import Task, parse_tasks


def _argtype(parse):
    """Wrap a parser raising ValueError as an argparse type (one-line message)."""

    def convert(text: str):
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = parse.__name__
    return convert


def parse_yaws(text: str) -> list[float]:
    """``"0,10,355.5"`` -> [0.0, 10.0, 355.5] [deg]; any finite angle is accepted."""
    values = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        try:
            value = float(part)
        except ValueError:
            raise ValueError(f"yaw {part!r} is not a number of degrees") from None
        if not math.isfinite(value):
            raise ValueError(f"yaw {part!r} must be a finite number of degrees")
        values.append(value)
    if not values:
        raise ValueError("no yaw given")
    return values


def integer(name: str, minimum: int):
    """An argparse type for an integer option ``name`` that must be >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"{name} {text!r} is not an integer") from None
        if value < minimum:
            raise ValueError(f"{name} must be >= {minimum}, got {value}")
        return value

    parse.__name__ = name.replace(" ", "_")
    return _argtype(parse)


def add_knife(parser: argparse.ArgumentParser, default: str | None = None, repeatable: bool = True) -> None:
    presets = ", ".join(PRESETS)
    parser.add_argument(
        "--knife",
        action="append" if repeatable else "store",
        type=_argtype(parse_knife),
        metavar="NAME|L,W,T",
        help=f"a preset ({presets}) or bounding-box dims in cm"
        + (", repeatable" if repeatable else "")
        + (f" (default: {default})" if default else ""),
    )


def knives_or_default(value: list[KnifeDims] | KnifeDims | None, default: tuple[str, ...]) -> list[KnifeDims]:
    """The knives given on the command line, or the named presets."""
    if value is None:
        return [PRESETS[name] for name in default]
    return value if isinstance(value, list) else [value]


def add_yaws(parser: argparse.ArgumentParser, default_help: str = "the 36 training yaws 0,10,...,350") -> None:
    parser.add_argument(
        "--yaws",
        type=_argtype(parse_yaws),
        metavar="DEG,DEG,...",
        help=f"knife yaws about the vertical [deg] (default: {default_help})",
    )


def add_tasks(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--tasks",
        type=_argtype(parse_tasks),
        default=list(Task),
        metavar="TASK,...",
        help="tasks to run: delivery, tool-use (default: both)",
    )


def add_seed(parser: argparse.ArgumentParser, default: int = 0) -> None:
    parser.add_argument("--seed", type=int, default=default, help=f"random seed (default: {default})")


def add_workers(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers",
        type=integer("workers", 1),
        default=os.cpu_count() or 1,
        metavar="N",
        help="worker processes (default: the number of cores)",
    )


DEFAULT_DB = Path("results/kb.sqlite")


def add_db(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--db", type=Path, default=DEFAULT_DB, metavar="PATH",
                        help=f"grasp knowledge base, SQLite (default: {DEFAULT_DB})")


def add_codebook(parser: argparse.ArgumentParser, what: str) -> None:
    from kbgrasp.planner.build import DEFAULT_NAME

    parser.add_argument("--codebook", default=DEFAULT_NAME, metavar="NAME",
                        help=f"{what} (default: {DEFAULT_NAME}, as kbgrasp build names it)")


def add_rrd(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rrd", type=Path, metavar="PATH", help="write a Rerun recording (.rrd) of every trial")


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, metavar="PATH", help="write the results as JSON")
