"""``kbgrasp evaluate``: baselines, generalization, robustness and the learning curve in one run."""

from __future__ import annotations

import argparse
from pathlib import Path

from kbgrasp.cli.options import (
    _argtype,
    add_codebook,
    add_db,
    add_knife,
    add_perception,
    add_seed,
    add_tasks,
    add_workers,
    add_yaws,
    add_backend,
    backend_of,
    integer,
)
from kbgrasp.evaluation.sizes import FULL, QUICK, Sizes, check_worlds, parse_worlds
from kbgrasp.errors import UserError
from kbgrasp.files import check_output
from kbgrasp.knife.dims import NOVEL_KNIVES

DEFAULT_OUT = Path("results/evaluation")


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None
    if not value >= 0 or value == float("inf"):
        raise ValueError(f"{text} must be a finite number >= 0")
    return value


def _numbers(text: str) -> tuple[float, ...]:
    values = tuple(_number(p) for p in text.split(",") if p.strip())
    if not values or min(values) <= 0:
        raise ValueError(f"{text!r} must be numbers > 0")
    return values


def register(subparsers: argparse._SubParsersAction) -> None:
    d = QUICK
    parser = subparsers.add_parser(
        "evaluate",
        help="compare the codebook with baselines; generalization, robustness, learning curve",
        description=(
            "Run, on an in-memory copy of the built codebook (the stored one is never changed; the "
            "knowledge base is opened read-only), every measurement of docs/evaluation.md through the "
            "same execution and task tests as replay: (1) on the Table IV knives x the training yaws x "
            "both tasks, the nearest raw candidate, k-means and k-medoids codebooks of our size, a random "
            "candidate of the task, our codebook without and with updates, the ablations nearest by yaw only "
            "and by dims only, and any --planner of yours; (2) generalization: off-grid "
            "yaws and random knives inside and beyond the training dims; (3) robustness: noise on the "
            "perceived dims and yaw, friction x0.8 and x1.2, half the timestep; (4) a learning curve. "
            "Each success rate comes with its 95 % Wilson interval. Writes DIR/evaluation.json (every "
            "trial and summary) and DIR/evaluation.md (the tables). --world paper,field adds the comparison "
            "in the field world, side by side. The defaults run the quick size "
            f"({QUICK.trials()} trials, 4 yaws); --full the full study ({FULL.trials()} trials); "
            "docs/evaluation.md gives the cost of each in bare-arm-step equivalents; the options below scale "
            "each part."
        ),
    )
    add_db(parser)
    add_codebook(parser, "the built codebook to evaluate")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help=f"directory for evaluation.json and evaluation.md (default: {DEFAULT_OUT})")
    parser.add_argument("--json", type=Path, metavar="PATH",
                        help="write the JSON here instead of DIR/evaluation.json")
    add_seed(parser)
    add_perception(parser, "every method of the comparison runs on the same trials twice, with the oracle and "
                   "with the cameras, and the tables compare them (success, estimate error, failures by error)")
    add_workers(parser)
    add_backend(parser)
    parser.add_argument("--planner", action="append", default=[], metavar="package.module:Class",
                        help="run your own planner beside ours on the same trials (repeatable): a class with "
                             "fit(table), plan(request) and update(outcomes), e.g. a subclass of "
                             "kbgrasp.planner.interface.Planner; built as Class(random_state=SEED) if it takes "
                             "random_state, else Class(); imported with the current directory on the path "
                             "(docs/planners.md)")
    parser.add_argument("--world", type=_argtype(parse_worlds), default=("paper",), metavar="WORLD,...",
                        help="paper (default: every experiment, the knife 0.70 m ahead), field (the comparison on "
                             "held-out placements anywhere reachable), paper,field or both: the comparison side by "
                             "side, a column per world, and what decides success in each")
    parser.add_argument("--field-db", type=Path, metavar="PATH",
                        help="the field world's knowledge base (collected with --world field; default: --db)")
    parser.add_argument("--full", action="store_true",
                        help=f"the full study ({FULL.trials()} trials in the paper's world: every training yaw, "
                             f"10 sweep knives x 4 yaws, 3 learning orders); the size options below then default to "
                             f"its values; default: "
                             f"the quick size ({QUICK.trials()} trials; the field world adds "
                             f"{QUICK.trials(('field',))}, {FULL.trials(('field',))} with --full)")
    group = parser.add_argument_group("sizes (defaults: the quick size; --full: the full study's)")
    add_knife(group, default=",".join(NOVEL_KNIVES))
    add_yaws(group, default_help="0,90,180,270; --full: the 36 training yaws 0,10,...,350")
    add_tasks(group)
    group.add_argument("--sweep-knives", type=integer("--sweep-knives", 0), default=None, metavar="N",
                       help=f"random knives inside the training dims, and as many beyond (default: {d.sweep_knives})")
    group.add_argument("--sweep-yaws", type=integer("--sweep-yaws", 0), default=None, metavar="N",
                       help=f"random yaws per sweep knife (default: {d.sweep_yaws})")
    group.add_argument("--margin", type=_argtype(_number), default=None, metavar="FRACTION",
                       help=f"how far beyond the training dims the outside knives go (default: {d.margin:g})")
    group.add_argument("--robust-stride", type=integer("--robust-stride", 1), default=None, metavar="N",
                       help=f"robustness runs every N-th yaw (default: {d.robust_stride})")
    group.add_argument("--dims-noise", type=_argtype(_number), default=None, metavar="CM",
                       help=f"sigma of the perceived dims' noise [cm] (default: {d.dims_noise_cm:g})")
    group.add_argument("--yaw-noise", type=_argtype(_number), default=None, metavar="DEG",
                       help=f"sigma of the perceived yaw's noise [deg] (default: {d.yaw_noise_deg:g})")
    group.add_argument("--frictions", type=_argtype(_numbers), default=None, metavar="F,F",
                       help="friction scales (default: " + ",".join(f"{f:g}" for f in d.frictions) + ")")
    group.add_argument("--timestep", type=_argtype(_number), default=None, metavar="S",
                       help=f"the perturbed timestep [s] (default: {d.timestep:g}, half the nominal)")
    group.add_argument("--curve-block", type=integer("--curve-block", 1), default=None, metavar="N",
                       help=f"trials per learning-curve block (default: {d.curve_block})")
    group.add_argument("--field-placements", type=integer("--field-placements", 0), default=None, metavar="N",
                       help=f"held-out field placements per knife, each x the tasks (default: {d.field_placements})")
    group.add_argument("--curve-orders", type=integer("--curve-orders", 0), default=None, metavar="N",
                       help=f"seeded random orders of the learning curve (default: {d.curve_orders})")
    parser.set_defaults(func=run)


def sizes_of(args: argparse.Namespace) -> Sizes:
    """The sizes asked for: each option given, else the quick or (``--full``) the full study's."""
    base = FULL if args.full else QUICK

    def pick(value, default):
        return default if value is None else value

    return Sizes(knives=tuple(args.knife) if args.knife else base.knives,
                 yaws=tuple(args.yaws) if args.yaws else base.yaws, tasks=tuple(args.tasks),
                 off_grid_offset_deg=base.off_grid_offset_deg,
                 sweep_knives=pick(args.sweep_knives, base.sweep_knives),
                 sweep_yaws=pick(args.sweep_yaws, base.sweep_yaws), margin=pick(args.margin, base.margin),
                 robust_stride=pick(args.robust_stride, base.robust_stride),
                 dims_noise_cm=pick(args.dims_noise, base.dims_noise_cm),
                 yaw_noise_deg=pick(args.yaw_noise, base.yaw_noise_deg),
                 frictions=tuple(pick(args.frictions, base.frictions)), timestep=pick(args.timestep, base.timestep),
                 curve_block=pick(args.curve_block, base.curve_block),
                 curve_orders=pick(args.curve_orders, base.curve_orders),
                 field_placements=pick(args.field_placements, base.field_placements))


def run(args: argparse.Namespace) -> int:
    from kbgrasp.evaluation.demo import run_evaluation

    from kbgrasp.planner.interface import load_planner_class

    sizes = sizes_of(args)
    planners = [(spec, load_planner_class(spec)) for spec in dict.fromkeys(args.planner)]
    check_worlds(args.world)
    if args.field_db is not None and "field" not in args.world:
        raise UserError("--field-db is the field world's knowledge base: give --world field, paper,field or both")
    check_output(args.out, "--out", directory=True)
    check_output(args.json, "--json")
    backend = backend_of(args)
    world_dbs = {"field": args.field_db} if args.field_db is not None and "field" in args.world else {}
    if args.perception == "camera":
        from kbgrasp.evaluation.camera import run_perception_evaluation

        if planners:
            raise UserError("--perception camera runs our methods and the baselines (for now): drop --planner")
        _, tables, json_path = run_perception_evaluation(args.db, sizes, args.seed, args.workers, args.codebook,
                                                         args.out, args.json, backend, tuple(args.world), world_dbs)
        print(tables)
        print(f"wrote {json_path} and {args.out / 'evaluation.md'}")
        return 0
    _, tables, json_path = run_evaluation(args.db, sizes, args.seed, args.workers, args.codebook, args.out,
                                          args.json, planners=planners, worlds=args.world, world_dbs=world_dbs,
                                          backend=backend)
    print(tables)
    print(f"wrote {json_path} and {args.out / 'evaluation.md'}")
    return 0
