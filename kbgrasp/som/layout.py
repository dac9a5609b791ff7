"""Where the parts of a candidate row psi = (T, D, O, G) sit: :class:`PsiLayout`.

The network and the codebook cluster rows whose columns are, in this order, task bits T,
dimensions D, an orientation quaternion O (w, x, y, z) and grasp numbers G, with a hand
quaternion somewhere inside G. A :class:`PsiLayout` names those column blocks and, if the
caller wants to select by task name, the task bits of each name. The application builds
one (``kbgrasp.psi.LAYOUT``) and passes it in; this package knows no task or row width of
its own.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

import numpy as np


def _check_blocks(blocks: Mapping[str, slice]) -> int:
    """The T, D, O, G column slices must be contiguous, non-empty and in that order; returns the width."""
    stop = 0
    for name, s in blocks.items():
        if not isinstance(s, slice) or s.step not in (None, 1) or s.start != stop or s.stop <= s.start:
            raise ValueError(f"the {name} columns must be a non-empty slice starting at column {stop}")
        stop = s.stop
    return stop


@dataclass(frozen=True)
class PsiLayout:
    """The column blocks of psi and the task bits of each task name.

    Parameters
    ----------
    task, dims, orientation, grasp : slice
        Columns of T, D, O, G: contiguous, non-empty, in that order from column 0.
    hand_quat : slice
        The hand orientation (w, x, y, z) *inside* G (0 = G's first column).
    task_codes : mapping or pairs of (name, bits)
        The T bits of each task name, e.g. ``{"delivery": (0.0,), "tool-use": (1.0,)}``;
        stored as a tuple of (name, bits) pairs. Empty: tasks are given as bits only.
    """

    task: slice
    dims: slice
    orientation: slice
    grasp: slice
    hand_quat: slice
    task_codes: tuple[tuple[str, tuple[float, ...]], ...] = ()

    def __post_init__(self) -> None:
        _check_blocks({"T": self.task, "D": self.dims, "O": self.orientation, "G": self.grasp})
        n_grasp = self.grasp.stop - self.grasp.start
        h = self.hand_quat
        if (not isinstance(h, slice) or h.step not in (None, 1) or h.start is None or h.stop is None
                or not 0 <= h.start < h.stop <= n_grasp):
            raise ValueError(f"hand_quat must be a non-empty slice inside the {n_grasp} G columns, got {h!r}")
        pairs = self.task_codes.items() if isinstance(self.task_codes, Mapping) else self.task_codes
        codes = tuple((str(name), tuple(float(b) for b in bits)) for name, bits in pairs)
        for name, bits in codes:
            if len(bits) != self.n_task_bits or not all(b in (0.0, 1.0) for b in bits):
                raise ValueError(f"task {name!r}: needs {self.n_task_bits} bit(s) of 0 or 1, got {bits}")
        if len({name for name, _ in codes}) != len(codes):
            raise ValueError("task_codes names a task twice")
        object.__setattr__(self, "task_codes", codes)

    @property
    def width(self) -> int:
        """Columns of a psi row."""
        return self.grasp.stop

    @property
    def n_task_bits(self) -> int:
        return self.task.stop - self.task.start

    @property
    def hand_quat_columns(self) -> slice:
        """The hand quaternion's columns in the whole psi row."""
        return slice(self.grasp.start + self.hand_quat.start, self.grasp.start + self.hand_quat.stop)

    def task_bits(self, task: object) -> np.ndarray:
        """The T bits of a task name (a str, or an Enum whose value is the name).

        Raises:
            ValueError: the layout has no task of that name.
        """
        name = task.value if isinstance(task, Enum) else task
        for known, bits in self.task_codes:
            if known == name:
                return np.array(bits, dtype=float)
        if not self.task_codes:
            raise ValueError(f"task {name!r}: this layout names no tasks; give the task bits instead")
        raise ValueError(f"unknown task {name!r}; known: {', '.join(n for n, _ in self.task_codes)}")

    def matches(self, task: slice, dims: slice, orientation: slice, grasp: slice) -> bool:
        """Whether these T, D, O, G columns are this layout's."""
        return (task, dims, orientation, grasp) == (self.task, self.dims, self.orientation, self.grasp)


def canonical_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) (w, x, y, z) on the w >= 0 hemisphere.

    Ties at w = 0 are broken by the first non-zero of (x, y, z) being positive, so
    that every rotation has exactly one canonical form.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    flip = q[..., 0] < 0
    tie = np.isclose(q[..., 0], 0.0)
    if np.any(tie):
        rest = q[..., 1:]
        first = np.take_along_axis(rest, np.argmax(np.abs(rest) > 1e-12, axis=-1)[..., None], axis=-1)[..., 0]
        flip = np.where(tie, first < 0, flip)
    # + 0.0 turns -0.0 into 0.0, so equal rotations are equal bytes in an export.
    return np.where(flip[..., None], -q, q) + 0.0
