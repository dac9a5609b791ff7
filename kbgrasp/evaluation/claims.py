"""The paper's claims, each under a measurement that could come out either way (issue 14).

:func:`run_claims` measures, on the given knowledge bases and the seeded synthetic sets:

* **sign** -- codes, layer-4 sign-sibling pairs and close sibling pairs with the plain and the
  sign-invariant layer 4 (:mod:`kbgrasp.planner.codes`), and the flip test the verdict comes
  from (the build on rows with a seeded half of their hand quaternions negated is the same
  codebook up to the codes' signs);
* **the 36** -- codes under each reading of eq 10 (log base 2, e, 10) and of the initial
  sizes (2^K in every layer, one neuron grown progressively in every layer, or 2^K for the
  dims and one for orientation and grasp), and the delta readings;
* **convergence** -- BLSOM epochs until QE is within 1 % of its final value from the
  Gaussian-kernel, Kaufman and random initial neurons (:mod:`kbgrasp.som.study.convergence`),
  on the 2-D study and on knife data, over seeds;
* **Figs. 4/5** -- regions captured by each method on the 2-D study over seeds;
* **updates** -- codes after updates, warm re-runs against rebuilt branches, beside a fresh
  build on the same rows.

:func:`claims_table` turns the measurements into rows (claim, measured, verdict) and
:func:`render_claims` into the Markdown table that docs/paper-notes.md and the report show.
Everything here is CPU-only and trial-free; the simulated studies (budget sweep, updates
that learn, delta by validation) are not in it yet (docs/paper-notes.md says what is open).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kbgrasp.planner.build import NetworkParameters, layer_sizes
from kbgrasp.psi import LAYOUT
from kbgrasp.planner.codes import close_siblings, same_up_to_sign, sign_siblings
from kbgrasp.som import GrowthCapWarning
from kbgrasp.som.study import convergence
from kbgrasp.som.study.datasets import knife_like, study_2d
from kbgrasp.som.study.study import run_study

PAPER_CODES = 36
HOLDS, DOES_NOT, CANNOT_TELL = "holds", "does not", "cannot tell"

# Readings of eq 10 and of the initial sizes (docs/paper-notes.md, "The 36").
STARTS = {"2^K everywhere": ("2^K", "2^K", "2^K"), "one neuron everywhere": ("one", "one", "one"),
          "2^K dims, one for O and G": ("2^K", "one", "one")}
LOG_BASES = {"log2": 2.0, "ln": math.e, "log10": 10.0}
DELTA_READINGS = {"ours (D 3/2, O 0.5/0.25)": {}, "sentence order (D 0.5/0.25, O 3/2)":
                  {"dims_delta": (0.5, 0.25), "quat_delta": (3.0, 2.0)}}


def _fit(rows: np.ndarray, params: NetworkParameters, **network: Any):
    from dataclasses import replace

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GrowthCapWarning)
        net = replace(params).network()
        for k, v in network.items():
            setattr(net, k, v)
        return net.fit(rows)


# The flip test: the rows' hand quaternions negated on a seeded half of the rows, per seed.
FLIP_SEEDS = (1, 2)


def flipped(rows: np.ndarray, seed: int) -> np.ndarray:
    """``rows`` with the hand quaternion of a seeded random half of them negated (q -> -q)."""
    out = np.array(rows, dtype=float, copy=True)
    f = np.random.default_rng([seed, 59]).random(len(out)) < 0.5
    out[np.ix_(f, np.arange(LAYOUT.hand_quat_columns.start, LAYOUT.hand_quat_columns.stop))] *= -1.0
    return out


def sign_study(rows: np.ndarray) -> dict[str, Any]:
    """Plain layer 4 against ours: codes, sign-sibling pairs, near-duplicate sibling pairs by
    hemisphere, and the flip test (the build on the rows with a seeded half of their hand
    quaternions negated is the same codebook up to the codes' signs, for each of FLIP_SEEDS)."""
    out = {}
    for name, invariant in (("plain layer 4", False), ("ours", True)):
        cb = _fit(rows, NetworkParameters(), grasp_sign_invariant=invariant).codebook_
        same = [same_up_to_sign(cb, _fit(flipped(rows, s), NetworkParameters(),
                                         grasp_sign_invariant=invariant).codebook_) for s in FLIP_SEEDS]
        out[name] = {"codes": cb.n_codes, "sign_sibling_pairs": sign_siblings(cb),
                     "close_sibling_pairs": close_siblings(cb),
                     "flip_invariant": all(same), "flips_same": sum(same), "flips": len(same)}
    hand = rows[:, LAYOUT.hand_quat_columns]
    out["rows_hand_w_below_0.2"] = int(np.sum(np.abs(hand[:, 0]) < 0.2))
    return out


def sign_claim(sign: dict[str, Any], key: str) -> Claim:
    """The layer-4 sign row. Verdict from the flip test on every set: "holds" when ours gives
    the same codebook up to sign whichever sign the rows' hand quaternions carry, "does not"
    otherwise. The sign-sibling and near-duplicate counts are shown beside it (an old result
    without the flip test falls back to "no sign-sibling pairs")."""
    shown = [k for k in sign if not k.startswith("synthetic")] or [key]

    def flips(v: dict[str, Any]) -> str:
        return f", flip test {v['flips_same']}/{v['flips']}" if "flips" in v else ""

    def dup(v: dict[str, Any]) -> str:
        d = v.get("close_sibling_pairs")
        return f" of {d['pairs']} sibling pairs within layer 4's delta_max" if d else ""

    parts = "; ".join(
        f"{k}: plain {sign[k]['plain layer 4']['codes']} codes, {sign[k]['plain layer 4']['sign_sibling_pairs']} "
        f"sign-sibling pairs{flips(sign[k]['plain layer 4'])} -> ours {sign[k]['ours']['codes']} codes, "
        f"{sign[k]['ours']['sign_sibling_pairs']} sign-sibling pairs{dup(sign[k]['ours'])}{flips(sign[k]['ours'])}"
        for k in shown)
    if all("flip_invariant" in v["ours"] for v in sign.values()):
        ok = all(v["ours"]["flip_invariant"] for v in sign.values())
        note = (" (flip test: the build on the rows with a seeded half of their hand quaternions negated, "
                f"same codes up to sign on {sum(v['ours']['flips_same'] for v in sign.values())}/"
                f"{sum(v['ours']['flips'] for v in sign.values())} flips over {len(sign)} sets; a sign-sibling pair "
                "is one of the sibling pairs closer than delta_max whose two hand quaternions lie on opposite "
                "sides of w = 0: docs/paper-notes.md, \"Sign-sibling pairs\")")
    else:
        ok, note = all(v["ours"]["sign_sibling_pairs"] == 0 for v in sign.values()), ""
    return Claim("ours (IV-A, q ~ -q): layer 4 treats the hand quaternion q and -q alike", parts + note,
                 HOLDS if ok else DOES_NOT)


def readings_36(rows: np.ndarray) -> list[dict[str, Any]]:
    """Layer sizes under every reading of eq 10, the initial sizes and the deltas."""
    out = []
    for dname, deltas in DELTA_READINGS.items():
        for sname, start in STARTS.items():
            for bname, base in LOG_BASES.items():
                if start == ("one", "one", "one") and bname != "log2":
                    continue  # the log base plays no part when every group starts from one neuron
                p = NetworkParameters(start=start, log_base=base, **deltas)
                cb = _fit(rows, p).codebook_
                out.append({"deltas": dname, "start": sname, "log": bname, **layer_sizes(cb)})
    return out


def nearest_36(readings: Sequence[dict[str, Any]]) -> dict[str, Any]:
    return min(readings, key=lambda r: (abs(r["grasp"] - PAPER_CODES), r["grasp"]))


def convergence_study(datasets: dict[str, list[np.ndarray]], n_neurons: dict[str, int],
                      sigma_k: dict[str, float], epochs: int = 30, sigma_h0: float = 0.1) -> dict[str, Any]:
    """Per data set: every initialization on every copy (seed = copy index); runs kept for the plot."""
    out = {}
    for name, copies in datasets.items():
        runs = []
        for seed, X in enumerate(copies):
            runs += convergence.study(X, n_neurons[name], sigma_k[name], sigma_h0, epochs, seed)
        out[name] = {"summary": convergence.summarise(runs), "runs": runs, "neurons": n_neurons[name],
                     "sigma_k": sigma_k[name], "epochs": epochs}
    return out


def update_study(base: np.ndarray, extra: np.ndarray, checkpoints: Sequence[int] = (10, 50, 100),
                 seed: int = 2) -> dict[str, list[dict[str, int]]]:
    """Codes after updates with ``extra`` rows (seeded order), warm against rebuilt, beside a
    fresh build on the same rows (docs/paper-notes.md, "Codebook update")."""
    order = np.random.default_rng(seed).permutation(len(extra))[:max(checkpoints)]
    out: dict[str, list[dict[str, int]]] = {}
    for mode in ("warm", "rebuild"):
        from dataclasses import replace

        cb = _fit(base, replace(NetworkParameters(), update=mode)).codebook_
        rows = [{"updates": 0, "codes": cb.n_codes, "fresh": cb.n_codes}]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GrowthCapWarning)
            for k, i in enumerate(order, 1):
                cb.update(extra[i])
                if k in checkpoints:
                    rows.append({"updates": k, "codes": cb.n_codes,
                                 "fresh": _fit(cb.X, NetworkParameters()).n_codes_})
        out[mode] = rows
    return out


def figs_4_5(seeds: Sequence[int]) -> dict[str, Any]:
    """Regions captured and neurons of the Fig. 4/5 methods on the 2-D study, per seed."""
    keys = ("fig4_proposed_blsom", "fig4_kaufman_blsom", "fig5_growing", "fig5_density")
    per: dict[str, list] = {k: [] for k in keys}
    for seed in seeds:
        X, labels = study_2d(seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GrowthCapWarning)
            s = run_study(X, labels, seed=seed)
        for k in keys:
            per[k].append({"regions": s[k]["regions_captured"], "neurons": s[k]["neurons"],
                           "qe": s[k]["quantization_error"]})
    return per


def run_claims(knowledge_bases: dict[str, np.ndarray], seeds: int = 10, epochs: int = 30) -> dict[str, Any]:
    """Every CPU-only measurement of this module on the named candidate sets (psi rows)."""
    t0 = time.perf_counter()
    synthetic = {f"synthetic seed {s}": knife_like(seed=s) for s in range(3)}
    sets = {**knowledge_bases, **synthetic}
    result: dict[str, Any] = {"sign": {k: sign_study(v) for k, v in sets.items()},
                              "thirty_six": {k: readings_36(v) for k, v in sets.items()}}
    conv_sets = {"2-D study": [study_2d(s)[0] for s in range(seeds)],
                 "synthetic knife set (D, O, G)": [knife_like(seed=s)[:, 1:] for s in range(seeds)]}
    neurons = {"2-D study": 11, "synthetic knife set (D, O, G)": PAPER_CODES}
    sig = {"2-D study": 0.1, "synthetic knife set (D, O, G)": 1.0}
    for k, v in knowledge_bases.items():
        name = f"{k} (D, O, G)"
        conv_sets[name] = [v[:, 1:]] * seeds  # one data set; only the random init varies with the seed
        neurons[name], sig[name] = min(PAPER_CODES, len(v)), 1.0  # a tiny knowledge base: one neuron per row at most
    result["convergence"] = convergence_study(conv_sets, neurons, sig, epochs)
    result["figs_4_5"] = figs_4_5(range(seeds))
    result["updates"] = update_study(knife_like(seed=0), knife_like(seed=1))
    result["seconds"] = time.perf_counter() - t0
    return result


@dataclass(frozen=True)
class Claim:
    claim: str
    measured: str
    verdict: str


def _conv_verdict(summary: dict[str, Any]) -> tuple[str, str]:
    g = np.array(summary["gaussian kernel"]["epochs"])
    parts, verdicts = [], []
    for other in ("kaufman", "random"):
        o = np.array(summary[other]["epochs"])
        faster, slower = int(np.sum(g < o)), int(np.sum(g > o))
        n = len(g)
        parts.append(f"{other} {o.mean():.1f} (GK faster in {faster}/{n}, slower in {slower}/{n})")
        verdicts.append(HOLDS if faster >= 0.7 * n else DOES_NOT if slower >= 0.7 * n or g.mean() > o.mean()
                        else CANNOT_TELL)
    verdict = HOLDS if all(v == HOLDS for v in verdicts) else DOES_NOT if DOES_NOT in verdicts else CANNOT_TELL
    return f"GK {g.mean():.1f} epochs; " + ", ".join(parts), verdict


def claims_table(result: dict[str, Any], collected: str | None = None) -> list[Claim]:
    """Rows of (claim, measured, verdict) from :func:`run_claims` output (JSON-loaded or not)."""
    rows = []
    names = [k for k in result["thirty_six"] if not k.startswith("synthetic")]
    key = collected or (names[0] if names else next(iter(result["thirty_six"])))
    readings = result["thirty_six"][key]
    default = next(r for r in readings if r["start"] == "2^K everywhere" and r["log"] == "log2"
                   and r["deltas"].startswith("ours"))
    near = nearest_36(readings)
    others = [k for k in result["thirty_six"] if k != key]
    spread = ", ".join(
        f"{k}: {next(r['grasp'] for r in result['thirty_six'][k] if r['start'] == '2^K everywhere' and r['log'] == 'log2' and r['deltas'].startswith('ours'))}"
        for k in others)
    rows.append(Claim(
        "VI-B: the network condenses the knife candidates into 36 representative grasps",
        f"{default['grasp']} codes on {key} with our reading ({spread}); nearest 36: {near['grasp']} "
        f"({near['start']}, {near['log']}, deltas {near['deltas']})",
        DOES_NOT if default["grasp"] != PAPER_CODES else HOLDS))
    rows.append(sign_claim(result["sign"], key))
    for name, c in result["convergence"].items():
        measured, verdict = _conv_verdict(c["summary"])
        rows.append(Claim(f"abstract: the Gaussian-kernel initialization converges faster ({name}, "
                          f"{c['neurons']} neurons, {len(c['summary']['random']['epochs'])} seeds)",
                          f"epochs to QE within 1 % of final: {measured}", verdict))
    f = result["figs_4_5"]
    n = len(f["fig4_proposed_blsom"])

    def all11(k: str) -> int:
        return sum(r["regions"] == 11 for r in f[k])

    rows.append(Claim("Fig. 4: Gaussian-kernel + BLSOM captures all 11 regions, Kaufman + BLSOM misses the corners",
                      f"all 11 regions: proposed {all11('fig4_proposed_blsom')}/{n} seeds, "
                      f"Kaufman {all11('fig4_kaufman_blsom')}/{n}",
                      HOLDS if all11("fig4_proposed_blsom") == n and all11("fig4_kaufman_blsom") < n / 2
                      else CANNOT_TELL if all11("fig4_proposed_blsom") > all11("fig4_kaufman_blsom") else DOES_NOT))
    grow = [r["neurons"] for r in f["fig5_growing"]]
    dens = [r["neurons"] for r in f["fig5_density"]]
    rows.append(Claim("Fig. 5a: the auto-growing network ends at 11 neurons, one per region",
                      f"neurons {min(grow)}-{max(grow)} (mean {np.mean(grow):.1f}), all 11 regions on "
                      f"{all11('fig5_growing')}/{n} seeds",
                      HOLDS if all(g == 11 for g in grow) and all11("fig5_growing") == n else DOES_NOT))
    rows.append(Claim("Fig. 5b: the density-based method needs more neurons",
                      f"density-based (our reconstruction of ref. [22]) {np.mean(dens):.1f} neurons against "
                      f"{np.mean(grow):.1f}",
                      HOLDS if np.mean(dens) > np.mean(grow) else DOES_NOT))
    if "updates" in result:
        u = result["updates"]
        last_w, last_r = u["warm"][-1], u["rebuild"][-1]
        rows.append(Claim(
            "IV-D/V-B: the network adjusts its size as the codebook is updated (updates track the data)",
            f"synthetic set, {last_r['updates']} updates: rebuilt branches {last_r['codes']} codes, fresh build "
            f"{last_r['fresh']}; warm re-runs (the reading before) {last_w['codes']} against {last_w['fresh']}",
            HOLDS if all(r["codes"] == r["fresh"] for r in u["rebuild"]) else DOES_NOT))
    rows += sweep_claims(result.get("budget_sweep"))
    rows += learning_claims(result.get("learning"))
    v = result.get("delta_validation")
    by_kb = result.get("delta_validation_by_kb")
    if by_kb and len(by_kb) > 1:
        v = {name: {"successes": sum(r[name]["successes"] for r in by_kb.values()),
                    "trials": sum(r[name]["trials"] for r in by_kb.values())} for name in next(iter(by_kb.values()))}
    if v:
        from kbgrasp.evaluation.experiments import wilson_interval

        parts, best = [], max(v, key=lambda k: v[k]["successes"] / max(1, v[k]["trials"]))
        for name, r in v.items():
            low, high = wilson_interval(r["successes"], r["trials"])
            parts.append(f"{name} {r['successes']}/{r['trials']} [{100 * low:.0f}, {100 * high:.0f} %]")
        (a, ra), (b, rb) = list(v.items())[:2]
        la, ha = wilson_interval(ra["successes"], ra["trials"])
        lb, hb = wilson_interval(rb["successes"], rb["trials"])
        clear = ha < lb or hb < la
        spread = ""
        if by_kb and len(by_kb) > 1:
            spread = " (pooled over " + ", ".join(
                f"{kb}: " + " / ".join(f"{r[n]['successes']}/{r[n]['trials']}" for n in r) for kb, r in by_kb.items()) + ")"
        rows.append(Claim("VI-B: the delta pairs (which layer gets which), chosen by leave-one-knife-out on the six "
                          "training knives (build on five, replay with updates on the sixth)",
                          "; ".join(parts) + spread + (f": {best} is better" if clear else ": the intervals overlap"),
                          f"{HOLDS} for {best}" if clear else CANNOT_TELL))
    else:
        rows.append(Claim("VI-B: the delta pairs of Section VI-B (which layer gets which is ambiguous)",
                          "not chosen by validation yet (issue 14 item 6: leave-one-knife-out)", CANNOT_TELL))
    return rows


def _pooled(points: Sequence[dict[str, Any]]) -> tuple[int, int, float, float]:
    from kbgrasp.evaluation.experiments import wilson_interval

    s, t = sum(p["successes"] for p in points), sum(p["trials"] for p in points)
    low, high = wilson_interval(s, t)
    return s, t, low, high


def sweep_claims(sweep: dict[str, Any] | None) -> list[Claim]:
    """Rows of the code-budget sweep (:mod:`kbgrasp.evaluation.budget_sweep`), pooled over its
    knowledge bases: whether 36 codes keep the full set's success, and whether ours beats the
    other ways of choosing as many codes."""
    from kbgrasp.evaluation.budget_sweep import NEAREST, OURS, SWEEP_METHODS

    claim_small = ("VI-B/VI-C: a codebook of a few representative grasps (the paper's 36) keeps the success "
                   "of the full candidate set")
    claim_best = ("IV: the dynamic network's codes beat other ways of choosing as many codes (k-means, "
                  "k-medoids, a random subset), at 12 to 96 codes")
    if not sweep:
        return [Claim(claim_small, "the code-budget sweep was not run here (benchmarks/claims.py --studies sweep)",
                      CANNOT_TELL), Claim(claim_best, "not run here (the same sweep)", CANNOT_TELL)]
    kbs = sweep["knowledge_bases"]
    pts = [p for r in kbs.values() for p in r["points"]]

    def at(method: str, n: Any) -> list[dict[str, Any]]:
        return [p for p in pts if p["method"] == method and p["requested"] == n]

    full = at(NEAREST, "all")
    fs, ft, fl, fh = _pooled(full)
    ours36 = at(OURS, 36)
    os_, ot, ol, oh = _pooled(ours36)
    met = sum(p["met"] for p in ours36)
    codes = sorted({p["codes"] for p in ours36})
    small = (f"36 codes (met on {met}/{len(ours36)} knowledge bases; codes {codes}): ours {os_}/{ot} = "
             f"{100 * os_ / max(ot, 1):.1f} % [{100 * ol:.1f}, {100 * oh:.1f}]; nearest raw candidate ({len(full)} KBs, "
             f"all candidates) {fs}/{ft} = {100 * fs / max(ft, 1):.1f} % [{100 * fl:.1f}, {100 * fh:.1f}]")
    # holds: ours at 36 within (or above) the full set's interval; does not: its whole interval below
    verdict_small = DOES_NOT if oh < fl else HOLDS if os_ / max(ot, 1) >= fl else CANNOT_TELL
    parts, wins, losses, o_above = [], 0, 0, []
    for n in sorted({p["requested"] for p in pts if isinstance(p["requested"], int)}):
        o = _pooled(at(OURS, n))
        others = {m: _pooled(at(m, n)) for m in SWEEP_METHODS if m not in (OURS, NEAREST) and at(m, n)}
        best = max(others, key=lambda m: others[m][0] / max(others[m][1], 1))
        b = others[best]
        o_above.append(o[0] / max(o[1], 1) > b[0] / max(b[1], 1))
        if o[2] > b[3]:
            wins += 1
        elif o[3] < b[2]:
            losses += 1
        parts.append(f"{n}: ours {100 * o[0] / max(o[1], 1):.0f} % against {best} {100 * b[0] / max(b[1], 1):.0f} %")
    verdict_best = (HOLDS if wins and not losses and wins >= len(parts) / 2
                    else DOES_NOT if losses or not any(o_above) else CANNOT_TELL)
    unmet = [f"{name} --codes {p['requested']} ({p['codes']} instead)" for name, r in kbs.items()
             for p in r["points"] if p["method"] == OURS and not p["met"]]
    best_line = ("pooled rates at each size: " + "; ".join(parts) + f"; ours clearly above the best other at {wins}, "
                 f"clearly below at {losses} of {len(parts)} sizes (95 % Wilson, pooled over {len(kbs)} knowledge bases)"
                 + (f"; budgets not met: {', '.join(unmet)}" if unmet else ""))
    return [Claim(claim_small, small, verdict_small), Claim(claim_best, best_line, verdict_best)]


def learning_claims(learning: dict[str, Any] | None) -> list[Claim]:
    """One row per world of the learning study (:mod:`kbgrasp.evaluation.learning`)."""
    from kbgrasp.evaluation.learning import FROZEN, NEAREST, OURS, learning_verdict

    claim = "V-B: updates from each execution improve the codebook (learned on a stream, measured on held-out queries)"
    if not learning:
        return [Claim(claim, "the learning study was not run here (benchmarks/claims.py --studies learning)",
                      CANNOT_TELL)]
    rows = []
    for world, per_kb in learning.items():
        runs = list(per_kb.values())
        v = learning_verdict(runs)
        end = runs[0]["checkpoints"][-1]
        nn = sum(r["planners"][NEAREST]["curve"][-1]["successes"] for r in runs)
        nn0 = sum(r["planners"][NEAREST]["curve"][0]["successes"] for r in runs)
        spread = ", ".join(f"{r['planners'][FROZEN]['curve'][-1]['successes']}->{r['planners'][OURS]['curve'][-1]['successes']}"
                           for r in runs)
        rows.append(Claim(f"{claim}, {world} world",
                          f"{len(runs)} knowledge bases x {runs[0]['held_out']} held-out queries, after {end} stream "
                          f"queries (exploration up to {runs[0]['max_attempts']} executions): ours as built "
                          f"{v['before']}/{v['trials']} -> with updates {v['after']}/{v['trials']} (per KB {spread}; "
                          f"gained {v['gained']}, lost {v['lost']}, sign test p = {v['p']:.2g}); nearest neighbour "
                          f"appending {nn0} -> {nn}", v["verdict"]))
    return rows


MEASURED = Path(__file__).with_name("claims_measured.json")  # written by benchmarks/claims.py --write-notes
CARRIED = {"budget_sweep": "the code-budget sweep", "learning": "the learning study",
           "delta_validation_by_kb": "delta by leave-one-knife-out over several knowledge bases"}


def measured_elsewhere(result: dict[str, Any], path: Path = MEASURED) -> list[str]:
    """Put the simulated studies that ``result`` lacks into it, from ``path`` (the
    benchmark's summary); returns what was carried (nothing if there is no file). A study
    the run measured itself is never replaced."""
    import json

    if not path.is_file():
        return []
    measured = json.loads(path.read_text())
    carried = []
    for key, label in CARRIED.items():
        if key in measured and key not in result:
            if key == "delta_validation_by_kb" and result.get("delta_validation"):
                continue  # this run validated the deltas itself
            result[key] = measured[key]
            carried.append(label)
    return carried


def render_claims(rows: Sequence[Claim]) -> str:
    """The claims as a Markdown table (claim | measured | verdict)."""
    lines = ["| claim | measured | verdict |", "|---|---|---|"]
    lines += [f"| {r.claim} | {r.measured} | **{r.verdict}** |" for r in rows]
    return "\n".join(lines)


def jsonable(obj: Any) -> Any:
    """:func:`run_claims` output as plain JSON data: the convergence runs (kept for the plot)
    left out, numpy scalars as Python numbers."""
    from kbgrasp.som.study.convergence import Run

    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items() if k != "runs"}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj if not isinstance(v, Run)]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def render_claims_file(path: str | Path) -> str:
    """:func:`render_claims` of a ``claims.json`` written by ``benchmarks/claims.py`` (for the report)."""
    import json

    return render_claims(claims_table(json.loads(Path(path).read_text())))


# -- delta by validation (issue 14 item 6) ---------------------------------------------------------

DELTA_CANDIDATES = {"ours (D 3/2, O 0.5/0.25)": NetworkParameters(),
                    "sentence order (D 0.5/0.25, O 3/2)": NetworkParameters(dims_delta=(0.5, 0.25),
                                                                            quat_delta=(3.0, 2.0))}


def leave_one_knife_out(table, yaws: Sequence[float], workers: int = 1, learn: bool = True,
                        candidates: dict[str, NetworkParameters] | None = None,
                        on_trial=None, cache: Any = None, executor: Any = None) -> dict[str, Any]:
    """Each delta reading built on five training knives and replayed on the sixth (with updates
    as in Section V-B unless ``learn`` is False), for every training knife: the choice of
    delta is made on training data only; Table IV stays a test set.

    ``table`` is a :class:`~kbgrasp.knowledge.store.CandidateTable` of the six training knives.
    Returns per reading the successes and trials per held-out knife and in total.
    With ``cache`` (a :class:`~kbgrasp.evaluation.trialcache.TrialCache`) every execution goes
    through it (on ``executor``, else ``workers`` spawned here): where the two readings pick the
    same grasp for a query the trial runs once, and a stopped run resumes.
    """
    from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES
    from kbgrasp.planner.ours import CodebookPlanner
    from kbgrasp.planner.replay import Query, replay
    from kbgrasp.tasks import Task
    from kbgrasp.workers import spawn_executor

    candidates = candidates or DELTA_CANDIDATES
    own = executor is None and workers > 1
    executor = spawn_executor(workers) if own else executor
    if cache is not None:
        from kbgrasp.evaluation.trialcache import CachedReplayExecutor

        run_on = CachedReplayExecutor(cache, executor)
    else:
        run_on = executor
    out: dict[str, Any] = {}
    try:
        for name, params in candidates.items():
            folds = {}
            for held in TRAINING_KNIVES:
                dims = np.asarray(PRESETS[held].as_cm)
                keep = ~np.all(np.isclose(table.knife, dims), axis=1)
                if keep.all():
                    raise ValueError(f"no candidate of {held} in the table")
                cb = _fit(table.psi[keep], params).codebook_
                queries = [Query(PRESETS[held], float(y), t) for y in yaws for t in Task]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", GrowthCapWarning)
                    planner = CodebookPlanner.prefit(cb, learn=learn)
                    trials = list(replay(planner, queries, run_on))
                wins = sum(bool(t.result.success) for t in trials)
                folds[held] = {"successes": wins, "trials": len(trials)}
                if on_trial:
                    on_trial(name, held, wins, len(trials))
            total = sum(f["successes"] for f in folds.values()), sum(f["trials"] for f in folds.values())
            out[name] = {"folds": folds, "successes": total[0], "trials": total[1]}
    finally:
        if own and executor is not None:
            executor.shutdown(cancel_futures=True)
    return out
