"""The stored codebook's codes as a table (``kbgrasp export --codes``), and sibling counts.

One row per code: its index, task, the dims neuron [cm], the orientation neuron (the pose:
quaternion w, x, y, z and the yaw it stands for), omega^G (the 16 grasp numbers of
:data:`kbgrasp.psi.GRASP_FIELDS`) and how many candidates it summarises; ``dims_neuron``
and ``orientation_neuron`` number the parents, so layer-4 siblings share both.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from kbgrasp.knowledge.store import deterministic_npz
from kbgrasp.psi import GRASP_FIELDS, LAYOUT, TASK_CODES
from kbgrasp.som import Codebook
from kbgrasp.som.distance import sq_dist_to

CODE_COLUMNS: tuple[str, ...] = (
    "code", "task", "dims_neuron", "orientation_neuron", "length_cm", "width_cm", "thickness_cm",
    "pose_qw", "pose_qx", "pose_qy", "pose_qz", "pose_yaw_deg", *GRASP_FIELDS, "members",
)


def _task_name(bits: np.ndarray) -> str:
    for task, code in TASK_CODES.items():
        if np.array_equal(np.asarray(code, dtype=float), bits):
            return task.value
    return ",".join(f"{b:g}" for b in bits)


def code_table(codebook: Codebook) -> dict[str, np.ndarray]:
    """The codes as named arrays (see the module doc), in the codebook's code order."""
    o = LAYOUT.orientation
    paths = [(t, d, q, g) for t in codebook.roots for d in t.children for q in d.children for g in q.children]
    dims_index: dict[int, int] = {}
    orient_index: dict[int, int] = {}
    for _, d, q, _ in paths:
        dims_index.setdefault(id(d), len(dims_index))
        orient_index.setdefault(id(q), len(orient_index))
    codes = codebook.codes
    pose = codes[:, o]
    return {
        "code": np.arange(codebook.n_codes),
        "task": np.array([_task_name(codes[j, LAYOUT.task]) for j in range(codebook.n_codes)], dtype=str),
        "dims_neuron": np.array([dims_index[id(d)] for _, d, _, _ in paths], dtype=np.int64),
        "orientation_neuron": np.array([orient_index[id(q)] for _, _, q, _ in paths], dtype=np.int64),
        "dims_cm": codes[:, LAYOUT.dims],
        "pose_quat": pose,
        "pose_yaw_deg": np.degrees(2.0 * np.arctan2(pose[:, 3], pose[:, 0])) % 360.0,
        "grasp": codebook.grasps,
        "members": np.bincount(codebook.code_of_row[codebook.code_of_row >= 0], minlength=codebook.n_codes),
    }


def _exact(x: float) -> str:
    return "nan" if math.isnan(x) else repr(float(x))


def codes_csv(table: dict[str, np.ndarray]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CODE_COLUMNS)
    for j in range(table["code"].size):
        writer.writerow([str(table["code"][j]), table["task"][j], str(table["dims_neuron"][j]),
                         str(table["orientation_neuron"][j]), *map(_exact, table["dims_cm"][j]),
                         *map(_exact, table["pose_quat"][j]), _exact(table["pose_yaw_deg"][j]),
                         *map(_exact, table["grasp"][j]), str(table["members"][j])])
    return out.getvalue()


def codes_npz(table: dict[str, np.ndarray]) -> bytes:
    """An .npz whose bytes depend only on the codes (fixed member dates, no pickles)."""
    return deterministic_npz({**table, "grasp_fields": np.array(GRASP_FIELDS, dtype=str)})


def export_codes(codebook: Codebook, path: str | Path) -> int:
    """Write the codes to ``path`` (.csv or .npz by extension, whole or not at all)."""
    from kbgrasp.files import write_atomic
    from kbgrasp.knowledge.store import export_format

    path = Path(path)
    table = code_table(codebook)
    data = codes_npz(table) if export_format(path) == ".npz" else codes_csv(table).encode()
    write_atomic(path, data, "--out")
    return int(table["code"].size)


def sign_siblings(codebook: Codebook, delta_max: float | None = None) -> int:
    """Pairs of layer-4 siblings that are one grasp up to the hand quaternion's sign.

    A pair counts when the two codes' hand quaternions lie on opposite hemispheres
    (dot < 0) and their omega^G are within ``delta_max`` (layer 4's, by default) of each
    other once the sign is ignored: with a sign-invariant layer 4 they would be one neuron's
    worth of data, with the plain eq 1 they are ~2 apart.
    """
    spec = codebook.tree.layers[2]
    limit = spec.delta_max if delta_max is None else delta_max
    h = LAYOUT.hand_quat
    return sum(1 for a, b in _sibling_pairs(codebook) if a[h] @ b[h] < 0 and _sign_free_sq_dist(a, b) < limit ** 2)


def _sibling_pairs(codebook: Codebook):
    """Every pair of layer-4 siblings' omega^G (the codes under one orientation neuron)."""
    for t in codebook.roots:
        for d in t.children:
            for o in d.children:
                W = np.stack([g.weight for g in o.children])
                for i in range(len(W)):
                    for j in range(i + 1, len(W)):
                        yield W[i], W[j]


def _sign_free_sq_dist(a: np.ndarray, b: np.ndarray) -> float:
    """Layer 4's squared distance of two omega^G, the hand quaternion compared up to its sign."""
    h = LAYOUT.hand_quat
    return float(sq_dist_to(a[None, :], b, slice(h.start, h.stop))[0])


def close_siblings(codebook: Codebook, within: float | None = None) -> dict[str, int]:
    """Layer-4 sibling pairs whose omega^G lie within ``within`` (layer 4's delta_max by
    default, as :func:`sign_siblings`) of each other, the hand quaternion compared sign-invariantly: ``{"pairs", "same_hemisphere", "opposite_hemisphere",
    "sibling_pairs"}``. Near-duplicate neurons are what eq 4's neighbourhood makes of neurons
    that start close (Table II removes a neuron only when it fails a condition, never for
    being redundant); those of them whose hand quaternions sit near w = 0 can lie on opposite
    hemispheres (the w >= 0 rule decides each by the sign of a w of ~1e-4) and are then
    counted by :func:`sign_siblings` too (docs/paper-notes.md, "Sign-sibling pairs")."""
    h = LAYOUT.hand_quat
    within = codebook.tree.layers[2].delta_max if within is None else within
    out = {"pairs": 0, "same_hemisphere": 0, "opposite_hemisphere": 0, "sibling_pairs": 0}
    for a, b in _sibling_pairs(codebook):
        out["sibling_pairs"] += 1
        if _sign_free_sq_dist(a, b) < within ** 2:
            out["pairs"] += 1
            out["opposite_hemisphere" if a[h] @ b[h] < 0 else "same_hemisphere"] += 1
    return out


def same_up_to_sign(a: Codebook, b: Codebook, atol: float = 1e-9) -> bool:
    """Two codebooks with the same codes, the same member of every row and omega^G equal once
    each code's hand quaternion is put on one hemisphere (what a build that treats q and -q
    alike gives on rows whose hand quaternions were negated)."""
    if a.n_codes != b.n_codes or not np.array_equal(a.code_of_row, b.code_of_row):
        return False
    h = LAYOUT.hand_quat
    ga, gb = a.grasps.copy(), b.grasps.copy()
    gb[:, h] *= np.where(np.sum(ga[:, h] * gb[:, h], axis=1) < 0, -1.0, 1.0)[:, None]
    return bool(np.allclose(ga, gb, atol=atol) and np.allclose(a.codes[:, :LAYOUT.grasp.start],
                                                                b.codes[:, :LAYOUT.grasp.start], atol=atol))
