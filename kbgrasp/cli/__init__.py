"""The ``kbgrasp`` command line: one entry point, one module per subcommand.

Each module in :data:`SUBCOMMANDS` defines ``register(subparsers)``, which adds its
parser and sets ``func`` (called with the parsed namespace, returns an exit status).
Errors a user can fix (bad dims, unknown task, a missing file) are raised as
``ValueError`` or :class:`kbgrasp.errors.UserError` and printed as one line with
exit status 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from kbgrasp import __version__
from kbgrasp.errors import UserError

# Subcommand modules under kbgrasp.cli, in the order ``--help`` lists them.
SUBCOMMANDS: tuple[str, ...] = ("smoke", "collect", "export", "build", "replay", "evaluate", "demo", "knife",
                                 "reproduce")


class OneLineErrorParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (and exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="kbgrasp",
        description=(
            "Task-oriented knife grasping in MuJoCo with a dynamic self-organizing network: "
            "collect grasps, build a codebook, grasp novel knives."
        ),
    )
    parser.add_argument("--version", action="version", version=f"kbgrasp {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineErrorParser)
    for name in SUBCOMMANDS:
        importlib.import_module(f"kbgrasp.cli.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (UserError, ValueError) as exc:
        print(f"kbgrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"kbgrasp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
