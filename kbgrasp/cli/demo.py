"""``kbgrasp demo``: the whole pipeline, from grasp collection to ``results/report.md``
(:func:`kbgrasp.evaluation.demo.run_demo`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from kbgrasp.cli.options import add_backend, add_seed, add_workers, backend_of
from kbgrasp.evaluation.sizes import FULL, QUICK, WORLDS

DEFAULT_OUT = Path("results")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="collect -> build -> replay the novel knives -> evaluate -> results/report.md",
        description=(
            "The main job. (1) collect: grasp candidates of the six Table III knives into DIR/kb.sqlite "
            "(what the file already holds is kept, so a rerun resumes); (2) build: the codebook, rebuilt "
            "from the candidates each time; (3) replay: the Table IV knives with codebook updates, recorded "
            "to DIR/replay.rrd and DIR/replay.json; (4) evaluate: baselines and ablations, generalization, robustness and "
            "the learning curve into DIR/evaluation/, and the comparison in the field world beside the paper's "
            "from a small field-world collection (DIR/kb_field.sqlite, resumed like kb.sqlite); (5) the "
            "paper's claims (layer-4 sign, the 36, convergence, Figs. 4/5, updates; delta by leave-one-knife-out "
            "only with --full) into DIR/claims/; (6) DIR/report.md with the tables, PNG plots, video "
            "stills, MP4s and a Rerun viewer screenshot (a note instead when the viewer cannot start, e.g. "
            "without Vulkan). The default is the quick size (144 + 48 field slots, 36 replay trials, "
            f"{QUICK.trials(WORLDS)} evaluation trials, within 3e7 bare-arm-step equivalents); --full runs the "
            f"paper's sizes (432 + 432 field slots, 216 trials, {FULL.trials(WORLDS):,} evaluation trials, 144 "
            "validation trials). It prints its cost "
            "and peak memory at the end (README, 'What the demo runs'). Headless."
        ),
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help=f"where everything goes (default: {DEFAULT_OUT})")
    parser.add_argument("--full", action="store_true",
                        help="the full studies: the paper's 432 candidates and the field world's 432, the 216 "
                             "Table IV trials, the two-world evaluation and delta by leave-one-knife-out "
                             "(README, 'What the demo runs'); default: the quick size")
    add_workers(parser)
    add_backend(parser)
    add_seed(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    from kbgrasp.evaluation.demo import run_demo
    from kbgrasp.evaluation.sizes import DEMO_FULL, DEMO_QUICK

    started = time.perf_counter()
    report = run_demo(args.out, args.seed, args.workers, DEMO_FULL if args.full else DEMO_QUICK,
                      say=lambda text: print(text, flush=True), backend=backend_of(args))
    if report is None:  # Ctrl-C in collect: it kept its finished slots; a rerun resumes
        print("kbgrasp demo: interrupted during collect; run the same command again to resume")
        return 130
    print(f"\nwrote {report} ({(time.perf_counter() - started) / 60:.1f} min in all)")
    return 0
