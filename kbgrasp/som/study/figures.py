"""PNG figures of the study (Figs. 4 and 5 of the paper), drawn headless with matplotlib."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _panel(ax, X: np.ndarray, labels: np.ndarray, marks: list[tuple[str, np.ndarray, str]], title: str) -> None:
    ax.scatter(X[:, 0], X[:, 1], s=6, c="0.55", marker=".", label="data")
    for name, W, style in marks:
        face = "none" if style == "o" else None
        ax.scatter(W[:, 0], W[:, 1], s=70 if style == "o" else 55, marker=style,
                   facecolors=face, edgecolors="C3" if style == "o" else None,
                   c=None if style == "o" else "C0", linewidths=1.5, label=name)
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper center")


def draw(study: dict, X: np.ndarray, labels: np.ndarray, out: Path) -> list[Path]:
    """Write fig4.png and fig5.png into ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def w(key: str) -> np.ndarray:
        return np.asarray(study[key]["weights"])

    def caption(key: str) -> str:
        s = study[key]
        return f"{s['regions_captured']}/{s['regions']} regions, QE {s['quantization_error']:.3f}, ARI {s['ari']:.2f}"

    paths = []
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6))
    _panel(axes[0], X, labels, [("proposed", w("fig4_proposed_initial"), "o"),
                                ("Kaufman", w("fig4_kaufman_initial"), "x")], "(a) initial neurons")
    _panel(axes[1], X, labels, [("proposed + BLSOM", w("fig4_proposed_blsom"), "o")],
           "(b) proposed: " + caption("fig4_proposed_blsom"))
    _panel(axes[2], X, labels, [("Kaufman + BLSOM", w("fig4_kaufman_blsom"), "x")],
           "(c) Kaufman: " + caption("fig4_kaufman_blsom"))
    fig.tight_layout()
    paths.append(out / "fig4.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.6))
    panels = ((axes[0], "fig5_growing", "(a) auto-growing"), (axes[1], "fig5_density", "(b) density-based"))
    for ax, key, name in panels:
        _panel(ax, X, labels, [("neurons", w(key), "o")],
               f"{name}: {study[key]['neurons']} neurons, " + caption(key))
    fig.tight_layout()
    paths.append(out / "fig5.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
