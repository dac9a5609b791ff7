"""The grasp knowledge base: an SQLite file holding slots, attempts, candidates and codebooks.

One file (stdlib :mod:`sqlite3`, WAL journal) stores everything ``kbgrasp collect``
finds and what later stages learn from it (docs/collection.md, "Knowledge base"):

* ``kb_meta``: ``application`` (always ``kbgrasp``), ``schema_version``, the collection
  ``seed`` once a collection has written to the file, and when and by which kbgrasp the
  file was created;
* ``slots``: one row per *finished* (knife, yaw, task) slot: a candidate was found, or
  the attempt cap ran out. Knife dims, yaw, task, seed, the cap, the attempts used,
  the kbgrasp / MuJoCo / Python versions and the time it was written;
* ``attempts``: every executed attempt of a finished slot: the commanded G (16 numbers),
  the measured G, success, failed stage and reason, per-stage metrics and MuJoCo warnings
  (JSON), sim / wall / mj_step time, and the machine that ran it (JSON,
  :func:`kbgrasp.machine.machine_info`: CPU model and SIMD flags, MuJoCo version, node);
* ``candidates``: the psi = (T, D, O, G) of each successful slot in 24 REAL columns (the
  names of :data:`PSI_COLUMNS`), the successful attempt's index and its per-stage metrics
  (JSON), and the position block (:data:`POSITION_COLUMNS`: the knife's bbox centre in the
  base frame [m], kept apart from psi); the view ``candidate_rows`` joins them with their
  slot's metadata;
* ``codebooks``: named codebook blobs (:meth:`kbgrasp.som.codebook.Codebook.to_bytes`)
  with their schema, parameters (JSON) and creation time; the latest of a name wins.

A slot is written in one transaction (its slot row, attempts and candidate together),
so a crash or a kill loses only slots that were still running; a transaction whose
COMMIT fails (a full disk) is rolled back. Every file is validated on open without
trusting what ``kb_meta`` claims (:mod:`kbgrasp.knowledge.dbfile`: header, every table
and column, the schema version, ``PRAGMA quick_check``), and a file that fails is refused
with :class:`~kbgrasp.knowledge.dbfile.KnowledgeBaseError` before anything is written to
it. :func:`inspect` is ``kbgrasp kb check``: the same checks and more, reported, not raised.

Exports (:func:`export`) list candidates in a canonical order (knife dims, yaw, task),
never insertion order, and write floats exactly, so the same collection gives the same
bytes whatever the worker count or resume history.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import math
import os
import platform
import sqlite3
import time
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Self, TypeVar

import numpy as np

from kbgrasp import __version__
from kbgrasp.errors import UserError, os_cause, shown
from kbgrasp.files import check_output, write_atomic
from kbgrasp.knowledge import dbfile
from kbgrasp.knowledge.dbfile import APPLICATION, SCHEMA_VERSION, KnowledgeBaseError
from kbgrasp.psi import GRASP_FIELDS, PSI_WIDTH, TASK_BITS, layout_of

T = TypeVar("T")

# Column names of psi, in the paper's order (T, D, O, G); the CSV header and the KB use them.
PSI_COLUMNS: tuple[str, ...] = (
    tuple(f"t{i}" for i in range(TASK_BITS))
    + ("d_length_cm", "d_width_cm", "d_thickness_cm")
    + ("o_qw", "o_qx", "o_qy", "o_qz")
    + tuple(f"g_{name}" for name in GRASP_FIELDS)
)
assert len(PSI_COLUMNS) == PSI_WIDTH
# The position block of a candidate (schema 2): the knife's bbox centre in the base frame [m].
# Not part of psi: the paper's psi^O is the orientation only (Section II assumes the position known).
POSITION_COLUMNS = ("p_x_m", "p_y_m", "p_z_m")
# What schema 2 added to the slots, with the value a schema-1 (paper-world) slot has.
PLACEMENT_COLUMNS = (("world", "TEXT", "'paper'"), ("x_m", "REAL", "0.7"), ("y_m", "REAL", "0.0"),
                     ("family", "TEXT", "'paper'"), ("shape_seed", "INTEGER", "0"))
# Per-row columns of an export besides psi.
META_COLUMNS = ("task", "knife_length_cm", "knife_width_cm", "knife_thickness_cm", "yaw_deg", "attempts")
# The canonical row order of every listing and export.
CANONICAL_ORDER = "s.length_cm, s.width_cm, s.thickness_cm, s.yaw_deg, s.x_m, s.y_m, s.task"
# A fixed timestamp for the .npz members, so an export's bytes do not depend on the clock.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def schema_sql(version: int = SCHEMA_VERSION) -> str:
    """The tables, view and index of a knowledge base of schema ``version`` (1 or 2).

    Schema 2 appends the placement columns to ``slots``, the machine record to ``attempts``
    and the position block to ``candidates`` (at the ends, so ``kbgrasp kb migrate`` can add them with ALTER TABLE).
    """
    placement = "".join(f",\n    {name} {kind} NOT NULL" for name, kind, _ in PLACEMENT_COLUMNS) if version >= 2 else ""
    machine = ",\n    machine TEXT NOT NULL" if version >= 2 else ""
    position = "".join(f",\n    {name} REAL NOT NULL" for name in POSITION_COLUMNS) if version >= 2 else ""
    return f"""
CREATE TABLE kb_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE slots (
    slot_key TEXT PRIMARY KEY,
    length_cm REAL NOT NULL, width_cm REAL NOT NULL, thickness_cm REAL NOT NULL,
    yaw_deg REAL NOT NULL,
    task TEXT NOT NULL,
    seed INTEGER NOT NULL,
    max_attempts INTEGER NOT NULL,
    attempts INTEGER NOT NULL,
    success INTEGER NOT NULL,
    kbgrasp_version TEXT NOT NULL, mujoco_version TEXT NOT NULL, python_version TEXT NOT NULL,
    created TEXT NOT NULL{placement}
);
CREATE TABLE attempts (
    slot_key TEXT NOT NULL REFERENCES slots(slot_key) ON DELETE CASCADE,
    attempt INTEGER NOT NULL,
    grasp TEXT NOT NULL,
    measured_grasp TEXT,
    success INTEGER NOT NULL,
    stage TEXT NOT NULL,
    reason TEXT NOT NULL,
    metrics TEXT NOT NULL,
    warnings TEXT NOT NULL,
    sim_time REAL NOT NULL, wall_time REAL NOT NULL, step_time REAL NOT NULL{machine},
    PRIMARY KEY (slot_key, attempt)
);
CREATE TABLE candidates (
    slot_key TEXT PRIMARY KEY REFERENCES slots(slot_key) ON DELETE CASCADE,
    attempt INTEGER NOT NULL,
    {", ".join(f"{c} REAL NOT NULL" for c in PSI_COLUMNS)},
    metrics TEXT NOT NULL{position}
);
{candidate_rows_sql(version)}
CREATE TABLE codebooks (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    schema TEXT NOT NULL,
    data BLOB NOT NULL,
    parameters TEXT NOT NULL,
    created TEXT NOT NULL
);
CREATE INDEX codebooks_by_name ON codebooks (name, id);
"""


def candidate_rows_sql(version: int = SCHEMA_VERSION) -> str:
    view_slot = "".join(f"s.{name}, " for name, _, _ in PLACEMENT_COLUMNS) if version >= 2 else ""
    view_position = "".join(f", c.{name}" for name in POSITION_COLUMNS) if version >= 2 else ""
    return f"""CREATE VIEW candidate_rows AS
    SELECT s.slot_key, s.length_cm, s.width_cm, s.thickness_cm, s.yaw_deg, s.task, s.seed,
           s.attempts, s.max_attempts, s.kbgrasp_version, s.mujoco_version, s.python_version,
           s.created, {view_slot}c.attempt AS success_attempt, {", ".join(f"c.{c}" for c in PSI_COLUMNS)},
           c.metrics{view_position}
    FROM candidates c JOIN slots s USING (slot_key);"""


SCHEMA_SQL = schema_sql(SCHEMA_VERSION)


def _json(value: Any) -> str:
    """JSON with exact floats (repr), numpy scalars and arrays as plain numbers."""

    def default(obj: Any) -> Any:
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
        raise TypeError(f"cannot store {type(obj).__name__} as JSON")

    return json.dumps(value, default=default, sort_keys=True, allow_nan=True)


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def versions() -> dict[str, str]:
    """The versions a slot row records (MuJoCo's from its installed distribution: no simulator import)."""
    return {"kbgrasp_version": __version__, "mujoco_version": metadata.version("mujoco"),
            "python_version": platform.python_version()}


@dataclass(frozen=True)
class SlotStatus:
    """What the knowledge base knows of a finished slot."""

    success: bool
    attempts: int
    max_attempts: int
    seed: int


def knife_position(placement: Any) -> np.ndarray:
    """[m] the bbox centre of ``placement``'s knife in the base frame (the position block)."""
    from kbgrasp.sim.scene import place_knife

    return np.array(place_knife(placement).pos, dtype=float)


@dataclass
class CandidateTable:
    """Candidates in the canonical order: psi (N, 24) and per-row metadata."""

    psi: np.ndarray  # (N, PSI_WIDTH)
    task: np.ndarray  # (N,) str
    knife: np.ndarray  # (N, 3) [cm]
    yaw_deg: np.ndarray  # (N,)
    attempts: np.ndarray  # (N,) int64
    slot_key: np.ndarray  # (N,) str
    # The position block (schema 2): the knife's bbox centre in the base frame [m], kept
    # apart from psi; the world and the yaw axis's (x, y) [m] of each row's slot.
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (N, 3)
    world: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype="<U8"))  # (N,)
    axis_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (N, 2)

    def __len__(self) -> int:
        return self.psi.shape[0]


def check_database_path(path: Path, must_exist: bool) -> None:
    """Refuse a database path that cannot work, before anything is created.

    Raises:
        UserError: the directory is missing, not a directory or cannot take a new file
            (probed for real: a read-only mount or a full disk is refused here); the
            path is a directory or not a regular file; or (``must_exist``) there is no file.
    """
    path = Path(path)
    try:
        exists = os.path.lexists(path) and os.path.exists(path)
        is_dir = path.is_dir()
    except OSError as exc:
        raise KnowledgeBaseError(f"database {shown(path)}: {os_cause(exc)}", "path") from None
    if is_dir:
        raise KnowledgeBaseError(f"database {shown(path)} is a directory, not a file", "path")
    if os.path.lexists(path) and not exists:
        raise KnowledgeBaseError(f"database {shown(path)} is a symbolic link to a file that does not exist", "path")
    if must_exist and not exists:
        raise KnowledgeBaseError(f"no knowledge base at {shown(path)}", "path")
    if exists and not dbfile.is_regular_file(path):
        raise KnowledgeBaseError(f"database {shown(path)} is not a regular file", "path")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise KnowledgeBaseError(f"database directory {shown(parent)} does not exist", "path")
    if not parent.is_dir():
        raise KnowledgeBaseError(f"database directory {shown(parent)} is not a directory", "path")
    if not exists:
        try:
            check_output(path, "database")
        except UserError as exc:
            cause = "disk-full" if "disk full" in str(exc) else "read-only" if "read-only" in str(exc) else "path"
            raise KnowledgeBaseError(str(exc), cause) from None


def _sql(doing: str):
    """Method decorator: SQLite errors become :class:`KnowledgeBaseError` naming the file."""

    def wrap(method):
        @functools.wraps(method)
        def guarded(self, *args, **kwargs):
            try:
                return method(self, *args, **kwargs)
            except sqlite3.Error as exc:
                raise dbfile.classify(exc, self.path, doing) from None

        return guarded

    return wrap


class KnowledgeBase:
    """An open knowledge base; use :meth:`open` (or ``with KnowledgeBase.open(...) as kb``)."""

    def __init__(self, conn: sqlite3.Connection, path: Path, readonly: bool) -> None:
        self._conn = conn
        self.path = path
        self.readonly = readonly

    # -- opening --------------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path, create: bool = False, readonly: bool = False) -> KnowledgeBase:
        """Open ``path``; with ``create`` a missing file becomes an empty knowledge base.

        An existing file is validated through a read-only connection first (header, the
        whole schema, ``kb_meta``, ``PRAGMA quick_check``); a file that fails is left as
        it was. A read-write open then takes and releases the write lock, so a locked,
        read-only or full file is refused now, before any work.

        Raises:
            KnowledgeBaseError: the path cannot hold a database, or the file is not ours,
                of another schema version, damaged, locked, read-only or on a full disk.
        """
        path = Path(path)
        check_database_path(path, must_exist=not create or readonly)
        if not os.path.exists(path):
            dbfile.create(path, SCHEMA_SQL, _initial_meta())
        validate(path)
        conn = dbfile.connect(path, readonly=readonly)
        try:
            if not readonly:
                dbfile.probe_writable(conn, path)
                _pragmas(conn, path)
        except BaseException:
            conn.close()
            raise
        return cls(conn, path, readonly)

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None  # type: ignore[assignment]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- metadata ---------------------------------------------------------------------------------
    @_sql("reading kb_meta")
    def meta(self) -> dict[str, str]:
        return dict(self._conn.execute("SELECT key, value FROM kb_meta").fetchall())

    @property
    def seed(self) -> int | None:
        """The seed of the collection in this file (None before the first slot)."""
        return _seed_of(self.meta(), self.path)

    @_sql("binding the seed")
    def bind_seed(self, seed: int) -> None:
        """Tie the file to ``seed``; a collection with another seed is refused.

        Resuming with another seed would mix candidates of two samplers (and give an
        export that depends on the resume history). Read and written in one transaction,
        so two collections starting on one new file at once agree on a single seed.

        Raises:
            UserError: the seed is not in [0, 2^63), or the file holds a collection made
                with another seed.
        """
        seed = check_seed(seed)
        with self._transaction() as c:
            current = _seed_of(dict(c.execute("SELECT key, value FROM kb_meta").fetchall()), self.path)
            if current is None:
                c.execute("INSERT INTO kb_meta (key, value) VALUES ('seed', ?)", (str(seed),))
        if current is not None and current != seed:
            raise UserError(f"{shown(self.path)} holds a collection made with --seed {current}, not {seed}; "
                            "use that seed to resume, or another --db")

    @_sql("recording the perception mode")
    def note_perception(self, mode: str) -> None:
        """Record in ``kb_meta`` which perception collected into the file: ``perception`` is
        absent for the oracle alone (every file before issue 13 and every oracle collection, so
        an oracle collection writes nothing new), ``camera``, or ``oracle+camera`` once both
        collected into it. Each camera attempt also says so in its own ``metrics``
        (``metrics["perception"]["mode"]``); no column changes (docs/perception.md)."""
        with self._transaction() as c:
            meta = dict(c.execute("SELECT key, value FROM kb_meta").fetchall())
            current = meta.get("perception")
            if mode == "oracle" and current is None:
                return
            modes = set((current or "oracle").split("+")) | {mode}
            if current is None and mode == "camera" and self.count("slots") == 0:
                modes = {"camera"}
            value = "+".join(m for m in ("oracle", "camera") if m in modes)
            c.execute("INSERT OR REPLACE INTO kb_meta (key, value) VALUES ('perception', ?)", (value,))

    def perception_mode(self) -> str:
        """Which perception collected the file (:meth:`note_perception`): oracle, camera or oracle+camera."""
        return self.meta().get("perception", "oracle")

    # -- slots --------------------------------------------------------------------------------------
    @_sql("reading the slots")
    def finished_slots(self) -> dict[str, SlotStatus]:
        rows = self._conn.execute("SELECT slot_key, success, attempts, max_attempts, seed FROM slots")
        return {key: SlotStatus(bool(s), int(a), int(m), int(seed)) for key, s, a, m, seed in rows}

    @_sql("storing a slot")
    def record_slot(self, outcome: Any, max_attempts: int) -> None:
        """Write a finished :class:`kbgrasp.knowledge.collection.SlotOutcome` in one transaction.

        A slot already present (a retry with a higher attempt cap) is replaced whole.
        """
        slot = outcome.slot
        length, width, thickness = slot.knife.as_cm
        key = slot.key
        v = versions()
        with self._transaction():
            c = self._conn
            c.execute("DELETE FROM candidates WHERE slot_key = ?", (key,))
            c.execute("DELETE FROM attempts WHERE slot_key = ?", (key,))
            c.execute("DELETE FROM slots WHERE slot_key = ?", (key,))
            placement = slot.placement
            c.execute(
                "INSERT INTO slots (slot_key, length_cm, width_cm, thickness_cm, yaw_deg, task, seed, "
                "max_attempts, attempts, success, kbgrasp_version, mujoco_version, python_version, created, "
                f"{', '.join(name for name, _, _ in PLACEMENT_COLUMNS)}) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (key, float(length), float(width), float(thickness), float(slot.yaw_deg), slot.task.value,
                 int(outcome.seed), int(max_attempts), len(outcome.attempts), int(outcome.success),
                 v["kbgrasp_version"], v["mujoco_version"], v["python_version"], _now(),
                 str(placement.world), float(placement.x), float(placement.y), str(placement.family),
                 int(placement.shape_seed)))
            for attempt in outcome.attempts:
                r = attempt.result
                measured = None if r.measured_grasp is None else _json(np.asarray(r.measured_grasp, float))
                c.execute(
                    "INSERT INTO attempts (slot_key, attempt, grasp, measured_grasp, success, stage, reason, "
                    "metrics, warnings, sim_time, wall_time, step_time, machine) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (key, int(attempt.index), _json(np.asarray(attempt.grasp, float)), measured, int(r.success),
                     r.stage, r.reason, _json(r.metrics), _json(r.warnings), float(r.sim_time),
                     float(r.wall_time), float(r.step_time), _json(getattr(outcome, "machine", None) or {})))
            if outcome.psi is not None:
                psi = np.asarray(outcome.psi, dtype=float)
                if psi.shape != (PSI_WIDTH,):
                    raise ValueError(f"psi must have {PSI_WIDTH} numbers, got shape {psi.shape}")
                winner = outcome.attempts[-1]
                position = getattr(outcome, "position", None)
                position = knife_position(placement) if position is None else np.asarray(position, float)
                c.execute(
                    f"INSERT INTO candidates (slot_key, attempt, {', '.join(PSI_COLUMNS)}, metrics, "
                    f"{', '.join(POSITION_COLUMNS)}) "
                    f"VALUES (?, ?, {', '.join('?' * PSI_WIDTH)}, ?, ?, ?, ?)",
                    (key, int(winner.index), *map(float, psi), _json(winner.result.metrics), *map(float, position)))

    @_sql("reading the attempts")
    def attempt_rows(self, keys: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """Every attempt (of the slots ``keys``, default all) as a dict, JSON fields decoded."""
        sql = ("SELECT slot_key, attempt, grasp, measured_grasp, success, stage, reason, metrics, warnings, "
               "sim_time, wall_time, step_time, machine FROM attempts ORDER BY slot_key, attempt")
        wanted = None if keys is None else set(keys)
        out = []
        for row in self._conn.execute(sql):
            if wanted is not None and row[0] not in wanted:
                continue
            try:
                out.append({
                    "slot_key": row[0], "attempt": row[1], "grasp": json.loads(row[2]),
                    "measured_grasp": None if row[3] is None else json.loads(row[3]), "success": bool(row[4]),
                    "stage": row[5], "reason": row[6], "metrics": json.loads(row[7]),
                    "warnings": json.loads(row[8]), "sim_time": row[9], "wall_time": row[10], "step_time": row[11],
                    "machine": json.loads(row[12])})
            except (TypeError, ValueError) as exc:
                raise dbfile.damaged(self.path, f"attempt {row[1]} of slot {row[0]!r} does not decode: {exc}") from None
        return out

    @_sql("reading the candidates")
    def candidates(self) -> CandidateTable:
        """All candidates, in the canonical order (knife dims, yaw, task)."""
        rows = self._conn.execute(
            f"SELECT s.slot_key, s.task, s.length_cm, s.width_cm, s.thickness_cm, s.yaw_deg, s.attempts, "
            f"{', '.join(f'c.{col}' for col in PSI_COLUMNS)}, {', '.join(f'c.{col}' for col in POSITION_COLUMNS)}, "
            f"s.world, s.x_m, s.y_m "
            f"FROM candidates c JOIN slots s USING (slot_key) ORDER BY {CANONICAL_ORDER}").fetchall()
        n = len(rows)
        end = 7 + PSI_WIDTH
        try:
            return CandidateTable(
                psi=np.array([r[7:end] for r in rows], dtype=np.float64).reshape(n, PSI_WIDTH),
                position=np.array([r[end:end + 3] for r in rows], dtype=np.float64).reshape(n, 3),
                world=np.array([r[end + 3] for r in rows], dtype="<U8"),
                axis_xy=np.array([r[end + 4:end + 6] for r in rows], dtype=np.float64).reshape(n, 2),
                task=np.array([r[1] for r in rows], dtype="<U8"),
                knife=np.array([r[2:5] for r in rows], dtype=np.float64).reshape(n, 3),
                yaw_deg=np.array([r[5] for r in rows], dtype=np.float64),
                attempts=np.array([r[6] for r in rows], dtype=np.int64),
                slot_key=np.array([r[0] for r in rows], dtype=str),
            )
        except (TypeError, ValueError) as exc:  # a text where a number belongs: not what kbgrasp wrote
            raise dbfile.damaged(self.path, f"a candidate row does not hold numbers: {exc}") from None

    @_sql("reading the MuJoCo versions")
    def mujoco_versions(self) -> dict[str, int]:
        """Candidates per MuJoCo version that simulated them: the successful attempt's machine
        record, else (rows from before it) the slot's ``mujoco_version``."""
        rows = self._conn.execute(
            "SELECT COALESCE(json_extract(a.machine, '$.mujoco'), s.mujoco_version) AS v, COUNT(*) "
            "FROM candidates c JOIN slots s USING (slot_key) "
            "LEFT JOIN attempts a ON a.slot_key = c.slot_key AND a.attempt = c.attempt GROUP BY v ORDER BY v")
        return {str(v): int(n) for v, n in rows}

    @_sql("counting rows")
    def count(self, table: str) -> int:
        if table not in ("slots", "attempts", "candidates", "codebooks"):
            raise ValueError(f"no table {table!r}")
        return int(self._conn.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0])

    # -- codebooks --------------------------------------------------------------------------------
    @_sql("storing a codebook")
    def save_codebook(self, name: str, codebook: Any, parameters: Mapping[str, Any] | None = None) -> int:
        """Store ``codebook`` (a :class:`~kbgrasp.som.codebook.Codebook`, or its ``to_bytes()``
        with ``parameters['schema']``) under ``name``; returns its row id."""
        from kbgrasp.som.codebook import SCHEMA

        if not name:
            raise ValueError("a codebook needs a name")
        data = codebook if isinstance(codebook, (bytes, bytearray)) else codebook.to_bytes()
        with self._transaction():
            cur = self._conn.execute(
                "INSERT INTO codebooks (name, schema, data, parameters, created) VALUES (?, ?, ?, ?, ?)",
                (name, SCHEMA, sqlite3.Binary(bytes(data)), _json(dict(parameters or {})), _now()))
        return int(cur.lastrowid)

    @_sql("reading a codebook")
    def load_codebook(self, name: str | None = None) -> tuple[Any, dict[str, Any]]:
        """The latest codebook (of ``name``, or of any name): (Codebook, parameters).

        Raises:
            UserError: there is none, its schema is not the one this kbgrasp reads, or it
                does not decode (damaged).
        """
        sql = "SELECT name, schema, data, parameters FROM codebooks"
        args: tuple = ()
        if name is not None:
            sql += " WHERE name = ?"
            args = (name,)
        row = self._conn.execute(sql + " ORDER BY id DESC LIMIT 1", args).fetchone()
        if row is None:
            which = f"named {name!r} " if name is not None else ""
            raise UserError(f"{shown(self.path)} holds no codebook {which}".rstrip())
        stored_name, schema, data, parameters = row
        return self._decode_codebook(stored_name, schema, data, parameters)

    def _decode_codebook(self, name: str, schema: str, data: Any, parameters: Any) -> tuple[Any, dict[str, Any]]:
        """(Codebook, parameters) of a stored row; a row that does not decode is damaged."""
        from kbgrasp.som.codebook import SCHEMA, Codebook

        if schema != SCHEMA:
            raise UserError(f"codebook {name!r} in {shown(self.path)} has schema {schema!r}; "
                            f"this kbgrasp reads {SCHEMA!r}")
        try:
            params = json.loads(parameters)
            if not isinstance(params, dict):
                raise ValueError("its parameters are not a JSON object")
            return Codebook.from_bytes(bytes(data), layout_of(params.get("pose", "psi"))), params
        except Exception as exc:  # noqa: BLE001 - numpy/zipfile raise many types for damaged bytes
            raise dbfile.damaged(self.path, f"codebook {name!r} does not decode: {type(exc).__name__}: "
                                            f"{str(exc)[:120]}; rebuild it with kbgrasp build") from None

    @_sql("updating a codebook")
    def update_codebook(self, name: str, apply: Callable[[Any], T], n_updates: int = 1,
                        before_commit: Callable[[], None] | None = None, perception: str = "oracle") -> tuple[Any, T]:
        """Read-modify-write the latest codebook ``name`` in one ``BEGIN IMMEDIATE`` transaction.

        ``apply(codebook)`` changes the codebook in place (e.g. ``Codebook.update`` for each
        new success). Concurrent updaters (two ``kbgrasp replay`` processes) take turns, and
        each applies its change to the other's result, so no update is lost. The updated
        codebook is stored as the latest of ``name`` with ``updates`` counted in its
        parameters; intermediate updated versions are dropped, the built one (parameter
        ``built``) is kept; updates from another ``perception`` than the oracle are also counted
        in ``updates_by_perception``. ``before_commit()`` runs inside the transaction, after every
        write and just before COMMIT (replay writes its JSON there, so no update is stored
        that the JSON does not report); if it raises, nothing is stored. Returns (the
        updated codebook, what ``apply`` returned).

        Raises:
            UserError: there is no codebook ``name``.
        """
        from kbgrasp.som.codebook import SCHEMA

        with self._transaction():
            row = self._conn.execute(
                "SELECT id, schema, data, parameters FROM codebooks WHERE name = ? ORDER BY id DESC LIMIT 1",
                (name,)).fetchone()
            if row is None:
                raise UserError(f"{shown(self.path)} holds no codebook named {name!r}; run kbgrasp build first")
            previous, schema, data, parameters = row
            codebook, params = self._decode_codebook(name, schema, data, parameters)
            was_built = bool(params.get("built", False))
            result = apply(codebook)
            params.update({"built": False, "updates": int(params.get("updates", 0)) + int(n_updates)})
            if perception != "oracle":  # updates learnt from what the cameras saw, counted apart
                by = dict(params.get("updates_by_perception", {}))
                by[perception] = int(by.get(perception, 0)) + int(n_updates)
                params["updates_by_perception"] = by
            self._conn.execute(
                "INSERT INTO codebooks (name, schema, data, parameters, created) VALUES (?, ?, ?, ?, ?)",
                (name, SCHEMA, sqlite3.Binary(codebook.to_bytes()), _json(params), _now()))
            if not was_built:
                self._conn.execute("DELETE FROM codebooks WHERE id = ?", (previous,))
            if before_commit is not None:
                before_commit()
        return codebook, result

    @_sql("reading a codebook")
    def load_built_codebook(self, name: str) -> tuple[Any, dict[str, Any]]:
        """The latest codebook ``name`` as ``kbgrasp build`` stored it (before any update).

        Raises:
            UserError: there is none.
        """
        for schema, data, parameters in self._conn.execute(
                "SELECT schema, data, parameters FROM codebooks WHERE name = ? ORDER BY id DESC", (name,)).fetchall():
            try:
                built = json.loads(parameters).get("built", False)
            except (TypeError, ValueError, AttributeError):
                built = False
            if built:
                return self._decode_codebook(name, schema, data, parameters)
        raise UserError(f"{shown(self.path)} holds no built codebook named {name!r}; run kbgrasp build first")

    @_sql("reading the codebooks")
    def codebook_names(self) -> list[str]:
        return [r[0] for r in self._conn.execute("SELECT DISTINCT name FROM codebooks ORDER BY name")]

    # -- internals --------------------------------------------------------------------------------
    def _transaction(self):
        if self.readonly:
            raise UserError(f"{shown(self.path)} is open read-only")
        return _Transaction(self._conn)


# -- schema version 1 -> 2: the machine record (merged with the other v2 changes into one migration) --


def migrate_attempts_machine(conn: sqlite3.Connection) -> None:
    """This module's part of the v1 -> v2 migration: ``attempts.machine`` added, ``'{}'`` for the
    rows written before it (their machine is unknown; their MuJoCo is still the slot's
    ``mujoco_version``). Runs inside the caller's transaction; the caller bumps ``schema_version``."""
    conn.execute("ALTER TABLE attempts ADD COLUMN machine TEXT NOT NULL DEFAULT '{}'")


def check_one_mujoco(kb: KnowledgeBase, allow_mixed: bool = False) -> dict[str, int]:
    """Refuse a knowledge base whose candidates come from more than one MuJoCo release (its
    results can differ between releases), unless ``allow_mixed``. Returns the counts.

    Raises:
        UserError: mixed versions, not allowed.
    """
    counts = kb.mujoco_versions()
    if len(counts) > 1 and not allow_mixed:
        mixed = ", ".join(f"{n} from MuJoCo {v}" for v, n in counts.items())
        raise UserError(f"{shown(kb.path)} mixes candidates of several MuJoCo versions ({mixed}); one codebook "
                        "holds one MuJoCo's results: recollect them with one version, or pass --allow-mixed-mujoco")
    return counts


def check_seed(seed: Any) -> int:
    """``seed`` as an int in [0, 2^63) (what SQLite's INTEGER holds).

    Raises:
        UserError: anything else.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise UserError(f"seed {seed!r} is not an integer")
    seed = int(seed)
    if not 0 <= seed < 2**63:
        raise UserError(f"seed must be in [0, 2^63), got {seed}")
    return seed


def _seed_of(meta: Mapping[str, str], path: Path) -> int | None:
    value = meta.get("seed")
    if value is None:
        return None
    try:
        return check_seed(int(value))
    except (TypeError, ValueError, UserError):
        raise dbfile.damaged(path, f"kb_meta holds seed {value!r}, not an integer in [0, 2^63)") from None


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT, rolled back on any exception (KeyboardInterrupt too),
    and also when COMMIT itself fails (a full disk): the file is as it was before."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn

    def __enter__(self) -> sqlite3.Connection:
        self.conn.execute("BEGIN IMMEDIATE")
        return self.conn

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            dbfile.rollback(self.conn)
            return
        try:
            self.conn.execute("COMMIT")
        except BaseException:
            dbfile.rollback(self.conn)
            raise


def _initial_meta() -> list[tuple[str, str]]:
    return [("application", APPLICATION), ("schema_version", str(SCHEMA_VERSION)),
            ("created", _now()), ("created_by", f"kbgrasp {__version__}")]


def validate(path: Path) -> None:
    """Refuse ``path`` unless it is a whole, undamaged knowledge base of this schema,
    reading it through a read-only connection only (nothing is written to it).

    Raises:
        KnowledgeBaseError: the first problem found (header, schema, then integrity).
    """
    dbfile.check_header(path)
    conn = dbfile.connect(path, readonly=True)
    try:
        problems = dbfile.schema_problems(conn, path, SCHEMA_SQL)
        if not problems:
            problems = dbfile.integrity_problems(conn, path)
    finally:
        conn.close()
    if problems:
        raise problems[0]


def _pragmas(conn: sqlite3.Connection, path: Path) -> None:
    """WAL (readers do not block the writer) and full syncs (a commit survives a crash);
    set only on a file that passed :func:`validate`."""
    try:
        conn.execute("PRAGMA journal_mode = WAL")
        conn.execute("PRAGMA synchronous = FULL")
    except sqlite3.Error as exc:
        raise dbfile.classify(exc, path, "switching it to WAL") from None


# -- kbgrasp kb check -------------------------------------------------------------------------------


@dataclass
class CheckReport:
    """What ``kbgrasp kb check`` found; ``problems`` empty means the file is sound."""

    path: Path
    size: int = 0
    problems: list[str] = field(default_factory=list)
    schema: str = "not checked"
    integrity: str = "not checked"
    consistency: str = "not checked"
    seed: int | None = None
    counts: dict[str, int] = field(default_factory=dict)
    codebooks: list[dict[str, Any]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


# Cross-table facts a kbgrasp-written file always has; each query counts the rows that break one.
CONSISTENCY = {
    "slots whose attempt count differs from their attempt rows":
        "SELECT COUNT(*) FROM slots s WHERE s.attempts != (SELECT COUNT(*) FROM attempts a "
        "WHERE a.slot_key = s.slot_key)",
    "slots whose success flag disagrees with their candidate":
        "SELECT COUNT(*) FROM slots s WHERE s.success != (SELECT COUNT(*) FROM candidates c "
        "WHERE c.slot_key = s.slot_key)",
    "attempts of no slot": "SELECT COUNT(*) FROM attempts WHERE slot_key NOT IN (SELECT slot_key FROM slots)",
    "candidates of no slot": "SELECT COUNT(*) FROM candidates WHERE slot_key NOT IN (SELECT slot_key FROM slots)",
    "slots of another seed than kb_meta's":
        "SELECT COUNT(*) FROM slots WHERE seed != (SELECT CAST(value AS INTEGER) FROM kb_meta WHERE key = 'seed')",
}


def inspect(path: str | Path) -> CheckReport:
    """Check ``path`` as :meth:`KnowledgeBase.open` does, and more (``PRAGMA integrity_check``,
    cross-table consistency, every slot key, every codebook decoded), reading only.

    Raises:
        KnowledgeBaseError: only when there is no file to check (missing, a directory).
    """
    path = Path(path)
    check_database_path(path, must_exist=True)
    report = CheckReport(path, size=os.path.getsize(path))
    try:
        dbfile.check_header(path)
        conn = dbfile.connect(path, readonly=True)
    except KnowledgeBaseError as exc:
        report.problems.append(str(exc))
        return report
    try:
        _inspect_open(conn, report)
    except KnowledgeBaseError as exc:
        report.problems.append(str(exc))
    except sqlite3.Error as exc:
        report.problems.append(str(dbfile.classify(exc, path, "checking it")))
    finally:
        conn.close()
    return report


def _inspect_open(conn: sqlite3.Connection, report: CheckReport) -> None:
    path = report.path
    schema = dbfile.schema_problems(conn, path, SCHEMA_SQL)
    report.problems += [str(p) for p in schema]
    if schema:
        report.schema = "not a kbgrasp knowledge base of schema version " + str(SCHEMA_VERSION)
        return
    report.schema = f"kbgrasp schema version {SCHEMA_VERSION}: every table, column, view and index as expected"
    integrity = dbfile.integrity_problems(conn, path, full=True)
    report.problems += [str(p) for p in integrity]
    report.integrity = "ok (PRAGMA integrity_check)" if not integrity else "FAILED"
    if integrity:
        return
    meta = dict(conn.execute("SELECT key, value FROM kb_meta").fetchall())
    report.seed = _seed_of(meta, path)
    report.counts = {t: int(conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0])
                     for t in ("slots", "attempts", "candidates", "codebooks")}
    broken = [f"{n} {what}" for what, sql in CONSISTENCY.items()
              if (what != "slots of another seed than kb_meta's" or report.seed is not None)
              and (n := int(conn.execute(sql).fetchone()[0]))]
    broken += _bad_keys(conn)
    report.problems += [f"{shown(path)}: {b}" for b in broken]
    report.consistency = "ok (attempts, candidates and slot keys agree)" if not broken else "FAILED"
    report.codebooks = _codebook_summaries(conn, path, report.problems)


def _bad_keys(conn: sqlite3.Connection) -> list[str]:
    """Slots whose key is not the one their own knife, yaw and task give (a resume would miss them)."""
    from kbgrasp.knowledge.keys import slot_key
    from kbgrasp.tasks import Task

    bad = []
    for key, length, width, thickness, yaw, task, world, x, y, family, shape_seed in conn.execute(
            "SELECT slot_key, length_cm, width_cm, thickness_cm, yaw_deg, task, world, x_m, y_m, family, shape_seed "
            "FROM slots"):
        try:
            expected = slot_key((length, width, thickness), yaw, Task(task).value,
                                None if world == "paper" else (x, y),
                                None if family == "paper" else (family, int(shape_seed)))
        except (TypeError, ValueError) as exc:
            bad.append(f"slot {key!r} holds no valid knife, yaw and task ({exc})")
            continue
        if expected != key:
            bad.append(f"slot {key!r} should be keyed {expected!r}")
    return bad[:5] + ([f"... and {len(bad) - 5} more slots with a wrong key"] if len(bad) > 5 else [])


def _codebook_summaries(conn: sqlite3.Connection, path: Path, problems: list[str]) -> list[dict[str, Any]]:
    """Per codebook name: its built row and latest row, decoded (a row that does not decode is a problem)."""
    kb = KnowledgeBase(conn, path, readonly=True)
    out = []
    for name in kb.codebook_names():
        rows = conn.execute("SELECT id, schema, data, parameters, created FROM codebooks WHERE name = ? "
                            "ORDER BY id", (name,)).fetchall()
        summary: dict[str, Any] = {"name": name, "rows": len(rows)}
        for rid, schema, data, parameters, created in rows:
            try:
                codebook, params = kb._decode_codebook(name, schema, data, parameters)
            except UserError as exc:
                problems.append(str(exc))
                continue
            which = "built" if params.get("built") else "latest"
            summary[which] = {"id": rid, "codes": int(codebook.n_codes), "updates": int(params.get("updates", 0)),
                              "candidates": int(codebook.X.shape[0]), "created": created}
        out.append(summary)
    return out


# -- export ----------------------------------------------------------------------------------------

EXPORT_FORMATS = (".npz", ".csv")


def export_format(path: str | Path) -> str:
    """``.npz`` or ``.csv`` from the file name.

    Raises:
        ValueError: any other extension.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in EXPORT_FORMATS:
        given = f"extension {Path(path).suffix!r}" if Path(path).suffix else "no extension"
        raise ValueError(f"--out {path}: {given}; the export format must be .npz or .csv")
    return suffix


def export(kb: KnowledgeBase, path: str | Path) -> int:
    """Write the candidates to ``path`` (.npz or .csv, by extension); returns the row count.

    Written whole or not at all (:func:`kbgrasp.files.write_atomic`: a temporary file of
    an unguessable name beside ``path``, then renamed into place), so a reader never sees
    a half-written export and a planted ``<out>.tmp`` symlink is never followed.
    """
    path = Path(path)
    fmt = export_format(path)
    table = kb.candidates()
    data = npz_bytes(table) if fmt == ".npz" else csv_text(table).encode()
    write_atomic(path, data, "--out")
    return len(table)


def npz_arrays(table: CandidateTable) -> dict[str, np.ndarray]:
    return {
        "psi": table.psi,
        "columns": np.array(PSI_COLUMNS, dtype=str),
        "task": table.task,
        "knife": table.knife,
        "yaw_deg": table.yaw_deg,
        "attempts": table.attempts,
        "position": table.position,
        "position_columns": np.array(POSITION_COLUMNS, dtype=str),
    }


def npz_bytes(table: CandidateTable) -> bytes:
    """An ``np.load``-able .npz whose bytes depend only on the table (fixed member dates)."""
    return deterministic_npz(npz_arrays(table))


def deterministic_npz(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An ``np.load``-able .npz of ``arrays`` whose bytes depend only on them (fixed member
    dates, no pickles)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def _exact(x: float) -> str:
    """A float as the shortest text that reads back to the same double."""
    x = float(x)
    if math.isnan(x):
        return "nan"
    return repr(x)


def csv_text(table: CandidateTable) -> str:
    """The candidates as CSV: :data:`META_COLUMNS`, :data:`PSI_COLUMNS`, then the position
    block :data:`POSITION_COLUMNS`, floats exact."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(META_COLUMNS + PSI_COLUMNS + POSITION_COLUMNS)
    for i in range(len(table)):
        writer.writerow([str(table.task[i]), *map(_exact, table.knife[i]), _exact(table.yaw_deg[i]),
                         str(int(table.attempts[i])), *map(_exact, table.psi[i]), *map(_exact, table.position[i])])
    return out.getvalue()


def read_csv(path: str | Path) -> CandidateTable:
    """Read an export written by :func:`csv_text` back (tests, and tools that want arrays)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    if tuple(header) != META_COLUMNS + PSI_COLUMNS + POSITION_COLUMNS:
        raise ValueError(f"{path}: not a kbgrasp candidate export (unexpected header)")
    n, m = len(body), len(META_COLUMNS)
    end = m + PSI_WIDTH
    return CandidateTable(
        psi=np.array([[float(x) for x in r[m:end]] for r in body], dtype=float).reshape(n, PSI_WIDTH),
        position=np.array([[float(x) for x in r[end:]] for r in body], dtype=float).reshape(n, 3),
        task=np.array([r[0] for r in body], dtype="<U8"),
        knife=np.array([[float(x) for x in r[1:4]] for r in body], dtype=float).reshape(n, 3),
        yaw_deg=np.array([float(r[4]) for r in body], dtype=float),
        attempts=np.array([int(r[5]) for r in body], dtype=np.int64),
        slot_key=np.array([""] * n, dtype=str),
    )



# -- kbgrasp kb migrate -----------------------------------------------------------------------------


def migrate(path: str | Path) -> dict[str, Any]:
    """Bring a schema-1 knowledge base to schema 2 in place, atomically, losing nothing.

    Schema 1 is the paper's world only, so every slot gets that world's placement (world
    ``paper``, the yaw axis at (0.70, 0) m, family ``paper``, shape seed 0) and every
    candidate the position block of its knife standing there (:func:`knife_position`).
    The file is checked as schema 1 first (and left as it was if it is not one), copied
    with SQLite's backup API beside itself, migrated and checked there, then renamed over
    the original: a crash leaves the old file or the new one, never a mix.

    Raises:
        KnowledgeBaseError: no file, not a kbgrasp knowledge base, not of schema 1
            (already 2: nothing to do), damaged, in use by another process, or unwritable.
    """
    import shutil
    import tempfile

    from kbgrasp.knife.dims import KnifeDims
    from kbgrasp.sim.scene import Placement

    path = Path(path)
    check_database_path(path, must_exist=True)
    dbfile.check_header(path)
    conn = dbfile.connect(path, readonly=True)
    try:
        meta = dict(conn.execute("SELECT key, value FROM kb_meta").fetchall()) if (
            conn.execute("SELECT 1 FROM sqlite_master WHERE name = 'kb_meta'").fetchone()) else {}
        if meta.get("application") == APPLICATION and meta.get("schema_version") == str(SCHEMA_VERSION):
            raise KnowledgeBaseError(f"{shown(path)} already has schema version {SCHEMA_VERSION}; "
                                     "nothing to migrate, nothing was changed", "version")
        problems = dbfile.schema_problems(conn, path, schema_sql(1), version_wanted=1)
        if not problems:
            problems = dbfile.integrity_problems(conn, path)
    except sqlite3.Error as exc:
        raise dbfile.classify(exc, path, "reading it") from None
    finally:
        conn.close()
    if problems:
        raise problems[0]
    holders = dbfile.lock_holders(path)
    if holders:
        raise KnowledgeBaseError(f"{shown(path)} is in use by " + ", ".join(f"pid {p} ({c})" for p, c in holders)
                                 + "; stop it and migrate again; nothing was changed", "locked")
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".migrating")
        os.close(fd)
    except OSError as exc:
        raise KnowledgeBaseError(f"cannot migrate {shown(path)}: {os_cause(exc)}", "path") from None
    tmp = Path(name)
    try:
        try:
            shutil.copymode(path, tmp)
            src = dbfile.connect(path, readonly=False)
            try:
                src.execute("PRAGMA wal_checkpoint(TRUNCATE)")
                dst = sqlite3.connect(os.fsencode(tmp), isolation_level=None)
                try:
                    src.backup(dst)
                finally:
                    dst.close()
            finally:
                src.close()
            dst = sqlite3.connect(os.fsencode(tmp), isolation_level=None)
            try:
                dst.execute("PRAGMA journal_mode = DELETE")
                dst.execute("BEGIN")
                for name_, kind, default in PLACEMENT_COLUMNS:
                    dst.execute(f"ALTER TABLE slots ADD COLUMN {name_} {kind} NOT NULL DEFAULT {default}")
                for name_ in POSITION_COLUMNS:
                    dst.execute(f"ALTER TABLE candidates ADD COLUMN {name_} REAL NOT NULL DEFAULT 0.0")
                migrate_attempts_machine(dst)
                rows = dst.execute("SELECT c.slot_key, s.length_cm, s.width_cm, s.thickness_cm, s.yaw_deg "
                                   "FROM candidates c JOIN slots s USING (slot_key)").fetchall()
                for key, length, width, thickness, yaw in rows:
                    position = knife_position(Placement(KnifeDims(length, width, thickness), yaw))
                    dst.execute(f"UPDATE candidates SET {', '.join(f'{c} = ?' for c in POSITION_COLUMNS)} "
                                "WHERE slot_key = ?", (*map(float, position), key))
                dst.execute("DROP VIEW candidate_rows")
                dst.execute(candidate_rows_sql(SCHEMA_VERSION))
                dst.execute("UPDATE kb_meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))
                dst.execute("INSERT OR REPLACE INTO kb_meta (key, value) VALUES ('migrated', ?)",
                            (f"from schema 1 by kbgrasp {__version__} at {_now()}",))
                dst.execute("COMMIT")
                counts = {t: int(dst.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0])
                          for t in ("slots", "attempts", "candidates", "codebooks")}
            finally:
                dst.close()
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        except sqlite3.Error as exc:
            raise dbfile.classify(exc, path, "migrating a copy of it") from None
        validate(tmp)
        os.replace(tmp, path)
        dbfile._sync_directory(path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
    return {"path": str(path), "from": 1, "to": SCHEMA_VERSION, **counts}
