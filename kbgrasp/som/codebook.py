"""The codebook Omega^c (Section IV-C): selection (eq 13), update (Section V-B), storage.

A code is a leaf of the four-layer tree with its ancestors: (omega^T, omega^D, omega^O,
omega^G), laid out in the columns of psi, plus the member candidates it summarises.

Selection. Eq 13 picks the code nearest to (task, dims, quat) over (T, D, O), in the
units of psi (D in cm, O a unit quaternion). We restrict it to the codes under the task
neuron nearest to the requested task bits: a grasp learned for another task is never
returned, which plain eq 13 would do for a knife whose dims are more than 1 cm from every
code of its task. The O term is sign-invariant, min(|q - o|, |q + o|) (q ~ -q).

Storage. ``to_dict``/``from_dict`` give plain arrays plus JSON-able parameters (for the
knowledge base); ``to_bytes``/``from_bytes`` and ``save``/``load`` an .npz of the same,
bit-exact. Each carries ``SCHEMA``; any other schema is refused. The :class:`PsiLayout`
(the task bits of each task name) is not stored: the loader passes it in again.
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from kbgrasp.som import checks
from kbgrasp.som.distance import canonical_sign
from kbgrasp.som.layers import LayerSpec, Node, TreeSpec, build, refit
from kbgrasp.som.layout import PsiLayout

SCHEMA = "kbgrasp.codebook/1"
SELECT_CHUNK = 8192  # queries per block in select_batch
# Codes that share their task, dims and orientation neurons (siblings in layer 4) tie
# exactly in eq 13; the tie goes to the code whose members' orientations are nearest the
# query (docs/paper-notes.md). The weight is far below any real difference in eq 13.
TIE_WEIGHT = 1e-9


def _slice_to_list(s: slice) -> list[int]:
    return [int(s.start), int(s.stop)]


def spec_to_dict(tree: TreeSpec) -> dict:
    """TreeSpec as JSON-able values."""
    layers = []
    for layer in tree.layers:
        d = asdict(layer)
        d["columns"] = _slice_to_list(layer.columns)
        layers.append(d)
    return {"task": _slice_to_list(tree.task), "layers": layers,
            "log_base": tree.log_base, "max_steps": tree.max_steps, "update": tree.update}


def spec_from_dict(d: dict) -> TreeSpec:
    """Inverse of :func:`spec_to_dict`."""
    layers = tuple(LayerSpec(**{**layer, "columns": slice(*layer["columns"])}) for layer in d["layers"])
    return TreeSpec(slice(*d["task"]), layers, float(d["log_base"]), int(d["max_steps"]),  # type: ignore[arg-type]
                    str(d.get("update", "warm")))


def validate_rows(X: object, tree: TreeSpec, width: int, name: str = "X") -> np.ndarray:
    """Candidate rows checked for the network: width, finite, binary task bits, unit quaternions.

    The orientation is put on its canonical sign; a sign-invariant hand quaternion (layer 4)
    keeps its sign and is scaled to unit length (a zero one is refused).
    """
    A = checks.as_data(X, name, width=width).copy()
    bits = A[:, tree.task]
    if not np.all((bits == 0) | (bits == 1)):
        raise ValueError(f"{name}: task bits (columns {tree.task.start}..{tree.task.stop - 1}) must be 0 or 1")
    o = orientation_quat(tree)  # the orientation block, or the quaternion at its start
    norm = np.linalg.norm(A[:, o], axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-6):
        raise ValueError(f"{name}: orientation (columns {o.start}..{o.stop - 1}) must be unit quaternions")
    A[:, o] = canonical_sign(A[:, o] / norm[:, None])
    g = tree.layers[2]
    if g.quat is not None:
        h = slice(g.columns.start + g.quat[0], g.columns.start + g.quat[1])
        hn = np.linalg.norm(A[:, h], axis=1)
        if np.any(hn < 1e-9):
            raise ValueError(f"{name}: the hand quaternion (columns {h.start}..{h.stop - 1}) is zero")
        off = np.abs(hn - 1.0) > 1e-12  # normalised (execution normalises it too); unit rows stay bit-exact
        A[off, h] = A[off, h] / hn[off, None]
    return A


def orientation_quat(tree: TreeSpec) -> slice:
    """The columns of psi holding layer 3's unit quaternion: the whole orientation block, or
    (an orientation block with more after its quaternion, e.g. a position) its first columns."""
    spec = tree.layers[1]
    if spec.quat is None:
        return spec.columns
    return slice(spec.columns.start + spec.quat[0], spec.columns.start + spec.quat[1])


def _check_layout(layout: PsiLayout, tree: TreeSpec, width: int) -> None:
    """The layout must name the tree's T, D, O, G columns and the rows' width."""
    if not isinstance(layout, PsiLayout):
        raise TypeError(f"layout must be a PsiLayout, got {type(layout).__name__}")
    d, o, g = (layer.columns for layer in tree.layers)
    if not layout.matches(tree.task, d, o, g) or layout.width != width:
        raise ValueError(f"the layout's columns (T {layout.task}, D {layout.dims}, O {layout.orientation}, "
                         f"G {layout.grasp}) are not the codebook's (T {tree.task}, D {d}, O {o}, G {g}; "
                         f"{width} columns)")


class Codebook:
    """Omega^c: the codes of a fitted :class:`~kbgrasp.som.network.LayeredNetwork`.

    Attributes
    ----------
    X : (N, width) every member candidate, in the order they were learned.
    codes : (J^c, width) each code's connected neurons in psi's columns.
    grasps : (J^c, |G|) omega^G of each code, what is executed.
    code_of_row : (N,) the code each candidate belongs to.
    layout : the :class:`PsiLayout` it was given (None: tasks are selected by their bits only).
    """

    def __init__(self, X: np.ndarray, roots: list[Node], tree: TreeSpec, layout: PsiLayout | None = None) -> None:
        if layout is not None:
            _check_layout(layout, tree, X.shape[1])
        self.X = X
        self.roots = roots
        self.tree = tree
        self.layout = layout
        self._flatten()

    # -- structure -------------------------------------------------------------------
    @property
    def width(self) -> int:
        return self.X.shape[1]

    @property
    def n_codes(self) -> int:
        return self.codes.shape[0]

    def _paths(self) -> list[tuple[Node, ...]]:
        return [(t, d, o, g) for t in self.roots for d in t.children for o in d.children for g in o.children]

    def _flatten(self) -> None:
        t_cols, (d_spec, o_spec, g_spec) = self.tree.task, self.tree.layers
        paths = self._paths()
        codes = np.zeros((len(paths), self.width))
        code_of_row = np.full(self.X.shape[0], -1, dtype=np.intp)
        task_of_code = np.empty(len(paths), dtype=np.intp)
        for j, (t, d, o, g) in enumerate(paths):
            codes[j, t_cols], codes[j, d_spec.columns] = t.weight, d.weight
            codes[j, o_spec.columns], codes[j, g_spec.columns] = o.weight, g.weight
            code_of_row[g.rows] = j
            task_of_code[j] = next(k for k, r in enumerate(self.roots) if r is t)
        self.codes, self.code_of_row = codes, code_of_row
        self.grasps = codes[:, g_spec.columns]
        self._task_values = np.stack([r.weight for r in self.roots])
        self._by_task = [np.flatnonzero(task_of_code == k) for k in range(len(self.roots))]
        self._dims = [codes[idx][:, d_spec.columns] for idx in self._by_task]
        self._quats = [codes[idx][:, o_spec.columns] for idx in self._by_task]
        # an orientation block with more than its quaternion: the quaternion's columns within
        # it (eq 13's chord) and the rest's (plain squared distance); None: all quaternion
        oq = orientation_quat(self.tree)
        self._o_extra = None if oq == o_spec.columns else (
            slice(oq.start - o_spec.columns.start, oq.stop - o_spec.columns.start),
            np.r_[0:oq.start - o_spec.columns.start, oq.stop - o_spec.columns.start:o_spec.columns.stop - o_spec.columns.start])
        centroids = self._member_orientations(codes[:, oq])
        self._member_quats = [centroids[idx] for idx in self._by_task]

    def _member_orientations(self, code_quats: np.ndarray) -> np.ndarray:
        """(J^c, 4) each code's members' mean orientation quaternion (signs aligned, unit length)."""
        o_cols = orientation_quat(self.tree)
        out = code_quats.copy()
        for j in range(out.shape[0]):
            Q = self.X[self.code_of_row == j][:, o_cols]
            if len(Q):
                mean = (Q * np.sign(Q @ Q[0] + 1e-300)[:, None]).sum(axis=0)
                out[j] = mean / np.linalg.norm(mean)
        return out

    def members(self, code: int) -> np.ndarray:
        """Indices (into X) of the candidates summarised by ``code``."""
        return np.flatnonzero(self.code_of_row == code)

    # -- selection (eq 13) -------------------------------------------------------------
    def _task_bits(self, task: object) -> np.ndarray:
        if isinstance(task, str):  # a task name (a str Enum is one too)
            if self.layout is None:
                raise ValueError("a task name needs a PsiLayout with task codes; give the task bits instead")
            return self.layout.task_bits(task)
        bits = np.asarray(task, dtype=float).reshape(-1)
        if bits.size != self.tree.task.stop - self.tree.task.start:
            raise ValueError(f"task must have {self.tree.task.stop - self.tree.task.start} bit(s), got {bits.size}")
        return bits

    def select(self, task: object, dims: object, quat: object) -> int:
        """beta* of eq 13: index of the code for ``task`` nearest to (dims [cm], quat (w,x,y,z))."""
        k, cost = self._query_costs(task, dims, quat)
        return int(self._by_task[k][np.argmin(cost)])

    def _query_costs(self, task: object, dims: object, quat: object) -> tuple[int, np.ndarray]:
        """A query checked (shapes, finite, quat non-zero) and its eq-13 costs (:meth:`_costs`)."""
        t = self._task_bits(task)
        d = np.asarray(dims, dtype=float)
        q = np.asarray(quat, dtype=float)
        if d.shape != (self._dims[0].shape[1],) or q.shape != (self._quats[0].shape[1],):
            raise ValueError(f"dims must have {self._dims[0].shape[1]} and quat {self._quats[0].shape[1]} numbers")
        if self._o_extra is not None:  # the quaternion part normalised, the rest as given
            qq = q[self._o_extra[0]]
            qn = np.sqrt(qq @ qq)
            if not (np.isfinite(qn) and qn > 0 and np.isfinite(q).all() and np.isfinite(d).all()
                    and np.isfinite(t).all()):
                raise ValueError("task, dims and quat must be finite, quat non-zero")
            q = q.copy()
            q[self._o_extra[0]] = qq / qn
            return self._costs(t, d, q)
        qn = np.sqrt(q @ q)
        if not (np.isfinite(qn) and qn > 0 and np.isfinite(d).all() and np.isfinite(t).all()):
            raise ValueError("task, dims and quat must be finite, quat non-zero")
        return self._costs(t, d, q / qn)

    def _costs(self, t: np.ndarray, d: np.ndarray, q: np.ndarray) -> tuple[int, np.ndarray]:
        """The task neuron nearest to ``t`` and eq 13 (plus the tie term) for each of its codes."""
        k = int(np.argmin(np.sum((self._task_values - t) ** 2, axis=1)))
        diff = self._dims[k] - d
        if self._o_extra is not None:  # the chord on the quaternion part, plus the rest's squared distance
            oq, rest = self._o_extra
            extra = self._quats[k][:, rest] - q[rest]
            cost = (np.einsum("ij,ij->i", diff, diff) + 2.0 - 2.0 * np.abs(self._quats[k][:, oq] @ q[oq])
                    + np.einsum("ij,ij->i", extra, extra))
            cost -= TIE_WEIGHT * np.abs(self._member_quats[k] @ q[oq])
            return k, cost
        cost = np.einsum("ij,ij->i", diff, diff) + 2.0 - 2.0 * np.abs(self._quats[k] @ q)
        cost -= TIE_WEIGHT * np.abs(self._member_quats[k] @ q)
        return k, cost

    def rank(self, task: object, dims: object, quat: object) -> np.ndarray:
        """Every code of the task nearest to ``task``, best first by eq 13 (``rank(...)[0]`` is
        :meth:`select`'s code): the order exploration tries them in after a failure."""
        k, cost = self._query_costs(task, dims, quat)
        return self._by_task[k][np.argsort(cost, kind="stable")]

    def select_batch(self, tasks: object, dims: object, quats: object) -> np.ndarray:
        """:meth:`select` for many queries: tasks (M, |T|) bits, dims (M, |D|), quats (M, |O|)."""
        n_t = self.tree.task.stop - self.tree.task.start
        T = checks.as_data(np.asarray(tasks, dtype=float).reshape(-1, n_t), "tasks")
        D = checks.as_data(dims, "dims", width=self._dims[0].shape[1])
        Q = checks.as_data(quats, "quats", width=self._quats[0].shape[1])
        if not (T.shape[0] == D.shape[0] == Q.shape[0]):
            raise ValueError(f"tasks, dims and quats differ in rows: {T.shape[0]}, {D.shape[0]}, {Q.shape[0]}")
        if self._o_extra is not None:  # an orientation block with a position: one query at a time
            return np.array([self.select(t, d, q) for t, d, q in zip(T, D, Q)], dtype=np.intp)
        qn = np.linalg.norm(Q, axis=1, keepdims=True)
        if np.any(qn == 0):
            raise ValueError("quats holds a zero quaternion")
        Q = Q / qn
        task_idx = np.argmin(((T[:, None, :] - self._task_values[None]) ** 2).sum(axis=2), axis=1)
        out = np.empty(T.shape[0], dtype=np.intp)
        for k, idx in enumerate(self._by_task):  # a loop over task neurons, not queries
            rows = np.flatnonzero(task_idx == k)
            Dk2, Ok2 = -2.0 * self._dims[k].T, 2.0 * self._quats[k].T
            Mk = TIE_WEIGHT * self._member_quats[k].T
            norms = np.einsum("ij,ij->i", self._dims[k], self._dims[k])
            for start in range(0, rows.size, SELECT_CHUNK):  # chunks stay in cache
                r = rows[start:start + SELECT_CHUNK]
                cost = D[r] @ Dk2
                cost += norms
                cost -= np.abs(Q[r] @ Ok2)
                # The tie term in a second stage: the expansion's round-off (~1e-13 at dims
                # of 30 cm) would swamp a 1e-9-weighted term added to it, while siblings'
                # eq-13 costs are bit-equal here, so ties are found exactly.
                low = cost.min(axis=1, keepdims=True)
                tie = np.where(cost <= low + TIE_WEIGHT * 1e-3, np.abs(Q[r] @ Mk), -np.inf)
                out[r] = idx[np.argmax(tie, axis=1)]
        return out

    # -- update (Section V-B) ---------------------------------------------------------------
    def update(self, candidate: object) -> int:
        """Learn one executed candidate (a psi row) and re-run the dynamics on its branch only.

        The candidate joins the task group of its task bits (a new task starts a new branch);
        inside it, each layer's dynamics are re-run warm-started from the current neurons,
        and every sub-branch whose members did not change is kept as it was. Returns the
        index of the code that now holds the candidate.
        """
        row = validate_rows(np.asarray(candidate, dtype=float).reshape(1, -1), self.tree, self.width, "candidate")
        self.X = np.vstack([self.X, row])
        n = self.X.shape[0] - 1
        bits = row[0, self.tree.task]
        for k, root in enumerate(self.roots):
            if np.array_equal(root.weight, bits):
                rows = np.append(root.rows, n)
                self.roots[k] = Node(root.weight, rows, refit(self.X, rows, root.children, 1, self.tree))
                break
        else:
            rows = np.array([n])
            self.roots.append(Node(bits.copy(), rows, build(self.X, rows, 1, self.tree)))
            self.roots.sort(key=lambda r: tuple(r.weight))
        self._flatten()
        return int(self.code_of_row[n])

    # -- storage --------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Arrays (numpy) and JSON-able parameters; :meth:`from_dict` restores it exactly."""
        out: dict = {"schema": SCHEMA, "spec": spec_to_dict(self.tree), "X": self.X}
        layer_nodes: list[list[Node]] = [self.roots]
        for depth in range(1, 4):
            layer_nodes.append([c for n in layer_nodes[-1] for c in n.children])
        for depth, nodes in enumerate(layer_nodes):
            out[f"weights{depth + 1}"] = np.stack([n.weight for n in nodes])
            out[f"n_children{depth + 1}"] = np.array([len(n.children) for n in nodes], dtype=np.int64)
        leaf = np.full(self.X.shape[0], -1, dtype=np.int64)
        for k, node in enumerate(layer_nodes[3]):
            leaf[node.rows] = k
        out["leaf_of_row"] = leaf
        return out

    @classmethod
    def from_dict(cls, d: dict, layout: PsiLayout | None = None) -> "Codebook":
        """Rebuild a codebook from :meth:`to_dict` output; refuses another schema.

        ``layout`` is the one it was built with (it is not stored); its columns must be the
        stored ones.
        """
        schema = d.get("schema")
        if schema != SCHEMA:
            raise ValueError(f"codebook schema {schema!r} is not supported (expected {SCHEMA!r})")
        try:
            tree = spec_from_dict(d["spec"])
            X = np.asarray(d["X"], dtype=float)
            leaf = np.asarray(d["leaf_of_row"], dtype=np.intp)
            nodes: list[Node] = []
            for depth in range(4, 0, -1):
                W = np.asarray(d[f"weights{depth}"], dtype=float)
                counts = np.asarray(d[f"n_children{depth}"], dtype=np.intp)
                if depth == 4:
                    order = np.argsort(leaf, kind="stable")
                    bounds = np.searchsorted(leaf[order], np.arange(W.shape[0] + 1))
                    layer = [Node(W[k], order[bounds[k]:bounds[k + 1]]) for k in range(W.shape[0])]
                else:
                    ends = np.cumsum(counts)
                    starts = ends - counts
                    layer = [Node(W[k], np.sort(np.concatenate([c.rows for c in nodes[starts[k]:ends[k]]])),
                                  nodes[starts[k]:ends[k]]) for k in range(W.shape[0])]
                nodes = layer
        except (KeyError, TypeError, IndexError) as exc:
            raise ValueError(f"codebook data is incomplete or malformed: {exc}") from None
        return cls(X, nodes, tree, layout)

    def to_bytes(self) -> bytes:
        """The codebook as .npz bytes (no pickles), e.g. for a database BLOB."""
        d = self.to_dict()
        buf = io.BytesIO()
        arrays = {k: v for k, v in d.items() if isinstance(v, np.ndarray)}
        meta = json.dumps({"schema": d["schema"], "spec": d["spec"]})
        np.savez(buf, meta=np.array(meta), **arrays)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, layout: PsiLayout | None = None) -> "Codebook":
        """Inverse of :meth:`to_bytes`; ``layout`` as in :meth:`from_dict`."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
            meta = json.loads(str(d.pop("meta")))
        except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
            raise ValueError(f"not a codebook file: {exc}") from None
        return cls.from_dict({**d, **meta}, layout)

    def save(self, path: str | Path) -> None:
        """Write the codebook to ``path`` (.npz)."""
        Path(path).write_bytes(self.to_bytes())

    @classmethod
    def load(cls, path: str | Path, layout: PsiLayout | None = None) -> "Codebook":
        """Read a codebook written by :meth:`save`; ``layout`` as in :meth:`from_dict`."""
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"codebook file {str(p)!r} does not exist")
        return cls.from_bytes(p.read_bytes(), layout)
