"""``kbgrasp build``: condense the knowledge base's candidates into a codebook."""

from __future__ import annotations

import argparse

from kbgrasp.cli.options import add_db
from kbgrasp.errors import UserError
from kbgrasp.planner.build import DEFAULT_NAME, NetworkParameters, build_codebook
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.psi import POSE_VARIANTS, POSITION_WEIGHT


def _pair(text: str) -> tuple[float, float]:
    try:
        high, low = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not DELTA_MAX,DELTA_MIN") from None
    return high, low


def register(subparsers: argparse._SubParsersAction) -> None:
    d = NetworkParameters()
    parser = subparsers.add_parser(
        "build",
        help="build the codebook from the knowledge base (four-layer dynamic SOM)",
        description=(
            "Cluster the knowledge base's grasp candidates with the four-layer network of the paper "
            "(task -> dims -> orientation -> grasp data; batch SOMs with Gaussian-kernel initialization "
            "and auto-growing) and store the codebook in the knowledge base. Defaults are the paper's "
            "Section VI-B settings; docs/paper-notes.md says which delta goes to which layer and why."
        ),
    )
    add_db(parser)
    parser.add_argument("--name", default=DEFAULT_NAME, help=f"codebook name (default: {DEFAULT_NAME})")
    parser.add_argument("--n-iter", type=int, default=d.n_iter, help=f"BLSOM epochs n (default: {d.n_iter})")
    parser.add_argument("--sigma-h0", type=float, default=d.sigma_h0,
                        help=f"initial neighbourhood width sigma_h(0) (default: {d.sigma_h0})")
    parser.add_argument("--sigma-k", type=float, default=d.sigma_k,
                        help=f"Gaussian-kernel width of the initialization (default: {d.sigma_k})")
    for layer, unit, value in (("dims", "cm", d.dims_delta), ("quat", "quaternion chord", d.quat_delta),
                               ("grasp", "G units", d.grasp_delta)):
        parser.add_argument(f"--{layer}-delta", type=_pair, default=value, metavar="MAX,MIN",
                            help=f"{layer} layer growth thresholds [{unit}] (default: {value[0]:g},{value[1]:g})")
    parser.add_argument("--pose", choices=POSE_VARIANTS, default="psi",
                        help="what psi^O is: psi, the knife's orientation in the base frame (the paper's); "
                             "bearing, the orientation relative to the bearing from the base to the knife; "
                             f"position, the orientation and the knife's (x, y) on the table x {POSITION_WEIGHT:g}/m "
                             "(bearing and position: the same codes in the paper's world; docs/paper-notes.md) "
                             "(default: psi)")
    parser.add_argument("--start", choices=("2^K", "one"), default="2^K",
                        help="initial neurons of every group: eq 10's 2^K rule, or one neuron grown progressively "
                             "(the Fig. 5 caption) (default: 2^K)")
    parser.add_argument("--log-base", type=float, default=d.log_base,
                        help=f"base of the log in eq 10's 2^K rule (default: {d.log_base:g}; docs/paper-notes.md)")
    parser.add_argument("--codes", type=int, metavar="N",
                        help="a code budget: layers 3 and 4 grow from one neuron and their deltas are scaled by one "
                             "factor s, searched (1/8 to 16) until the codebook has exactly N codes; a budget no s "
                             "meets is an error naming the nearest counts (docs/paper-notes.md, 'Code budget')")
    parser.add_argument("--allow-mixed-mujoco", action="store_true",
                        help="build even from candidates simulated by several MuJoCo versions (refused by default: "
                             "results can differ between releases)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    params = NetworkParameters(args.n_iter, args.sigma_h0, args.sigma_k, args.dims_delta, args.quat_delta,
                               args.grasp_delta, (args.start,) * 3, args.log_base)
    params.network().tree_spec()  # validate before opening anything
    if args.codes is not None and args.codes < 1:
        raise UserError(f"--codes must be >= 1, got {args.codes}")
    with KnowledgeBase.open(args.db) as kb:
        _, summary = build_codebook(kb, params, args.name, args.pose, args.codes, args.allow_mixed_mujoco)
    layers = summary.layers
    if summary.budget:
        print(f"budget {summary.budget['target']} codes: met with the layer-3/4 deltas scaled by "
              f"s = {summary.budget['scale']:.4g} ({len(summary.budget['tried'])} builds tried)")
    print(f"built codebook {args.name!r} from {summary.candidates} candidates in {summary.seconds:.2f} s: "
          f"{layers['task']} task, {layers['dims']} dims, {layers['orientation']} orientation and "
          f"{layers['grasp']} grasp neurons -> {layers['grasp']} codes (paper: 36)")
    if summary.growth_warnings:
        print(f"note: the growing dynamics stopped early in {summary.growth_warnings} group(s) "
              "(a cycle or the step cap; docs/paper-notes.md)")
    print(f"stored in {args.db}")
    return 0
