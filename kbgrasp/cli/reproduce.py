"""``kbgrasp reproduce``: the paper's simulation study (Section VI-A, Figs. 4 and 5).

Writes fig4.png, fig5.png and metrics.json into --out. With --data, runs the same
comparison on a user's CSV (columns x, y, label) instead of the seeded generator.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kbgrasp.cli.options import add_seed
from kbgrasp.files import check_output, write_json

DEFAULT_OUT = Path("results/reproduce")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("reproduce", help="the paper's 2-D simulation study: figures and metrics.json",
                              description=__doc__)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder (default: {DEFAULT_OUT})")
    p.add_argument("--data", type=Path, metavar="CSV", help="your own 2-D data (columns x, y, label)")
    add_seed(p)
    p.set_defaults(func=run)


def _summary(study: dict) -> str:
    lines = [f"{'method':<24}{'regions':>9}{'QE':>8}{'ARI':>7}{'neurons':>9}{'seconds':>9}"]
    for key in ("fig4_proposed_blsom", "fig4_kaufman_blsom", "fig5_growing", "fig5_density"):
        s = study[key]
        lines.append(f"{key:<24}{s['regions_captured']:>5}/{s['regions']:<3}{s['quantization_error']:>8.4f}"
                     f"{s['ari']:>7.3f}{s['neurons']:>9}{s['seconds']:>9.3f}")
    return "\n".join(lines + study["warnings"])


def run(args: argparse.Namespace) -> int:
    from kbgrasp.som.study.datasets import study_2d
    from kbgrasp.som.study.figures import draw
    from kbgrasp.som.study.study import StudyParams, read_csv, run_study

    check_output(args.out, "--out", directory=True)  # before the study, not after it
    X, labels = read_csv(args.data) if args.data else study_2d(args.seed)
    study = run_study(X, labels, StudyParams(), seed=args.seed)
    study["data"] = str(args.data) if args.data else f"study_2d(seed={args.seed})"
    args.out.mkdir(parents=True, exist_ok=True)
    figures = draw(study, X, labels, args.out)
    write_json(args.out / "metrics.json", study, "--out")
    print(_summary(study))
    print("wrote " + ", ".join(str(p) for p in [*figures, args.out / "metrics.json"]))
    return 0
