"""The claims table: verdicts follow the measurements (each can come out either way)."""

import numpy as np

from kbgrasp.evaluation.claims import (CANNOT_TELL, DOES_NOT, HOLDS, claims_table, nearest_36, render_claims)
from kbgrasp.som.study.convergence import convergence_epoch, study, summarise
from kbgrasp.som.study.datasets import study_2d


def _reading(start, log, codes, deltas="ours (D 3/2, O 0.5/0.25)"):
    return {"deltas": deltas, "start": start, "log": log, "task": 2, "dims": 12, "orientation": 72, "grasp": codes}


def _result(codes=199, gk=(3, 3, 3), kaufman=(5, 5, 5), pairs=0):
    conv = {"gaussian kernel": {"epochs": list(gk)}, "kaufman": {"epochs": list(kaufman)},
            "random": {"epochs": [9, 9, 9]}}
    f = {k: [{"regions": 11, "neurons": 11, "qe": 0.05}] * 3
         for k in ("fig4_proposed_blsom", "fig4_kaufman_blsom", "fig5_growing", "fig5_density")}
    return {"thirty_six": {"kb": [_reading("2^K everywhere", "log2", codes), _reading("one neuron everywhere", "log2", 40)]},
            "sign": {"kb": {"plain layer 4": {"codes": 201, "sign_sibling_pairs": 15},
                            "ours": {"codes": 199, "sign_sibling_pairs": pairs}}},
            "convergence": {"2-D": {"summary": conv, "neurons": 11}}, "figs_4_5": f,
            "updates": {"warm": [{"updates": 10, "codes": 90, "fresh": 100}],
                        "rebuild": [{"updates": 10, "codes": 100, "fresh": 100}]}}


def _verdict(rows, words):
    return next(r.verdict for r in rows if words in r.claim)


def test_verdicts_follow_the_numbers():
    rows = claims_table(_result())
    assert _verdict(rows, "36 representative") == DOES_NOT
    assert _verdict(claims_table(_result(codes=36)), "36 representative") == HOLDS
    assert _verdict(rows, "converges faster") == HOLDS
    assert _verdict(claims_table(_result(gk=(7, 7, 7))), "converges faster") == DOES_NOT
    assert _verdict(claims_table(_result(gk=(4, 6, 5))), "converges faster") == CANNOT_TELL
    assert _verdict(rows, "q and -q") == HOLDS
    assert _verdict(claims_table(_result(pairs=3)), "q and -q") == DOES_NOT
    # with the flip test, the verdict is the flip test's (sign-sibling pairs are shown, not judged)
    flip = _result(pairs=2)
    flip["sign"]["kb"]["ours"].update(flip_invariant=True, flips_same=2, flips=2)
    flip["sign"]["kb"]["plain layer 4"].update(flip_invariant=False, flips_same=0, flips=2)
    assert _verdict(claims_table(flip), "q and -q") == HOLDS
    flip["sign"]["kb"]["ours"].update(flip_invariant=False, flips_same=1)
    assert _verdict(claims_table(flip), "q and -q") == DOES_NOT
    assert _verdict(rows, "density-based") == DOES_NOT  # 11 neurons against 11
    assert _verdict(rows, "adjusts its size") == HOLDS
    assert _verdict(rows, "Fig. 4") == DOES_NOT  # Kaufman captured all 11 too
    table = render_claims(rows)
    assert table.startswith("| claim | measured | verdict |") and table.count("\n") == len(rows) + 1
    assert nearest_36(_result()["thirty_six"]["kb"])["grasp"] == 40


def test_convergence_epoch_and_the_study():
    assert convergence_epoch(np.array([2.0, 1.5, 1.005, 1.0])) == 2
    assert convergence_epoch(np.array([1.0, 1.0])) == 0
    X, _ = study_2d(0)
    runs = study(X, 11, 0.1, 0.1, 8, seed=0)
    assert [r.method for r in runs] == ["gaussian kernel", "kaufman", "random"]
    assert all(r.curve.shape == (9,) for r in runs)
    s = summarise(runs)
    assert s["random"]["runs"] == 1 and 0 <= s["kaufman"]["epochs_mean"] <= 8
