"""Physics trials run once per (query, grasp): the studies of issue 14 share them.

The simulation is deterministic: the same knife at the same placement, the same task, the
same commanded G and the same physics give the same trial, whatever planner chose G. Where
two methods (or one method at two points of a stream) pick the same grasp for the same
query, :class:`TrialCache` runs the trial once and hands the stored outcome to both; a
different G -- by one bit of one float -- is a different key (:func:`trial_key`) and is
simulated. The key is exact: the query's dims, yaw, position, world and hidden shape, the
task, the physics settings, and G's 16 float64 bytes.

A cache may live in a JSON-lines file (``path``), so a study stopped part-way resumes
without re-running what it ran. The file's first line is the *fingerprint* of the code and
models the outcome depends on (:func:`physics_fingerprint`); a file of another fingerprint is
never read (its outcomes came from other physics).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kbgrasp.paths import MODELS_DIR, REPO_ROOT

# What a trial's outcome depends on besides its key: the simulator, robot and knife code and
# the committed models (mujoco's version too).
FINGERPRINT_SOURCES = ("kbgrasp/sim", "kbgrasp/robot", "kbgrasp/knife", "kbgrasp/world", "kbgrasp/tasks.py",
                       "kbgrasp/psi.py")


def physics_fingerprint() -> str:
    """SHA-256 (hex, 16 digits) of the simulator's code, the models and mujoco's version."""
    import mujoco

    h = hashlib.sha256(mujoco.__version__.encode())
    files: list[Path] = []
    for name in FINGERPRINT_SOURCES:
        p = REPO_ROOT / name
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    files += sorted(MODELS_DIR.rglob("*.xml")) + sorted((REPO_ROOT / "scenes").rglob("*.xml"))
    for f in files:
        h.update(str(f.relative_to(REPO_ROOT)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def trial_key(query: Any, grasp: np.ndarray, physics: Any) -> str:
    """The exact identity of one trial: the query's placement (dims, yaw, x, y, world,
    family, shape seed), its task, ``physics`` and the commanded G's float64 bytes."""
    p = query.placement
    g = np.ascontiguousarray(np.asarray(grasp, dtype=np.float64))
    if g.shape != (16,):
        raise ValueError(f"a grasp is 16 numbers, got shape {g.shape}")
    where = (tuple(float(v) for v in query.knife.as_cm), float(query.yaw_deg), float(p.x), float(p.y),
             str(p.world), str(p.family), int(p.shape_seed), query.task.value)
    return f"{where!r}|{physics!r}|{g.tobytes().hex()}"


@dataclass(frozen=True)
class CachedTrial:
    """What the studies keep of one executed trial."""

    success: bool
    stage: str | None  # the failed stage, None on success
    reason: str | None
    measured_grasp: tuple[float, ...] | None  # (16,) G as executed, None if never closed
    wall_time: float
    step_time: float

    @classmethod
    def of(cls, trial: Any) -> CachedTrial:
        r = trial.result
        g = None if r.measured_grasp is None else tuple(float(v) for v in np.asarray(r.measured_grasp))
        return cls(bool(r.success), None if r.success else str(r.stage), None if r.success else str(r.reason), g,
                   float(r.wall_time), float(r.step_time))


@dataclass
class CacheStats:
    executed: int = 0  # trials simulated by this cache
    reused: int = 0  # requests answered from a trial already run (this run or the file)
    loaded: int = 0  # outcomes read from the file at start


class TrialCache:
    """Runs each distinct (query, grasp, physics) once; see the module docstring.

    Args:
        path: a JSON-lines file to keep the outcomes in across runs (None: memory only).
        fingerprint: the physics fingerprint the outcomes belong to (default
            :func:`physics_fingerprint`); a file with another one is set aside as
            ``<path>.stale`` and a new one started.
    """

    def __init__(self, path: Path | None = None, fingerprint: str | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self.fingerprint = fingerprint or physics_fingerprint()
        self.trials: dict[str, CachedTrial] = {}
        self.stats = CacheStats()
        self.discarded: str | None = None
        if self.path is not None:
            self._load()

    def _load(self) -> None:
        assert self.path is not None
        if self.path.is_file():
            lines = self.path.read_text().splitlines()
            head = json.loads(lines[0]) if lines else {}
            if head.get("fingerprint") == self.fingerprint:
                for line in lines[1:]:
                    try:
                        row = json.loads(line)
                    except json.JSONDecodeError:  # a line cut short by a kill
                        continue
                    t = row["trial"]
                    g = t["measured_grasp"]
                    self.trials[row["key"]] = CachedTrial(**{**t, "measured_grasp": None if g is None else tuple(g)})
                self.stats.loaded = len(self.trials)
                return
            self.discarded = str(head.get("fingerprint"))
            self.path.replace(self.path.with_name(self.path.name + ".stale"))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps({"fingerprint": self.fingerprint}) + "\n")

    def _store(self, key: str, trial: CachedTrial) -> None:
        self.trials[key] = trial
        if self.path is not None:
            # Several processes may append to one file (benchmarks/claims.py --studies all runs its
            # steps side by side): one locked write a line, so lines never interleave.
            line = (json.dumps({"key": key, "trial": asdict(trial)}) + "\n").encode()
            with self.path.open("ab") as f:
                fcntl.flock(f, fcntl.LOCK_EX)
                try:
                    f.write(line)
                    f.flush()
                finally:
                    fcntl.flock(f, fcntl.LOCK_UN)

    def __len__(self) -> int:
        return len(self.trials)

    def __contains__(self, key: str) -> bool:
        return key in self.trials

    def run(self, jobs: Sequence[tuple[Any, np.ndarray]], physics: Any = None,
            executor: Executor | None = None) -> list[CachedTrial]:
        """The outcome of every (query, grasp) of ``jobs``, in order: each distinct key not
        yet known is simulated once (on ``executor``, or here), the rest reused."""
        from kbgrasp.evaluation.experiments import guarded_execute
        from kbgrasp.sim.scene import DEFAULT_PHYSICS

        physics = DEFAULT_PHYSICS if physics is None else physics
        keys = [trial_key(q, g, physics) for q, g in jobs]
        todo: dict[str, tuple] = {}
        for key, (q, g) in zip(keys, jobs):
            if key not in self.trials and key not in todo:
                todo[key] = (q, np.array(g, dtype=float), -1, physics, False)
        self.stats.reused += len(keys) - len(todo)
        work = list(todo.values())
        results = map(guarded_execute, work) if executor is None or len(work) < 2 else \
            executor.map(guarded_execute, work)
        for key, trial in zip(todo, results):
            self._store(key, CachedTrial.of(trial))
            self.stats.executed += 1
        return [self.trials[k] for k in keys]


class CachedReplayExecutor(Executor):
    """What :func:`kbgrasp.planner.replay.replay` maps its jobs over, answered from ``cache``.

    A replay that learns (the learning study's stream, the leave-one-knife-out validation)
    goes through the same :class:`TrialCache` as the frozen measurements, so a stopped study
    resumes without simulating again and an identical (query, grasp, physics) anywhere in
    the run is simulated once. Plain jobs are ``execute_grasp``'s arguments; an exploration
    job (``("explore", query, grasps, codes, physics, record)``) is resolved as
    :func:`kbgrasp.planner.replay.explore` would: every query's first choice is run (or
    looked up), then the next choice of each query that failed, and so on, so a query never
    executes one code twice and stops at its first success. Jobs that record or place the
    hand from a perceived pose are run by ``inner`` as they were (their outcome is not a
    function of the key alone).
    """

    def __init__(self, cache: TrialCache, inner: Executor | None = None) -> None:
        self.cache, self.inner = cache, inner

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Any:  # pragma: no cover - map only
        raise NotImplementedError("CachedReplayExecutor answers replay's map only")

    def map(self, fn: Callable, *iterables: Iterable, timeout: float | None = None, chunksize: int = 1) -> list:
        (jobs,) = iterables
        jobs = list(jobs)
        if any(self._special(j) for j in jobs):
            return list(map(fn, jobs) if self.inner is None else self.inner.map(fn, jobs))
        plans = [(j[1], list(j[2]), list(j[3]), j[4]) if j[0] == "explore" else (j[0], [j[1]], [j[2]], j[3])
                 for j in jobs]
        for _, _, codes, _ in plans:
            if len(set(codes)) != len(codes):
                raise ValueError(f"exploration would execute a code twice: {codes}")
        done: dict[int, Any] = {}
        attempt = 0
        while len(done) < len(plans):
            live = [i for i in range(len(plans)) if i not in done]
            by_physics: dict[Any, list[int]] = {}
            for i in live:
                by_physics.setdefault(plans[i][3], []).append(i)
            for physics, idx in by_physics.items():
                outs = self.cache.run([(plans[i][0], plans[i][1][attempt]) for i in idx], physics, self.inner)
                for i, o in zip(idx, outs):
                    q, grasps, codes, _ = plans[i]
                    if o.success or attempt + 1 == len(grasps):
                        done[i] = _replay_trial(q, grasps[attempt], codes[attempt], physics, o,
                                                tuple(codes[:attempt + 1]) if jobs[i][0] == "explore" else ())
            attempt += 1
        return [done[i] for i in range(len(plans))]

    @staticmethod
    def _special(job: tuple) -> bool:
        """A job that records, or places the hand from a perceived pose."""
        if job and job[0] == "explore":
            return bool(job[5]) or len(job) > 6
        return bool(job[4]) or len(job) > 5

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        return None


def _replay_trial(query: Any, grasp: np.ndarray, code: Any, physics: Any, o: CachedTrial, tried: tuple) -> Any:
    """The :class:`~kbgrasp.planner.replay.ReplayTrial` a cached outcome stands for (no log)."""
    from kbgrasp.knowledge.collection import candidate_psi
    from kbgrasp.planner.replay import ReplayTrial
    from kbgrasp.sim.execution import TrialResult

    g = None if o.measured_grasp is None else np.array(o.measured_grasp, dtype=float)
    result = TrialResult(o.success, "done" if o.success else str(o.stage), "" if o.success else str(o.reason), {}, {},
                         0.0, o.wall_time, o.step_time, g)
    psi = candidate_psi(query.slot, g) if o.success and g is not None else None
    return ReplayTrial(query, code, np.asarray(grasp, dtype=float), result, psi, None, physics, tried=tried)


@dataclass
class Cost:
    """Wall time x the bare arm's steps/s measured in the same run (the cost unit of the project)."""

    started: float
    bare_arm_steps_per_s: float

    @classmethod
    def start(cls) -> Cost:
        from kbgrasp.robot.yardstick import bare_arm_steps_per_second

        return cls(time.perf_counter(), bare_arm_steps_per_second())

    def done(self) -> dict[str, float]:
        from kbgrasp.robot.yardstick import bare_arm_steps_per_second

        wall = time.perf_counter() - self.started
        after = bare_arm_steps_per_second()
        bare = min(self.bare_arm_steps_per_s, after)
        # At the lower of the two yardsticks, and at their mean (as the demo costs itself).
        return {"wall_s": wall, "bare_arm_steps_per_s": bare, "bare_arm_steps_per_s_before_after":
                [self.bare_arm_steps_per_s, after], "bare_arm_step_equivalents": wall * bare,
                "bare_arm_step_equivalents_mean_yardstick": wall * (self.bare_arm_steps_per_s + after) / 2}
