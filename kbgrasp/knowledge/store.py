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
  (JSON), sim / wall / mj_step time;
* ``candidates``: the psi = (T, D, O, G) of each successful slot in 24 REAL columns (the
  names of :data:`PSI_COLUMNS`), the successful attempt's index and its per-stage metrics
  (JSON); the view ``candidate_rows`` joins them with their slot's metadata;
* ``codebooks``: named codebook blobs (:meth:`kbgrasp.som.codebook.Codebook.to_bytes`)
  with their schema, parameters (JSON) and creation time; the latest of a name wins.

A slot is written in one transaction (its slot row, attempts and candidate together),
so a crash or a kill loses only slots that were still running. The schema version is
checked on open: a file of another version, or one that is not a kbgrasp knowledge base,
is refused with :class:`~kbgrasp.errors.UserError` before anything is written to it.

Exports (:func:`export`) list candidates in a canonical order (knife dims, yaw, task),
never insertion order, and write floats exactly, so the same collection gives the same
bytes whatever the worker count or resume history.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import sqlite3
import time
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Self, TypeVar

import numpy as np

from kbgrasp import __version__
from kbgrasp.errors import UserError
from kbgrasp.psi import GRASP_FIELDS, LAYOUT, PSI_WIDTH, TASK_BITS

T = TypeVar("T")

APPLICATION = "kbgrasp"
SCHEMA_VERSION = 1
SQLITE_HEADER = b"SQLite format 3\x00"
BUSY_TIMEOUT_MS = 30_000

# Column names of psi, in the paper's order (T, D, O, G); the CSV header and the KB use them.
PSI_COLUMNS: tuple[str, ...] = (
    tuple(f"t{i}" for i in range(TASK_BITS))
    + ("d_length_cm", "d_width_cm", "d_thickness_cm")
    + ("o_qw", "o_qx", "o_qy", "o_qz")
    + tuple(f"g_{name}" for name in GRASP_FIELDS)
)
assert len(PSI_COLUMNS) == PSI_WIDTH
# Per-row columns of an export besides psi.
META_COLUMNS = ("task", "knife_length_cm", "knife_width_cm", "knife_thickness_cm", "yaw_deg", "attempts")
# The canonical row order of every listing and export.
CANONICAL_ORDER = "s.length_cm, s.width_cm, s.thickness_cm, s.yaw_deg, s.task"
# A fixed timestamp for the .npz members, so an export's bytes do not depend on the clock.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)

_SCHEMA_SQL = f"""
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
    created TEXT NOT NULL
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
    sim_time REAL NOT NULL, wall_time REAL NOT NULL, step_time REAL NOT NULL,
    PRIMARY KEY (slot_key, attempt)
);
CREATE TABLE candidates (
    slot_key TEXT PRIMARY KEY REFERENCES slots(slot_key) ON DELETE CASCADE,
    attempt INTEGER NOT NULL,
    {", ".join(f"{c} REAL NOT NULL" for c in PSI_COLUMNS)},
    metrics TEXT NOT NULL
);
CREATE VIEW candidate_rows AS
    SELECT s.slot_key, s.length_cm, s.width_cm, s.thickness_cm, s.yaw_deg, s.task, s.seed,
           s.attempts, s.max_attempts, s.kbgrasp_version, s.mujoco_version, s.python_version,
           s.created, c.attempt AS success_attempt, {", ".join(f"c.{c}" for c in PSI_COLUMNS)},
           c.metrics
    FROM candidates c JOIN slots s USING (slot_key);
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


@dataclass
class CandidateTable:
    """Candidates in the canonical order: psi (N, 24) and per-row metadata."""

    psi: np.ndarray  # (N, PSI_WIDTH)
    task: np.ndarray  # (N,) str
    knife: np.ndarray  # (N, 3) [cm]
    yaw_deg: np.ndarray  # (N,)
    attempts: np.ndarray  # (N,) int64
    slot_key: np.ndarray  # (N,) str

    def __len__(self) -> int:
        return self.psi.shape[0]


def check_database_path(path: Path, must_exist: bool) -> None:
    """Refuse a database path that cannot work, before anything is created.

    Raises:
        UserError: the directory is missing, not a directory or not writable; the path is
            a directory; or (``must_exist``) there is no file.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UserError(f"database {path} is a directory, not a file")
    if must_exist and not path.exists():
        raise UserError(f"no knowledge base at {path}")
    if not parent.exists():
        raise UserError(f"database directory {parent} does not exist")
    if not parent.is_dir():
        raise UserError(f"database directory {parent} is not a directory")
    if not must_exist and not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"database directory {parent} is not writable")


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

        An existing file is validated first (an SQLite file with this application's
        ``kb_meta`` and :data:`SCHEMA_VERSION`); a file that fails is left as it was.

        Raises:
            UserError: the path cannot hold a database, the file is not a kbgrasp knowledge
                base, it has another schema version, or SQLite cannot open it.
        """
        path = Path(path)
        check_database_path(path, must_exist=not create)
        if path.exists():
            _check_header(path)
            conn = _connect(path, readonly=True)
            try:
                _check_meta(conn, path)
            finally:
                conn.close()
            conn = _connect(path, readonly=readonly)
            if not readonly:
                _pragmas(conn, path)
            return cls(conn, path, readonly)
        if readonly:
            raise UserError(f"no knowledge base at {path}")
        _create(path)
        conn = _connect(path, readonly=False)
        _pragmas(conn, path)
        return cls(conn, path, readonly=False)

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None  # type: ignore[assignment]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- metadata ---------------------------------------------------------------------------------
    def meta(self) -> dict[str, str]:
        return dict(self._conn.execute("SELECT key, value FROM kb_meta").fetchall())

    @property
    def seed(self) -> int | None:
        """The seed of the collection in this file (None before the first slot)."""
        value = self.meta().get("seed")
        return None if value is None else int(value)

    def bind_seed(self, seed: int) -> None:
        """Tie the file to ``seed``; a collection with another seed is refused.

        Resuming with another seed would mix candidates of two samplers (and give an
        export that depends on the resume history).

        Raises:
            UserError: the file holds a collection made with another seed.
        """
        current = self.seed
        if current is None:
            with self._transaction():
                self._conn.execute("INSERT INTO kb_meta (key, value) VALUES ('seed', ?)", (str(int(seed)),))
        elif current != int(seed):
            raise UserError(f"{self.path} holds a collection made with --seed {current}, not {seed}; "
                            "use that seed to resume, or another --db")

    # -- slots --------------------------------------------------------------------------------------
    def finished_slots(self) -> dict[str, SlotStatus]:
        rows = self._conn.execute("SELECT slot_key, success, attempts, max_attempts, seed FROM slots")
        return {key: SlotStatus(bool(s), int(a), int(m), int(seed)) for key, s, a, m, seed in rows}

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
            c.execute(
                "INSERT INTO slots (slot_key, length_cm, width_cm, thickness_cm, yaw_deg, task, seed, "
                "max_attempts, attempts, success, kbgrasp_version, mujoco_version, python_version, created) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (key, float(length), float(width), float(thickness), float(slot.yaw_deg), slot.task.value,
                 int(outcome.seed), int(max_attempts), len(outcome.attempts), int(outcome.success),
                 v["kbgrasp_version"], v["mujoco_version"], v["python_version"], _now()))
            for attempt in outcome.attempts:
                r = attempt.result
                measured = None if r.measured_grasp is None else _json(np.asarray(r.measured_grasp, float))
                c.execute(
                    "INSERT INTO attempts (slot_key, attempt, grasp, measured_grasp, success, stage, reason, "
                    "metrics, warnings, sim_time, wall_time, step_time) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (key, int(attempt.index), _json(np.asarray(attempt.grasp, float)), measured, int(r.success),
                     r.stage, r.reason, _json(r.metrics), _json(r.warnings), float(r.sim_time),
                     float(r.wall_time), float(r.step_time)))
            if outcome.psi is not None:
                psi = np.asarray(outcome.psi, dtype=float)
                if psi.shape != (PSI_WIDTH,):
                    raise ValueError(f"psi must have {PSI_WIDTH} numbers, got shape {psi.shape}")
                winner = outcome.attempts[-1]
                c.execute(
                    f"INSERT INTO candidates (slot_key, attempt, {', '.join(PSI_COLUMNS)}, metrics) "
                    f"VALUES (?, ?, {', '.join('?' * PSI_WIDTH)}, ?)",
                    (key, int(winner.index), *map(float, psi), _json(winner.result.metrics)))

    def attempt_rows(self, keys: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """Every attempt (of the slots ``keys``, default all) as a dict, JSON fields decoded."""
        sql = ("SELECT slot_key, attempt, grasp, measured_grasp, success, stage, reason, metrics, warnings, "
               "sim_time, wall_time, step_time FROM attempts ORDER BY slot_key, attempt")
        wanted = None if keys is None else set(keys)
        out = []
        for row in self._conn.execute(sql):
            if wanted is not None and row[0] not in wanted:
                continue
            out.append({
                "slot_key": row[0], "attempt": row[1], "grasp": json.loads(row[2]),
                "measured_grasp": None if row[3] is None else json.loads(row[3]), "success": bool(row[4]),
                "stage": row[5], "reason": row[6], "metrics": json.loads(row[7]), "warnings": json.loads(row[8]),
                "sim_time": row[9], "wall_time": row[10], "step_time": row[11]})
        return out

    def candidates(self) -> CandidateTable:
        """All candidates, in the canonical order (knife dims, yaw, task)."""
        rows = self._conn.execute(
            f"SELECT s.slot_key, s.task, s.length_cm, s.width_cm, s.thickness_cm, s.yaw_deg, s.attempts, "
            f"{', '.join(f'c.{col}' for col in PSI_COLUMNS)} "
            f"FROM candidates c JOIN slots s USING (slot_key) ORDER BY {CANONICAL_ORDER}").fetchall()
        n = len(rows)
        return CandidateTable(
            psi=np.array([r[7:] for r in rows], dtype=np.float64).reshape(n, PSI_WIDTH),
            task=np.array([r[1] for r in rows], dtype="<U8"),
            knife=np.array([r[2:5] for r in rows], dtype=np.float64).reshape(n, 3),
            yaw_deg=np.array([r[5] for r in rows], dtype=np.float64),
            attempts=np.array([r[6] for r in rows], dtype=np.int64),
            slot_key=np.array([r[0] for r in rows], dtype=str),
        )

    def count(self, table: str) -> int:
        if table not in ("slots", "attempts", "candidates", "codebooks"):
            raise ValueError(f"no table {table!r}")
        return int(self._conn.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0])

    # -- codebooks --------------------------------------------------------------------------------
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

    def load_codebook(self, name: str | None = None) -> tuple[Any, dict[str, Any]]:
        """The latest codebook (of ``name``, or of any name): (Codebook, parameters).

        Raises:
            UserError: there is none, or its schema is not the one this kbgrasp reads.
        """
        from kbgrasp.som.codebook import SCHEMA, Codebook

        sql = "SELECT name, schema, data, parameters FROM codebooks"
        args: tuple = ()
        if name is not None:
            sql += " WHERE name = ?"
            args = (name,)
        row = self._conn.execute(sql + " ORDER BY id DESC LIMIT 1", args).fetchone()
        if row is None:
            which = f"named {name!r} " if name is not None else ""
            raise UserError(f"{self.path} holds no codebook {which}".rstrip())
        stored_name, schema, data, parameters = row
        if schema != SCHEMA:
            raise UserError(f"codebook {stored_name!r} in {self.path} has schema {schema!r}; "
                            f"this kbgrasp reads {SCHEMA!r}")
        return Codebook.from_bytes(bytes(data), LAYOUT), json.loads(parameters)

    def update_codebook(self, name: str, apply: Callable[[Any], T], n_updates: int = 1) -> tuple[Any, T]:
        """Read-modify-write the latest codebook ``name`` in one ``BEGIN IMMEDIATE`` transaction.

        ``apply(codebook)`` changes the codebook in place (e.g. ``Codebook.update`` for each
        new success). Concurrent updaters (two ``kbgrasp replay`` processes) take turns, and
        each applies its change to the other's result, so no update is lost. The updated
        codebook is stored as the latest of ``name`` with ``updates`` counted in its
        parameters; intermediate updated versions are dropped, the built one (parameter
        ``built``) is kept. Returns (the updated codebook, what ``apply`` returned).

        Raises:
            UserError: there is no codebook ``name``.
        """
        from kbgrasp.som.codebook import SCHEMA, Codebook

        with self._transaction():
            row = self._conn.execute(
                "SELECT id, schema, data, parameters FROM codebooks WHERE name = ? ORDER BY id DESC LIMIT 1",
                (name,)).fetchone()
            if row is None:
                raise UserError(f"{self.path} holds no codebook named {name!r}; run kbgrasp build first")
            previous, schema, data, parameters = row
            if schema != SCHEMA:
                raise UserError(f"codebook {name!r} in {self.path} has schema {schema!r}; this kbgrasp reads {SCHEMA!r}")
            codebook = Codebook.from_bytes(bytes(data), LAYOUT)
            result = apply(codebook)
            params = json.loads(parameters)
            params.update({"built": False, "updates": int(params.get("updates", 0)) + int(n_updates)})
            self._conn.execute(
                "INSERT INTO codebooks (name, schema, data, parameters, created) VALUES (?, ?, ?, ?, ?)",
                (name, SCHEMA, sqlite3.Binary(codebook.to_bytes()), _json(params), _now()))
            if not json.loads(parameters).get("built", False):
                self._conn.execute("DELETE FROM codebooks WHERE id = ?", (previous,))
        return codebook, result

    def load_built_codebook(self, name: str) -> tuple[Any, dict[str, Any]]:
        """The latest codebook ``name`` as ``kbgrasp build`` stored it (before any update).

        Raises:
            UserError: there is none.
        """
        from kbgrasp.som.codebook import Codebook

        for data, parameters in self._conn.execute(
                "SELECT data, parameters FROM codebooks WHERE name = ? ORDER BY id DESC", (name,)):
            params = json.loads(parameters)
            if params.get("built", False):
                return Codebook.from_bytes(bytes(data), LAYOUT), params
        raise UserError(f"{self.path} holds no built codebook named {name!r}; run kbgrasp build first")

    def codebook_names(self) -> list[str]:
        return [r[0] for r in self._conn.execute("SELECT DISTINCT name FROM codebooks ORDER BY name")]

    # -- internals --------------------------------------------------------------------------------
    def _transaction(self):
        if self.readonly:
            raise UserError(f"{self.path} is open read-only")
        return _Transaction(self._conn)


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT, rolled back on any exception (KeyboardInterrupt too)."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn

    def __enter__(self) -> sqlite3.Connection:
        self.conn.execute("BEGIN IMMEDIATE")
        return self.conn

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.conn.execute("COMMIT")
        else:
            self.conn.execute("ROLLBACK")


def _create(path: Path) -> None:
    """Build an empty knowledge base beside ``path`` and rename it into place, so a crash
    never leaves a half-initialised file under the real name."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.creating")
    try:
        conn = sqlite3.connect(str(tmp), isolation_level=None)
        try:
            conn.executescript(_SCHEMA_SQL)
            conn.executemany("INSERT INTO kb_meta (key, value) VALUES (?, ?)", [
                ("application", APPLICATION), ("schema_version", str(SCHEMA_VERSION)),
                ("created", _now()), ("created_by", f"kbgrasp {__version__}")])
        finally:
            conn.close()
        os.replace(tmp, path)
    except (sqlite3.Error, OSError) as exc:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot create knowledge base {path}: {exc}") from None


def _connect(path: Path, readonly: bool) -> sqlite3.Connection:
    try:
        if readonly:
            uri = "file:" + _uri_path(path) + "?mode=ro"
            conn = sqlite3.connect(uri, uri=True, isolation_level=None, timeout=BUSY_TIMEOUT_MS / 1000)
        else:
            conn = sqlite3.connect(str(path), isolation_level=None, timeout=BUSY_TIMEOUT_MS / 1000)
        conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        conn.execute("PRAGMA foreign_keys = ON")
    except sqlite3.Error as exc:
        raise UserError(f"cannot open knowledge base {path}: {exc}") from None
    return conn


def _uri_path(path: Path) -> str:
    from urllib.parse import quote

    return quote(str(path.absolute()))


def _pragmas(conn: sqlite3.Connection, path: Path) -> None:
    """WAL (readers do not block the writer) and full syncs (a commit survives a crash)."""
    try:
        conn.execute("PRAGMA journal_mode = WAL")
        conn.execute("PRAGMA synchronous = FULL")
    except sqlite3.Error as exc:
        conn.close()
        raise UserError(f"cannot write knowledge base {path}: {exc}") from None


def _check_header(path: Path) -> None:
    """An SQLite file starts with its magic string; anything else is refused unread by SQLite."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(SQLITE_HEADER))
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror}") from None
    if head != SQLITE_HEADER:
        raise UserError(f"{path} is not a kbgrasp knowledge base (not an SQLite file)")


def _check_meta(conn: sqlite3.Connection, path: Path) -> None:
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if "kb_meta" not in tables:
            raise UserError(f"{path} is not a kbgrasp knowledge base (an SQLite file without kb_meta)")
        meta = dict(conn.execute("SELECT key, value FROM kb_meta").fetchall())
    except sqlite3.DatabaseError as exc:
        raise UserError(f"{path} is not a kbgrasp knowledge base ({exc})") from None
    if meta.get("application") != APPLICATION:
        raise UserError(f"{path} is not a kbgrasp knowledge base (application {meta.get('application')!r})")
    version = meta.get("schema_version")
    if version != str(SCHEMA_VERSION):
        raise UserError(f"{path} has knowledge base schema version {version}; "
                        f"this kbgrasp reads version {SCHEMA_VERSION}")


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

    The file is written next to ``path`` and renamed into place, so a reader never sees a
    half-written export.
    """
    path = Path(path)
    fmt = export_format(path)
    table = kb.candidates()
    data = npz_bytes(table) if fmt == ".npz" else csv_text(table).encode()
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_bytes(data)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write {path}: {exc.strerror}") from None
    return len(table)


def npz_arrays(table: CandidateTable) -> dict[str, np.ndarray]:
    return {
        "psi": table.psi,
        "columns": np.array(PSI_COLUMNS, dtype=str),
        "task": table.task,
        "knife": table.knife,
        "yaw_deg": table.yaw_deg,
        "attempts": table.attempts,
    }


def npz_bytes(table: CandidateTable) -> bytes:
    """An ``np.load``-able .npz whose bytes depend only on the table (fixed member dates)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, array in npz_arrays(table).items():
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
    """The candidates as CSV: :data:`META_COLUMNS` then :data:`PSI_COLUMNS`, floats exact."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(META_COLUMNS + PSI_COLUMNS)
    for i in range(len(table)):
        writer.writerow([str(table.task[i]), *map(_exact, table.knife[i]), _exact(table.yaw_deg[i]),
                         str(int(table.attempts[i])), *map(_exact, table.psi[i])])
    return out.getvalue()


def read_csv(path: str | Path) -> CandidateTable:
    """Read an export written by :func:`csv_text` back (tests, and tools that want arrays)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    if tuple(header) != META_COLUMNS + PSI_COLUMNS:
        raise ValueError(f"{path}: not a kbgrasp candidate export (unexpected header)")
    n, m = len(body), len(META_COLUMNS)
    return CandidateTable(
        psi=np.array([[float(x) for x in r[m:]] for r in body], dtype=float).reshape(n, PSI_WIDTH),
        task=np.array([r[0] for r in body], dtype="<U8"),
        knife=np.array([[float(x) for x in r[1:4]] for r in body], dtype=float).reshape(n, 3),
        yaw_deg=np.array([float(r[4]) for r in body], dtype=float),
        attempts=np.array([int(r[5]) for r in body], dtype=np.int64),
        slot_key=np.array([""] * n, dtype=str),
    )

