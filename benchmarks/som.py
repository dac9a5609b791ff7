"""Benchmarks of kbgrasp.som against MiniSom and scikit-learn, all in one process.

    python benchmarks/som.py [--sizes 432,10000,100000] [--json out.json]

Needs the ``bench`` extra (minisom, scikit-learn). Prints, for U[0,1]^24 data (seed 0) and
36 neurons: the BLSOM epoch time against MiniSom's true batch map (train_batch_offline,
6 x 6 grid) and a KMeans fit; the Gaussian-kernel init time; the four-layer build on the
knife-shaped set (432 rows and ~100 000 rows of repeated trials); selection latency and
throughput; update time; and the 2-D study over seeds and region spacings.
Every method runs on one core (see the thread pinning below).
Targets (issue 4): BLSOM >= 20x MiniSom per epoch; build at 100 000 <= 60 s;
select <= 50 us single and >= 1e6/s batched; update <= 10 ms at 432.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings

# One core for every method (MiniSom is single-threaded anyway). On this 2-core machine,
# shared with other jobs, 2-thread OpenBLAS made the same matrix product ~10x slower
# (spin-waiting for a busy core), so thread counts are pinned before numpy loads.
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402

from kbgrasp import psi  # noqa: E402
from kbgrasp.som import GrowthCapWarning, LayeredNetwork, init_gaussian_kernel  # noqa: E402
from kbgrasp.som.blsom import epoch  # noqa: E402
from kbgrasp.som.study.datasets import TABLE_III_DIMS_CM, knife_like, study_2d  # noqa: E402
from kbgrasp.som.study.study import run_study  # noqa: E402
from kbgrasp.tasks import Task  # noqa: E402


def best_of(fn, repeat: int) -> float:
    """Smallest wall time of ``repeat`` runs [s]."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_epochs(sizes: list[int]) -> list[dict]:
    from minisom import MiniSom
    from sklearn.cluster import KMeans

    out = []
    KMeans(2, n_init=1, random_state=0).fit(np.random.default_rng(0).random((64, 2)))  # warm-up (thread pools)
    for n in sizes:
        X = np.random.default_rng(0).random((n, 24))
        W0 = X[:36].copy()
        t_blsom = best_of(lambda: epoch(X, W0, 0.5), 3 if n > 10_000 else 10)
        som = MiniSom(6, 6, 24, sigma=1.0, learning_rate=0.5, random_seed=0)
        som.random_weights_init(X)
        t_minisom = best_of(lambda: som.train_batch_offline(X, 1), 1 if n > 10_000 else 3)
        t_kmeans = best_of(lambda: KMeans(36, n_init=1, random_state=0).fit(X), 1)
        row = {"n": n, "blsom_epoch_s": t_blsom, "minisom_batch_epoch_s": t_minisom,
               "ratio_minisom_over_blsom": t_minisom / t_blsom, "kmeans_fit_s": t_kmeans}
        out.append(row)
        print(f"epoch  n={n:>6}: BLSOM {t_blsom * 1e3:8.2f} ms  MiniSom train_batch_offline {t_minisom * 1e3:9.1f} ms"
              f"  ratio {row['ratio_minisom_over_blsom']:6.1f}x (target >= 20x)  KMeans fit {t_kmeans * 1e3:8.1f} ms")
    return out


def bench_init(sizes: list[int]) -> list[dict]:
    out = []
    for n in sizes:
        X = np.random.default_rng(0).random((n, 24))
        t = best_of(lambda: init_gaussian_kernel(X, 36, 1.0), 1)
        out.append({"n": n, "gaussian_init_s": t})
        print(f"init   n={n:>6}: Gaussian-kernel init, 36 neurons, sigma_k=1: {t:8.3f} s")
    return out


def bench_network() -> dict:
    res: dict = {}
    K = knife_like(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GrowthCapWarning)
        t = time.perf_counter()
        net = LayeredNetwork(psi.LAYOUT).fit(K)
        res["build_432_s"] = time.perf_counter() - t
        res["codes_432"] = net.n_codes_
        readings = {"log base e": {"log_base": np.e}, "log base 10": {"log_base": 10.0},
                    "sentence order (D 0.5/0.25, O 3/2)": {"dims_delta": (0.5, 0.25), "quat_delta": (3.0, 2.0)},
                    "O and G swapped (O 0.15/0.1, G 3/2)": {"quat_delta": (0.15, 0.1), "grasp_delta": (3.0, 2.0)}}
        res["codes_432_other_readings"] = {k: LayeredNetwork(psi.LAYOUT, **v).fit(K).n_codes_ for k, v in readings.items()}
        n_trials = -(-100_000 // len(K))
        big = knife_like(n_trials=n_trials, seed=0)[np.random.default_rng(0).permutation(n_trials * len(K))[:100_000]]
        t = time.perf_counter()
        big_net = LayeredNetwork(psi.LAYOUT).fit(big)
        res["build_100k_s"] = time.perf_counter() - t
        res["codes_100k"] = big_net.n_codes_
    res["growth_warnings"] = len(caught)
    print(f"build  432 knife-shaped rows, Section VI-B parameters: {res['build_432_s'] * 1e3:.1f} ms, "
          f"{res['codes_432']} codes (paper: 36); other readings: {res['codes_432_other_readings']}")
    print(f"build  100000 rows (432-row design x {n_trials} noisy trials): {res['build_100k_s']:.2f} s "
          f"(target <= 60 s), {res['codes_100k']} codes, {res['growth_warnings']} growth warnings")

    cb = net.codebook_
    q, d = psi.yaw_quat(125.0), np.array([27.0, 3.0, 1.6])
    cb.select(Task.TOOL_USE, d, q)
    n_calls = 20_000
    t = time.perf_counter()
    for _ in range(n_calls):
        cb.select(Task.TOOL_USE, d, q)
    res["select_single_us"] = (time.perf_counter() - t) / n_calls * 1e6
    rng = np.random.default_rng(1)
    m = 1_000_000
    tasks = rng.integers(0, 2, m).astype(float)
    dims = TABLE_III_DIMS_CM[rng.integers(0, 6, m)] + rng.normal(0, 1.0, (m, 3))
    quats = psi.canonical_quat(rng.normal(size=(m, 4)))
    t = best_of(lambda: cb.select_batch(tasks, dims, quats), 2)
    res["select_batch_per_s"] = m / t
    print(f"select single: {res['select_single_us']:.1f} us (target <= 50 us); "
          f"batched 1e6: {res['select_batch_per_s']:.3g}/s (target >= 1e6/s)")

    extra = knife_like(seed=1)
    times = []
    for row in extra[np.random.default_rng(2).permutation(len(extra))[:200]]:
        t = time.perf_counter()
        cb.update(row)
        times.append(time.perf_counter() - t)
    res["update_median_ms"] = float(np.median(times) * 1e3)
    res["update_p95_ms"] = float(np.percentile(times, 95) * 1e3)
    res["update_max_ms"] = float(np.max(times) * 1e3)
    print(f"update from 432 rows (200 new executions, one at a time): median {res['update_median_ms']:.2f} ms, "
          f"95th percentile {res['update_p95_ms']:.2f} ms, max {res['update_max_ms']:.2f} ms (target <= 10 ms)")
    return res


def bench_study(seeds: range, radii: tuple[float, ...]) -> list[dict]:
    out = []
    keys = ("fig4_proposed_blsom", "fig4_kaufman_blsom", "fig5_growing", "fig5_density")
    for radius in radii:
        per = {k: [] for k in keys}
        for seed in seeds:
            X, labels = study_2d(seed, radius)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", GrowthCapWarning)
                s = run_study(X, labels, seed=seed)
            for k in keys:
                per[k].append((s[k]["regions_captured"], s[k]["neurons"], s[k]["quantization_error"], s[k]["ari"],
                               s[k].get("converged", True)))
        row = {"radius": radius, "seeds": len(seeds)}
        print(f"study  radius {radius:.2f}, {len(seeds)} seeds: mean regions / neurons / QE / ARI, converged")
        for k in keys:
            a = np.array([p[:4] for p in per[k]], dtype=float)
            conv = sum(bool(p[4]) for p in per[k])
            all11 = int(np.sum(a[:, 0] == 11))
            row[k] = {"regions_mean": a[:, 0].mean(), "all_11": all11, "neurons_mean": a[:, 1].mean(),
                      "qe_mean": a[:, 2].mean(), "ari_mean": a[:, 3].mean(), "converged": conv}
            print(f"    {k:<22} {a[:, 0].mean():5.2f} ({all11}/{len(seeds)} all 11)  {a[:, 1].mean():5.2f}  "
                  f"{a[:, 2].mean():.4f}  {a[:, 3].mean():.3f}  {conv}/{len(seeds)}")
        out.append(row)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="432,10000,100000", help="rows for the epoch and init timings")
    p.add_argument("--json", help="also write the figures as JSON")
    args = p.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    results = {"epochs": bench_epochs(sizes), "init": bench_init(sizes), "network": bench_network(),
               "study": bench_study(range(10), (0.25, 0.30, 0.35))}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
