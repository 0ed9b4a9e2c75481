"""A small step runner with content-digest caching, resume, and a pluggable executor.

A :class:`Step` names a function (``"module:function"``, called as ``function(out_dir, **kwargs)``
and returning a JSON-able dict) and the steps it depends on. Its **digest** is a SHA-256 of its
function, keyword arguments, the digests of its dependencies and :data:`PIPELINE_VERSION`; a step
whose folder holds ``result.json`` with the same digest is skipped ("cached"). A step's
``result.json`` is written last and atomically, so an interrupted run leaves no result for the
step it was in, and the next run redoes exactly that step and those after it ("resume").
``force`` names steps (or prefixes, e.g. ``smp``) to redo regardless. A step that runs longer than
``heartbeat_after`` seconds logs ``step NAME: running, 40 s`` every ``heartbeat_every`` seconds, from a
thread of the driver (so also for steps in worker processes or on Ray nodes).

Steps run on an executor (:mod:`learners.executors`: ``inline``, ``processes``, ``ray``); the
results do not depend on which. A step reads only its keyword arguments and its dependencies'
step folders, and writes only into its own folder (and caches outside the run folder). Each
"done" line counts the steps ``done / running / pending`` of the run. A step that raises fails the
run with :class:`StepFailed` naming it, once the steps still running have finished (and are
cached). One driver at a time: ``pipeline.lock`` in the run folder is held (``flock``) from the
first log line or run until :meth:`Pipeline.close`, a failed run, or the driver's exit; a second
driver on the folder is refused with :class:`RunFolderLocked` before it writes anything.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from learners.executors import Executor, StepFailed, local_executor
from pe_game.atomic import write_json_atomic

#: Bump to invalidate every cached step (e.g. when result formats change).
PIPELINE_VERSION = "1"
__all__ = ["LOCK_NAME", "PIPELINE_VERSION", "Pipeline", "RunFolderLocked", "RunLock", "Step", "StepFailed"]
#: The lock file in the run folder.
LOCK_NAME = "pipeline.lock"


@dataclass(frozen=True)
class Step:
    """One unit of work: ``func`` is ``"module:function"``; ``kwargs`` must be JSON-able. ``cpus``:
    the CPUs the step declares to Ray (``num_cpus``) and uses as torch threads there; not part of
    the digest."""

    name: str
    func: str
    kwargs: dict = field(default_factory=dict)
    deps: tuple[str, ...] = ()
    cpus: int = 1


class RunFolderLocked(ValueError):
    """Another driver holds the run folder's lock."""


class RunLock:
    """``flock`` on ``root/pipeline.lock``; the file names the holder (pid, host, start time)."""

    def __init__(self, root: Path):
        self.path = Path(root) / LOCK_NAME
        self._fh = None

    @property
    def held(self) -> bool:
        return self._fh is not None

    def acquire(self) -> None:
        if self._fh is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise RunFolderLocked(f"{self.path.parent}: another driver runs this folder ({holder}); "
                                  "wait for it to end or choose another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        fh.flush()
        self._fh = fh

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None


class Pipeline:
    """Runs steps in dependency order under ``root/steps/<name>``, logging to ``root/pipeline.log``.

    ``jobs``: a number of local processes (1: inline) or an :class:`~learners.executors.Executor`;
    an executor given here is started when needed and closed by whoever made it, one made from a
    number is closed at the end of each :meth:`run`."""

    def __init__(self, root: Path, force: tuple[str, ...] = (), jobs: int | Executor = 1,
                 log: Callable[[str], None] | None = None, heartbeat_after: float = 10.0,
                 heartbeat_every: float = 30.0):
        self.root = Path(root)
        self.heartbeat_after = float(heartbeat_after)
        self.heartbeat_every = float(heartbeat_every)
        self._started: dict[str, float] = {}  # running step -> start (perf_counter)
        self._lock = threading.Lock()
        self.force = tuple(force)
        self._own_executor = not isinstance(jobs, Executor)
        self.executor = local_executor(jobs) if self._own_executor else jobs
        self.jobs = jobs if self._own_executor else None
        self.digests: dict[str, str] = {}
        self.results: dict[str, dict] = {}
        self.status: dict[str, str] = {}
        self._log_fn = log or print
        self.run_lock = RunLock(self.root)

    def close(self) -> None:
        """Release the run folder's lock (and an executor this pipeline made)."""
        if self._own_executor:
            self.executor.close()
        self.run_lock.release()

    def __del__(self):
        lock = getattr(self, "run_lock", None)
        if lock is not None:
            lock.release()

    def log(self, message: str) -> None:
        self.run_lock.acquire()
        with self._lock:
            with open(self.root / "pipeline.log", "a") as fh:
                fh.write(message + "\n")
            self._log_fn(message)

    def _heartbeat(self, stop: threading.Event) -> None:
        """Log each step running longer than ``heartbeat_after`` s, then every ``heartbeat_every`` s."""
        beats: dict[str, int] = {}
        tick = max(0.01, min(self.heartbeat_after, self.heartbeat_every) / 4)
        while not stop.wait(tick):
            now = time.perf_counter()
            for name, t0 in list(self._started.items()):
                n = beats.get(name, 0)
                if now - t0 >= self.heartbeat_after + n * self.heartbeat_every and name in self._started:
                    beats[name] = n + 1
                    self.log(f"step {name}: running, {now - t0:.0f} s")

    def folder(self, name: str) -> Path:
        return self.root / "steps" / name

    def digest(self, step: Step) -> str:
        payload = {"func": step.func, "kwargs": step.kwargs, "deps": [self.digests[d] for d in step.deps],
                   "version": PIPELINE_VERSION}
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def _forced(self, name: str) -> bool:
        return any(name == f or name.startswith(f.rstrip("/") + "/") for f in self.force)

    def _cached(self, step: Step, digest: str) -> dict | None:
        path = self.folder(step.name) / "result.json"
        if self._forced(step.name) or not path.exists():
            return None
        try:
            saved = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        if saved.get("digest") != digest:
            return None
        return saved["result"]

    def check(self, steps: list[Step]) -> None:
        """Start the executor and refuse (:class:`~learners.executors.ExecutorError`, one line) a
        step that no worker could ever run, before anything is written into the run folder."""
        self.executor.start()
        for s in steps:
            self.executor.check_step(s.name, s.cpus)

    def run(self, steps: list[Step]) -> dict[str, dict]:
        """Run (or skip) every step; returns the results by step name, in the order of ``steps``
        (then those of earlier runs). Raises :class:`StepFailed` (after the running steps
        finished) when a step raised."""
        by_name = {s.name: s for s in steps}
        for s in steps:
            for d in s.deps:
                if d not in by_name:
                    raise ValueError(f"step {s.name!r} depends on unknown step {d!r}")
        self.run_lock.acquire()
        pending = [s for s in steps if s.name not in self.results]  # done earlier in this run
        stop = threading.Event()
        beat = threading.Thread(target=self._heartbeat, args=(stop,), daemon=True)
        ok = False
        try:
            self.executor.start()
            self.executor.bind(self.root)
            for s in pending:
                self.executor.check_step(s.name, s.cpus)
            beat.start()
            self._loop(steps, pending)
            ok = True
            # in the order of ``steps``, whichever executor finished them in whichever order
            order = [s.name for s in steps] + list(self.results)
            self.results = {n: self.results[n] for n in dict.fromkeys(order) if n in self.results}
        finally:
            stop.set()
            if beat.is_alive():
                beat.join()
            self._started.clear()
            if self._own_executor:
                self.executor.close()
            if not ok:
                self.run_lock.release()
        return self.results

    def _counts(self, steps: list[Step], running: dict) -> str:
        done = sum(s.name in self.results for s in steps)
        return f"[{done} done, {len(running)} running, {len(steps) - done - len(running)} pending]"

    def _submit_ready(self, steps: list[Step], pending: list[Step], running: dict) -> list[Step]:
        """Start (or take from the cache) every ready step the executor has room for."""
        ready = [s for s in pending if all(d in self.results for d in s.deps)]
        for step in ready:
            if not self.executor.can_take(step.cpus, [s.cpus for s, _ in running.values()]):
                break
            pending.remove(step)
            digest = self.digest(step)
            self.digests[step.name] = digest
            cached = self._cached(step, digest)
            if cached is not None:
                self.results[step.name] = cached
                self.status[step.name] = "cached"
                self.log(f"step {step.name}: cached (skipped)")
                continue
            folder = self.folder(step.name)
            folder.mkdir(parents=True, exist_ok=True)
            self.log(f"step {step.name}: running")
            t0 = self._started[step.name] = time.perf_counter()
            deps = {d: self.folder(d) for d in step.deps}
            handle = self.executor.submit(step.name, step.func, folder, step.kwargs, step.cpus, deps)
            running[handle] = (step, (digest, t0))
        return ready

    def _loop(self, steps: list[Step], pending: list[Step]) -> None:
        running: dict = {}
        failure: StepFailed | None = None
        try:
            while (pending and failure is None) or running:
                ready = self._submit_ready(steps, pending, running) if failure is None else []
                if running:
                    for handle in self.executor.wait(list(running), timeout=1.0):
                        step, (digest, t0) = running.pop(handle)
                        try:
                            outcome = self.executor.outcome(handle)
                        except Exception as exc:  # the step's own error: named, raised once the rest ended
                            self._started.pop(step.name, None)
                            self.status[step.name] = "failed"
                            self.log(f"step {step.name}: failed ({type(exc).__name__}: {exc}) {self._counts(steps, running)}")
                            if failure is None:
                                failure = StepFailed(step.name, exc)
                                failure.__cause__ = exc
                            continue
                        where = self._finish(step, digest, outcome, time.perf_counter() - t0)
                        self.log(f"step {step.name}: done in {outcome.seconds:.1f} s{where} "
                                 f"{self._counts(steps, running)}")
                elif pending and not ready and failure is None:
                    raise ValueError(f"steps {[s.name for s in pending]} wait on steps that never ran")
                elif ready and failure is None:  # no room (a Ray cluster lost nodes): wait for room
                    self.executor.check_step(ready[0].name, ready[0].cpus)
                    time.sleep(0.5)
        except BaseException:
            self.executor.cancel(list(running))
            raise
        if failure is not None:
            raise failure

    def _finish(self, step: Step, digest: str, outcome, wall: float) -> str:
        """Record a finished step; returns where it ran and its overhead, for the log ("" locally)."""
        self._started.pop(step.name, None)
        result = dict(outcome.result)
        result.setdefault("step_seconds", round(outcome.seconds, 3))
        write_json_atomic(self.folder(step.name) / "result.json", {"digest": digest, "result": result})
        self.results[step.name] = result
        self.status[step.name] = "ran"
        return f" on {outcome.where}, {wall - outcome.seconds:+.2f} s start and transfer" if outcome.where else ""
