"""Tables and figures of an evaluation (:func:`kbgrasp.evaluation.experiments.evaluate`) and of a replay run.

Markdown tables (:func:`evaluation_tables`) serve ``kbgrasp evaluate`` and the demo's
``report.md``; the PNG plots (matplotlib, Agg backend, no display) serve the report.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from kbgrasp.evaluation.experiments import rate_of

REPLAY_TARGET = 0.95  # the replay's target success rate (stated in the report as a target, never as a result)
PAPER_CODES = 36  # the paper's codebook size (Section VI-B), stated as the paper's figure

GROUP_TITLES = {"comparison": "Baselines on the same trials", "generalization": "Generalization",
                "robustness": "Robustness", "learning curve": "Learning-curve runs (with updates)"}


def pct(r: dict[str, Any]) -> str:
    """``97.7 % [94.7, 99.0]``: a rate and its 95 % Wilson interval."""
    if not r["trials"]:
        return "-"
    return f"{100 * r['rate']:.1f} % [{100 * r['low']:.1f}, {100 * r['high']:.1f}]"


def _failures(s: dict[str, Any]) -> str:
    return ", ".join(f"{stage} {n}" for stage, n in s["failures_by_stage"].items()) or "-"


def rate_table(summaries: dict[str, dict[str, Any]], label: str = "method") -> str:
    """Markdown: one row per summary, with successes, rate [interval] and failures by stage."""
    lines = [f"| {label} | successes | rate [95 % Wilson] | failures by stage |", "|---|---:|---|---|"]
    for name, s in summaries.items():
        lines.append(f"| {name} | {s['successes']}/{s['trials']} | {pct(s)} | {_failures(s)} |")
    return "\n".join(lines)


def reasons_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Markdown: every failure reason (numbers masked as #) per method."""
    lines = ["| method | n | failure reason |", "|---|---:|---|"]
    for name, s in summaries.items():
        for reason, n in s["failure_reasons"].items():
            lines.append(f"| {name} | {n} | {reason} |")
    return "\n".join(lines) if len(lines) > 2 else "No failures."


def knife_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Markdown: success per knife (columns) for each method (rows)."""
    knives = sorted({k for s in summaries.values() for k in s["by_knife"]})
    lines = ["| method | " + " | ".join(knives) + " |", "|---|" + "---:|" * len(knives)]
    for name, s in summaries.items():
        cells = [f"{s['by_knife'][k]['successes']}/{s['by_knife'][k]['trials']}" if k in s["by_knife"] else "-"
                 for k in knives]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failed_trials_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown: every failed trial with its stage and reason."""
    failed = [r for r in rows if not r["success"]]
    if not failed:
        return "No trial failed."
    lines = ["| knife | yaw [deg] | task | code | stage | reason |", "|---|---:|---|---:|---|---|"]
    lines += [f"| {r['name']} | {r['yaw_deg']:g} | {r['task']} | {r['code']} | {r['failure_stage']} | "
              f"{r['failure_reason']} |" for r in failed]
    return "\n".join(lines)


def curve_table(result: dict[str, Any]) -> str:
    """Markdown: the pooled learning curve, block by block."""
    curve = result["learning_curve"]
    n = len(curve["orders"])
    lines = [f"| trials (of each order) | updates before (mean of {n}) | with updates | same trials, no updates |",
             "|---|---:|---|---|"]
    for b in curve["pooled"]:
        without = pct(b["without_updates"]) if b["without_updates"] else "-"
        last = b["first_trial"] + b["trials"] // b["orders"]
        lines.append(f"| {b['first_trial'] + 1}-{last} | {b['updates_before']:.0f} | "
                     f"{b['with_updates']['successes']}/{b['with_updates']['trials']} = {pct(b['with_updates'])} | "
                     + (f"{b['without_updates']['successes']}/{b['without_updates']['trials']} = " if without != "-"
                        else "") + f"{without} |")
    return "\n".join(lines)


def world_cell(s: dict[str, Any] | None) -> str:
    """``23/24 = 95.8 % [79.8, 99.3]; close 1``: a rate, its interval and the failures by stage."""
    if s is None:
        return "-"
    if not s["trials"]:
        return "no trials"
    return f"{s['successes']}/{s['trials']} = {pct(s)}; failures: {_failures(s)}"


def world_table(worlds: dict[str, dict[str, Any]]) -> str:
    """Markdown: one row per method, one column per world."""
    from kbgrasp.evaluation.worlds import method_order

    names = method_order(list(dict.fromkeys(n for w in worlds.values() for n in w["comparison"])))
    lines = ["| method | " + " | ".join(f"{w} world" for w in worlds) + " |", "|---|" + "---|" * len(worlds)]
    for name in names:
        lines.append(f"| {name} | " + " | ".join(world_cell(w["comparison"].get(name)) for w in worlds.values()) + " |")
    return "\n".join(lines)


def family_table(worlds: dict[str, dict[str, Any]]) -> str:
    """Markdown: one row per knife family, ours (no updates) in each world's column, then every
    method that chooses by the pose pooled (where the world's own trials have families); empty
    when no world has family rows."""
    with_families = {w: v["families"] for w, v in worlds.items() if v.get("families")}
    if not with_families:
        return ""
    names = sorted({f for v in with_families.values() for part in ("ours", "pooled") for f in (v[part] or {})})
    columns = [(w, "ours") for w in with_families] + [(w, "pooled") for w, v in with_families.items() if v["pooled"]]
    head = [f"{w} world, ours (no updates)" if part == "ours" else f"{w} world, every method but random, pooled"
            for w, part in columns]
    lines = ["| knife family | " + " | ".join(head) + " |", "|---|" + "---|" * len(columns)]
    for name in names:
        lines.append(f"| {name} | " + " | ".join(world_cell((with_families[w][part] or {}).get(name))
                                                 for w, part in columns) + " |")
    return "\n".join(lines)


def factor_table(factors: dict[str, Any]) -> str:
    """Markdown: success per level of each factor (pooled over the methods), decisive factor first."""
    lines = ["| factor | level | success | spread |", "|---|---|---|---:|"]
    order = sorted(factors["factors"], key=lambda f: -(factors["factors"][f]["spread"] or -1))
    for f in order:
        entry = factors["factors"][f]
        spread = "-" if entry["spread"] is None else f"{100 * entry['spread']:.0f} pts"
        for i, (level, r) in enumerate(entry["levels"].items()):
            lines.append(f"| {f if i == 0 else ''} | {level} | {r['successes']}/{r['trials']} = {pct(r)} | "
                         f"{spread if i == 0 else ''} |")
    return "\n".join(lines)


def worlds_section(result: dict[str, Any], heading: str = "###") -> list[str]:
    """The comparison in every world, side by side, and what decides success in each."""
    from kbgrasp.evaluation.worlds import decisive_sentence

    worlds = result.get("worlds")
    if not worlds:
        return []
    trials = {w: max((s["trials"] for s in v["comparison"].values()), default=0) for w, v in worlds.items()}
    out = [f"{heading} The comparison in {len(worlds)} worlds, side by side", "",
           ("Every method on each world's trials (" + ", ".join(f"{w}: {n} per method" for w, n in trials.items())
            + "), each from the knowledge base of that world; successes/trials = rate [95 % Wilson]; failures "
              "by stage."), "", world_table(worlds), ""]
    families = family_table(worlds)
    if families:
        paper_cell = ("; in the paper world's column the same knives (dims, family, shape seed and yaw of the field "
                      "world's evaluation placements) stand on the paper's spot and ours plans from the paper world's "
                      "knowledge base, which holds paper-shaped knives only" if "families" in worlds.get("paper", {})
                      else "")
        out += ["Success by knife family (hidden from every planner; the held-out family was never collected"
                + paper_cell + "):", "", families, ""]
    for w, v in worlds.items():
        out += [decisive_sentence(w, v), "", f"Success by factor in the {w} world (pooled over "
                f"{len(v['factors']['pooled_over'])} methods, the random candidate left out):", "",
                factor_table(v["factors"]), ""]
    return out


def perception_section(result: dict[str, Any], heading: str = "###") -> list[str]:
    """The cameras against the oracle on the same trials (kbgrasp.evaluation.camera), as
    markdown lines, one part per world; none when the result has no such comparison."""
    p = result.get("perception")
    if not p:
        return []
    worlds = p.get("worlds") or {p.get("world", "paper"): p}
    out: list[str] = []
    for world, block in worlds.items():
        out += _perception_world(block, world, heading, len(worlds) > 1)
    return out


def _perception_world(p: dict[str, Any], world: str, heading: str, named: bool) -> list[str]:
    where = f" ({world} world)" if named else ""
    out = [f"{heading} Perception: camera against oracle, the same trials{where}", "",
           "| method | oracle | camera |", "|---|---|---|"]
    out += [f"| {m} | {pct(v['oracle'])} | {pct(v['camera'])} |" for m, v in p["methods"].items()]
    e = p["errors"]
    out += ["", f"Estimate error over {e['perceived']} of {e['queries']} queries made out "
            f"({p['perception_failures']} trial(s) failed at stage perception; {e['flips']} handle/tip flip(s)):", "",
            "| quantity | median | 95th percentile | worst |", "|---|---|---|---|"]
    for what, d in e.items():
        if isinstance(d, dict):
            out.append(f"| {what} | {d['median']:.2f} | {d['p95']:.2f} | {d['worst']:.2f} |")
    for key, title in (("failure_by_yaw_error", "yaw error (absolute) [deg]"),
                       ("failure_by_position_error", "position error [mm]")):
        out += ["", f"Failures by {title} (every method pooled; the oracle's on the same trials):", "",
                f"| {title} | trials | camera failure | oracle failure |", "|---|---|---|---|"]
        out += [f"| {b['bin']} | {b['trials']} | {100 * b['camera_failure']:.0f} % | "
                + ("-" if b["oracle_failure"] is None else f"{100 * b['oracle_failure']:.0f} %") + " |"
                for b in p[key]]
    per_trial = p.get("per_trial") or []
    if per_trial:
        out += ["", "Error per trial (each trial once; successes of the methods with the camera and with the oracle):",
                "", "| knife [cm] | yaw | task | at [m] | L, W, T [mm] | position [mm] | yaw [deg] | camera | oracle |",
                "|---|---|---|---|---|---|---|---|---|"]
        for t in per_trial:
            at = "-" if t.get("x") is None else f"{t['x']:.2f}, {t['y']:.2f}"
            err = t.get("error")
            dims = "not made out" if err is None else ", ".join(f"{err[k]:+.1f}" for k in
                                                                 ("length_mm", "width_mm", "thickness_mm"))
            pos = "-" if err is None else f"{err['position_mm']:.1f}"
            yaw = "-" if err is None else f"{err['yaw_deg']:+.1f}"
            knife = ",".join(f"{v:g}" for v in t["knife"])
            out.append(f"| {knife} | {t['yaw_deg']:g} | {t['task']} | {at} | {dims} | {pos} | {yaw} | "
                       f"{t['camera_successes']}/{t['methods']} | {t['oracle_successes']}/{t['methods']} |")
    c = p["cost"]
    line = (f"\nCost: {c['trials_per_mode']} trials per mode, {c['wall_s']['oracle']:.0f} s with the oracle, "
            f"{c['wall_s']['camera']:.0f} s with the camera (x{c['camera_over_oracle']:.2f})")
    if "per_trial_bare_steps" in c:
        b = c["per_trial_bare_steps"]
        line += (f"; per trial {b['oracle']:.3g} (oracle) and {b['camera']:.3g} (camera) bare-arm-step "
                 f"equivalents (bare arm {c['bare_steps_per_s']:.0f} steps/s in the run)")
    return out + [line + ".", ""]


def evaluation_tables(result: dict[str, Any]) -> str:
    """Every table of an evaluation, as markdown sections."""
    groups = result["groups"]
    out = worlds_section(result) + perception_section(result)
    for group, title in GROUP_TITLES.items():
        if group not in groups:
            continue
        out += [f"### {title}", "", rate_table(groups[group]), ""]
        if group == "comparison":
            out += ["Per knife:", "", knife_table(groups[group]), "", "Failure reasons:", "",
                    reasons_table(groups[group]), ""]
    if result.get("learning_curve", {}).get("orders"):
        curve = result["learning_curve"]
        out += ["### Learning curve", "",
                (f"The comparison's trials in {len(curve['orders'])} seeded random order(s), with updates; blocks of "
                f"{curve['block']} trials in replay order, pooled over the orders, beside the same trials "
                "without updates."), "", curve_table(result), ""]
    sweep = result.get("sweep_knives", {})
    if sweep:
        out += ["### Random knives of the sweep [cm]", ""]
        out += [f"- {name}: " + "; ".join(",".join(f"{v:g}" for v in k) for k in knives)
                for name, knives in sweep.items()]
        out.append("")
    t = result["timing"]
    out.append(f"{t['trials']} trials in {t['wall_s']:.0f} s on {t['workers']} worker(s) "
               f"(sum of trial times {t['trial_wall_sum_s']:.0f} s).")
    if t.get("errors"):
        out.append(f"\n**{t['errors']} trial(s) raised an exception in the simulator**; each counts as a "
                   "failure of stage `error` (its message is in the failure reasons).")
    return "\n".join(out)


# -- figures ---------------------------------------------------------------------------------------


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_rates(summaries: dict[str, dict[str, Any]], path: Path, title: str) -> Path:
    """Success rates as points with their Wilson intervals, one row per summary."""
    names = list(summaries)
    rates = np.array([100 * (summaries[n]["rate"] or 0) for n in names])
    low = np.array([100 * summaries[n]["low"] for n in names])
    high = np.array([100 * summaries[n]["high"] for n in names])
    fig, ax = plt.subplots(figsize=(7.5, 0.42 * len(names) + 1.3))
    y = np.arange(len(names))[::-1]
    ax.errorbar(rates, y, xerr=[rates - low, high - rates], fmt="o", color="#4c72b0", capsize=4)
    left = max(0.0, 5 * np.floor((low.min() - 3) / 5))
    for yi, n, r in zip(y, names, rates):
        ax.annotate(f"{summaries[n]['successes']}/{summaries[n]['trials']}", (r, yi), xytext=(0, 6),
                    textcoords="offset points", ha="center", fontsize=7)
    ax.set_yticks(y, names)
    ax.set_ylim(-0.7, len(names) - 0.3)
    ax.set_xlim(left, 100.8)
    ax.grid(axis="x", alpha=0.3)
    ax.set_xlabel("success [%] (bars: 95 % Wilson interval)")
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def plot_knife_yaw(rows: Sequence[dict[str, Any]], path: Path, title: str) -> Path:
    """Success (green) and failure (red) per knife (rows) and yaw (columns), one panel per task."""
    tasks = sorted({r["task"] for r in rows})
    knives = sorted({r["name"] for r in rows})
    yaws = sorted({r["yaw_deg"] for r in rows})
    fig, axes = plt.subplots(len(tasks), 1, figsize=(10, 1.0 + 0.45 * len(knives) * len(tasks)), squeeze=False)
    cmap = matplotlib.colors.ListedColormap(["#d62728", "#2ca02c", "#dddddd"])
    for ax, task in zip(axes[:, 0], tasks):
        grid = np.full((len(knives), len(yaws)), 2.0)
        for r in rows:
            if r["task"] == task:
                grid[knives.index(r["name"]), yaws.index(r["yaw_deg"])] = float(r["success"])
        ax.imshow(grid, cmap=cmap, vmin=0, vmax=2, aspect="auto")
        ax.set_yticks(range(len(knives)), knives)
        step = max(1, len(yaws) // 12)
        ax.set_xticks(range(0, len(yaws), step), [f"{yaws[i]:g}" for i in range(0, len(yaws), step)])
        sub = rate_of([r for r in rows if r["task"] == task])
        ax.set_title(f"{task}: {sub.successes}/{sub.trials}", fontsize=9)
    axes[-1, 0].set_xlabel("yaw [deg]  (green: success, red: failure)")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def plot_learning_curve(result: dict[str, Any], path: Path) -> Path:
    """Block success with updates vs the updates made before the block (pooled over the orders,
    each order faint), beside the same trials without updates."""
    curve = result["learning_curve"]
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    for order in curve["orders"]:
        x = [b["updates_before"] for b in order["blocks"]]
        ax.plot(x, [100 * b["with_updates"]["rate"] for b in order["blocks"]], "-", color="#4c72b0", alpha=0.25,
                lw=1)
    pooled = curve["pooled"]
    x = np.array([b["updates_before"] for b in pooled])
    for key, style, color, label, dx in (("with_updates", "o-", "#4c72b0", "with updates", -1.0),
                                          ("without_updates", "s--", "#dd8452", "same trials, no updates", 1.0)):
        if any(b[key] is None for b in pooled):
            continue
        r = np.array([100 * b[key]["rate"] for b in pooled])
        err = [r - [100 * b[key]["low"] for b in pooled], [100 * b[key]["high"] for b in pooled] - r]
        ax.errorbar(x + dx, r, yerr=err, fmt=style, color=color, capsize=3, label=f"{label} (pooled)")
    low = min(100 * b[k]["low"] for b in pooled for k in ("with_updates", "without_updates") if b[k])
    ax.set_ylim(max(0.0, 5 * np.floor((low - 3) / 5)), 101)
    ax.set_xlabel(f"codebook updates before the block (mean over {len(curve['orders'])} order(s))")
    ax.set_ylabel("block success [%]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"Learning curve on the novel knives: blocks of {curve['block']} trials; faint: each order; "
                 "bars: 95 % Wilson", fontsize=9)
    return _save(fig, path)


def write_evaluation_plots(result: dict[str, Any], out: Path) -> dict[str, Path]:
    """The evaluation's PNGs in ``out``: baselines, generalization and robustness, learning curve."""
    groups = result["groups"]
    plots = {}
    if "comparison" in groups:
        from kbgrasp.evaluation.worlds import method_order

        ordered = {m: groups["comparison"][m] for m in method_order(list(groups["comparison"]))}
        plots["comparison"] = plot_rates(ordered, out / "baselines.png", "Baselines on the same trials")
    moved = {**{f"gen.: {k}": v for k, v in groups.get("generalization", {}).items()},
             **{f"rob.: {k}": v for k, v in groups.get("robustness", {}).items()}}
    if moved:
        plots["generalization"] = plot_rates(moved, out / "generalization_robustness.png",
                                             "Our codebook, no updates: generalization, robustness")
    if result.get("learning_curve", {}).get("orders"):
        plots["learning_curve"] = plot_learning_curve(result, out / "learning_curve.png")
    return plots


def still_strip(frames: Sequence[np.ndarray], labels: Sequence[str], path: Path, title: str) -> Path:
    """Video stills side by side, each labelled, in one PNG."""
    n = len(frames)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.9 * rows + 0.4), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, frame, label in zip(axes.ravel(), frames, labels):
        ax.imshow(frame)
        ax.set_title(label, fontsize=8)
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


# -- the demo's report -------------------------------------------------------------------------------


def _rel(path: Path, out: Path) -> str:
    return str(Path(path).resolve().relative_to(out.resolve()))


def _megabytes(path: Path) -> str:
    return f"{path.stat().st_size / 1e6:.1f} MB" if path.is_file() else "not written"


def target_note(rate: float | None, target: float = REPLAY_TARGET) -> str:
    """``target >= 95 %: met`` (or ``not met``), judged on the measured rate."""
    met = rate is not None and rate >= target
    return f"target >= {100 * target:g} %: {'met' if met else 'not met'}"


def parameters_note(parameters: dict[str, Any]) -> str:
    """How the stored codebook's network settings compare with the defaults (our reading of Section VI-B)."""
    from dataclasses import asdict

    from kbgrasp.planner.build import NetworkParameters

    def same(a: Any, b: Any) -> bool:
        return list(a) == list(b) if isinstance(b, (list, tuple)) else a == b

    defaults = asdict(NetworkParameters())
    if not all(k in parameters for k in defaults):
        return "with settings the knowledge base does not record"
    changed = [f"{k} {parameters[k]}" for k, v in defaults.items() if not same(parameters[k], v)]
    if not changed:
        return "with the default settings, our reading of the paper's Section VI-B (docs/paper-notes.md)"
    return "with settings other than the defaults: " + ", ".join(changed)


def stored_updates(db: Path, name: str) -> int | None:
    """How many candidates the latest codebook ``name`` in ``db`` has learned since its build
    (the demo builds afresh before its replay, so these are the replay's); None without one."""
    from kbgrasp.errors import UserError
    from kbgrasp.knowledge.store import KnowledgeBase

    if not db.is_file():
        return None
    try:
        with KnowledgeBase.open(db, readonly=True) as kb:
            return int(kb.load_codebook(name)[1].get("updates", 0))
    except UserError:
        return None


def replay_scope(rows: Sequence[dict[str, Any]]) -> str:
    """``novel-1, novel-2 x 36 yaws x 2 tasks``: what the replay ran, from its rows."""
    knives = sorted({r["name"] for r in rows})
    yaws, tasks = {r["yaw_deg"] for r in rows}, {r["task"] for r in rows}
    return f"{', '.join(knives) or 'no knife'} x {len(yaws)} yaw(s) x {len(tasks)} task(s)"


def _trial_keys(rows: Sequence[dict[str, Any]]) -> list[tuple]:
    return sorted((r["name"], float(r["yaw_deg"]), r["task"]) for r in rows)


def _screenshot_moment(shot: dict[str, Any], shown: Sequence[dict[str, Any]]) -> str:
    """Where in its trial the screenshot was taken, from the trial's own stage log."""
    for item in shown:
        log = item.get("log")
        if item.get("trial_id") == shot.get("trial_id") and log is not None:
            stages = [stage for stage, t in zip(log.stage, log.time) if t <= shot["at"]]
            if stages:
                return f"during its `{stages[-1]}` stage"
    return "in the trial"


def _field_kb_line(slots: dict[str, Any] | None) -> str:
    """The field world's knowledge base in one sentence (empty without one)."""
    if not slots:
        return ""
    found = "" if slots.get("exhausted", 0) == 0 else f" ({slots['exhausted']} slots found no grasp in their attempts)"
    return f" `kb_field.sqlite`: {slots['finished']} slots, {slots['candidates']} candidates{found}."


def _cost_lines(cost: dict[str, float] | None) -> list[str]:
    """The run's cost in bare-arm-step equivalents (wall x the bare arm's steps/s, same run)."""
    if not cost:
        return []
    ends = cost.get("bare_arm_steps_per_s_start_end")
    measured = (f"the mean of {ends[0]:,.0f} at the start and {ends[1]:,.0f} at the end of this run" if ends
                else "measured at the start of this run")
    return [(f"Cost: {cost['wall_s']:.0f} s wall x {cost['bare_arm_steps_per_s']:,.0f} bare-arm steps/s "
             f"({measured}) = {cost['bare_arm_steps']:.2e} bare-arm-step equivalents "
             f"(target for the default size: <= 3e7); peak resident memory {cost['peak_rss_mb']:.0f} MB "
             "(target: < 2 GB)."), ""]


def claims_section(out: Path, heading: str = "##") -> list[str]:
    """The paper's claims table from ``out/claims/claims.json`` (written by the demo's claims
    step), saying what ran at the demo's size and what did not; nothing if there is no file."""
    import json

    from kbgrasp.evaluation.claims import claims_table, render_claims

    path = out / "claims" / "claims.json"
    if not path.is_file():
        return []
    result = json.loads(path.read_text())
    demo = result.get("demo", {})
    ran = ["layer-4 sign code counts", "the 36 (codes under each reading of eq 10, the initial sizes and the "
           "deltas)", f"convergence and Figs. 4/5 over {demo.get('seeds', '?')} seeds", "codes after updates"]
    if result.get("delta_validation"):
        yaws = demo.get("validation_yaws", [])
        ran.append(f"delta by leave-one-knife-out ({len(yaws)} yaws x 2 tasks per held-out knife)")
    md = [f"{heading} The paper's claims (`kbgrasp.evaluation.claims`, {demo.get('size', '?')} size)", "",
          (f"Measured in this run ({result.get('seconds', 0):.0f} s) on the knowledge base(s) above and the seeded "
           "synthetic sets: " + "; ".join(ran) + "."
           + (" Not run: " + "; ".join(demo["not_run"]) + "." if demo.get("not_run") else "")
           + (f" The rows of {', '.join(demo['carried'])} are not this run's: they are the measurements of "
              "`benchmarks/claims.py` over several knowledge bases (kbgrasp/evaluation/claims_measured.json, "
              "docs/paper-notes.md)." if demo.get("carried") else "")
           + " `claims/claims.json` holds the measurements; docs/paper-notes.md explains each reading."), "",
          render_claims(claims_table(result)), ""]
    if (out / "claims" / "convergence.png").is_file():
        md += [f"![QE against epoch]({_rel(out / 'claims' / 'convergence.png', out)})", ""]
    return md


def write_report(out: Path, info: dict[str, Any], media: dict[str, Any]) -> Path:
    """``out/report.md`` from ``out/replay.json``, ``out/evaluation/evaluation.json`` and the media."""
    import json

    from kbgrasp.evaluation.experiments import OURS, summarize

    img = out / "img"
    img.mkdir(exist_ok=True)
    replay_rows = json.loads((out / "replay.json").read_text())["trials"]
    result = json.loads((out / "evaluation" / "evaluation.json").read_text())
    replay = summarize(replay_rows)
    plots = write_evaluation_plots(result, img)
    updates = stored_updates(out / "kb.sqlite", result["codebook"]["name"])
    learned = "" if updates is None else f", {updates} update(s)"
    plots["replay"] = plot_knife_yaw(replay_rows, img / "replay_knife_yaw.png",
                                     f"kbgrasp replay{learned}: success by knife and yaw")
    if OURS in result["trials"]:
        plots["no_updates"] = plot_knife_yaw(result["trials"][OURS], img / "no_updates_knife_yaw.png",
                                             "Our codebook without updates: success by knife and yaw")
    without_updates = {}
    if OURS in result["groups"].get("comparison", {}):
        same = _trial_keys(result["trials"][OURS]) == _trial_keys(replay_rows)
        label = "same trials, no updates (evaluate)" if same else "other trials, no updates (evaluate)"
        without_updates[label] = result["groups"]["comparison"][OURS]
    steps, kb, cb = info["steps_s"], info["knowledge_base"], result["codebook"]
    layers = cb["parameters"].get("layers", {})
    md = [
        "# kbgrasp demo report", "",
        (f"Made by `kbgrasp demo --out {out} --workers {info['workers']} --seed {info['seed']}"
        f"{' --full' if info.get('size') == 'full' else ''}` ({info.get('size', 'full')} size) on a machine "
        f"with {info['cpus']} CPU(s), in {steps['total'] / 60:.1f} min. Every figure below is measured in "
        "this run, except those marked as the paper's or as a target; `evaluation/evaluation.json` and "
        "`replay.json` hold every trial."), "",
        *_cost_lines(info.get("cost")),
        "| step | wall time [s] |", "|---|---:|",
        *[f"| {name} | {seconds:.0f} |" for name, seconds in steps.items()], "",
        "## Knowledge base and codebook", "",
        f"`kb.sqlite`: {kb['slots']} slots, {kb['attempts']} executed attempts, {kb['candidates']} candidates"
        + ("" if info.get("paper_collect_status", info["collect_status"]) == 0 else " (**some slots found no grasp**)")
        + "." + _field_kb_line(info.get("field_slots")),
        (f"The codebook (built from them {parameters_note(cb['parameters'])}) has {layers.get('task', '?')} task, "
        f"{layers.get('dims', '?')} dims, {layers.get('orientation', '?')} orientation and {cb['codes']} grasp "
        f"neurons: {cb['codes']} codes ({', '.join(f'{k} {v}' for k, v in cb['codes_per_task'].items())}; "
        f"paper: {PAPER_CODES})."), "",
        f"## Replay: {replay_scope(replay_rows)}", "",
        (f"`kbgrasp replay` selected a code by eq 13 for each trial and executed it with the collection's tests: "
        f"**{replay['successes']}/{replay['trials']} = {pct(replay)}** ({target_note(replay['rate'])})."
        + ("" if updates is None else f" The codebook in `kb.sqlite` learned {updates} candidate(s) since its "
                                      "build, i.e. during this replay.")), "",
        rate_table({f"kbgrasp replay{learned}": replay, **without_updates}), "",
        failed_trials_table(replay_rows), "",
        f"![success by knife and yaw]({_rel(plots['replay'], out)})", "",
    ]
    if "no_updates" in plots:
        md += [f"![success by knife and yaw, no updates]({_rel(plots['no_updates'], out)})", ""]
    md += ["## Evaluation (`kbgrasp evaluate`)", "",
           ("All methods run the identical execution and tests on the same trials; rates carry 95 % Wilson "
           "intervals. docs/evaluation.md describes each experiment."), "",
           evaluation_tables(result).replace("### ", "#### "), ""]
    for key, caption in (("comparison", "baselines"), ("generalization", "generalization and robustness"),
                         ("learning_curve", "learning curve")):
        if key in plots:
            md += [f"![{caption}]({_rel(plots[key], out)})", ""]
    md += claims_section(out)
    md += ["## Trials in pictures", ""]
    for item in media["shown"]:
        row = item["row"]
        outcome = "success" if row["success"] else f"failure ({row['failure_stage']}: {row['failure_reason']})"
        check = "" if item["same_outcome"] else " **(the re-execution's outcome differs from the replay's)**"
        md += [(f"**{item['trial_id']}**: {outcome}; re-executed from its replay row for the pictures{check}. "
               f"Video: [{_rel(item['mp4'], out)}]({_rel(item['mp4'], out)})."), "",
               f"![stills]({_rel(item['stills'], out)})", ""]
    shot = media["screenshot"]
    if shot["png"] is not None:
        showcase = Path(media.get("showcase_rrd") or out / "showcase.rrd")
        md += [(f"The Rerun viewer's own headless screenshot of trial `{shot['trial_id']}` at t = {shot['at']:.2f} s "
                f"({_screenshot_moment(shot, media['shown'])}), from `{showcase.name}` ({_megabytes(showcase)}): "
                "the pictured trials, re-executed, under the same ids as in `replay.rrd` "
                f"({_megabytes(out / 'replay.rrd')}):"),
               "",
               f"![Rerun viewer]({_rel(shot['png'], out)})", ""]
    else:
        md += [f"No Rerun screenshot: {shot['note']}.", ""]
    md += ["## Files", "",
           "- `kb.sqlite`: the knowledge base (candidates, every attempt, the codebooks);",
           "- `replay.rrd`: every replay trial (`rerun replay.rrd`; one timeline per trial), `replay.json`;",
           "- `showcase.rrd`: the trials pictured here;",
           "- `evaluation/evaluation.json` (every trial and summary), `evaluation/evaluation.md` (the tables);",
           *(["- `kb_field.sqlite`: the field world's knowledge base (the second world of the evaluation);"]
             if (out / "kb_field.sqlite").exists() else []),
           *(["- `claims/claims.json`, `claims/convergence.png`: the paper's claims;"]
             if (out / "claims" / "claims.json").exists() else []),
           "- `img/`: the plots and stills; `video/`: the MP4s.", ""]
    path = out / "report.md"
    path.write_text("\n".join(md))
    return path
