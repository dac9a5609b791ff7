"""``kbgrasp demo``: the whole pipeline, from grasp collection to ``results/report.md``
(:func:`kbgrasp.evaluation.demo.run_demo`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from kbgrasp.cli.options import add_seed, add_workers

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
    parser.add_argument("--full", action="store_true",
                        help="the full studies: the paper's 432 candidates, the 216 Table IV trials and the "
                             "3 184-trial evaluation (README, 'What the demo runs'); default: the quick size")
    add_workers(parser)
    add_seed(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    from kbgrasp.evaluation.demo import run_demo
    from kbgrasp.evaluation.sizes import DEMO_FULL, DEMO_QUICK

    started = time.perf_counter()
    report = run_demo(args.out, args.seed, args.workers, DEMO_FULL if args.full else DEMO_QUICK,
                      say=lambda text: print(text, flush=True))
    if report is None:  # Ctrl-C in collect: it kept its finished slots; a rerun resumes
        print("kbgrasp demo: interrupted during collect; run the same command again to resume")
        return 130
    print(f"\nwrote {report} ({(time.perf_counter() - started) / 60:.1f} min in all)")
    return 0
