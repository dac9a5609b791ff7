"""``kbgrasp reproduce``: files written, metrics measured, user data, one-line errors."""

import json

import numpy as np
import pytest

from kbgrasp.cli import main
from kbgrasp.som.study.datasets import study_2d
from kbgrasp.som.study.study import run_study

METHODS = ("fig4_proposed_blsom", "fig4_kaufman_blsom", "fig5_growing", "fig5_density")


def test_reproduce_writes_figures_and_metrics(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--seed", "1"]) == 0
    for name in ("fig4.png", "fig5.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = json.loads((tmp_path / "metrics.json").read_text())
    X, labels = study_2d(1)
    for key in METHODS:
        s = m[key]
        assert set(s) >= {"regions_captured", "quantization_error", "ari", "neurons", "seconds"}
        W = np.array(s["weights"])
        qe = np.linalg.norm(X[:, None] - W[None], axis=2).min(axis=1).mean()
        assert s["quantization_error"] == pytest.approx(qe) and s["neurons"] == len(W)
    assert "fig4_proposed_blsom" in capsys.readouterr().out


def test_proposed_init_captures_all_regions_on_the_default_data():
    X, labels = study_2d(0)
    study = run_study(X, labels)
    assert study["fig4_proposed_blsom"]["regions_captured"] == 11
    assert study["fig4_proposed_initial"]["regions_captured"] == 11


def test_user_csv(tmp_path):
    rng = np.random.default_rng(0)
    points = np.vstack([rng.normal(0, 0.05, (20, 2)), rng.normal(1, 0.05, (20, 2))])
    rows = ["x,y,label"] + [f"{x:.4f},{y:.4f},{'a' if i < 20 else 'b'}" for i, (x, y) in enumerate(points)]
    (tmp_path / "d.csv").write_text("\n".join(rows) + "\n")
    assert main(["reproduce", "--data", str(tmp_path / "d.csv"), "--out", str(tmp_path / "o")]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["n_regions"] == 2 and m["fig4_proposed_blsom"]["neurons"] == 2


@pytest.mark.parametrize("text, words", [
    ("x,y\n1,2\n3,4\n", "missing column(s) label"),
    ("x,y,label\n1,nan,a\n3,4,b\n", "must be finite"),
    ("x,y,label\n1,two,a\n3,4,b\n", "must be numbers"),
])
def test_bad_csv_is_one_line_exit_2(tmp_path, capsys, text, words):
    (tmp_path / "bad.csv").write_text(text)
    assert main(["reproduce", "--data", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_missing_csv(tmp_path, capsys):
    assert main(["reproduce", "--data", str(tmp_path / "none.csv"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
