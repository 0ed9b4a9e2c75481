"""A small step runner with content-digest caching, resume and parallel jobs.

A :class:`Step` names a function (``"module:function"``, called as ``function(out_dir, **kwargs)``
and returning a JSON-able dict) and the steps it depends on. Its **digest** is a SHA-256 of its
function, keyword arguments, the digests of its dependencies and :data:`PIPELINE_VERSION`; a step
whose folder holds ``result.json`` with the same digest is skipped ("cached"). A step's
``result.json`` is written last and atomically, so an interrupted run leaves no result for the
step it was in, and the next run redoes exactly that step and those after it ("resume").
``force`` names steps (or prefixes, e.g. ``smp``) to redo regardless. A step that runs longer than
``heartbeat_after`` seconds logs ``step NAME: running, 40 s`` every ``heartbeat_every`` seconds, from a
thread of the parent process (so also for steps in worker processes).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

from pe_game.atomic import write_json_atomic

#: Bump to invalidate every cached step (e.g. when result formats change).
PIPELINE_VERSION = "1"


@dataclass(frozen=True)
class Step:
    """One unit of work: ``func`` is ``"module:function"``; ``kwargs`` must be JSON-able."""

    name: str
    func: str
    kwargs: dict = field(default_factory=dict)
    deps: tuple[str, ...] = ()


def _call(func: str, out_dir: str, kwargs: dict) -> dict:
    module, _, name = func.partition(":")
    fn = getattr(importlib.import_module(module), name)
    return fn(Path(out_dir), **kwargs)


class Pipeline:
    """Runs steps in dependency order under ``root/steps/<name>``, logging to ``root/pipeline.log``."""

    def __init__(self, root: Path, force: tuple[str, ...] = (), jobs: int = 1,
                 log: Callable[[str], None] | None = None, heartbeat_after: float = 10.0,
                 heartbeat_every: float = 30.0):
        self.root = Path(root)
        self.heartbeat_after = float(heartbeat_after)
        self.heartbeat_every = float(heartbeat_every)
        self._started: dict[str, float] = {}  # running step -> start (perf_counter)
        self._lock = threading.Lock()
        self.force = tuple(force)
        self.jobs = max(1, int(jobs))
        self.digests: dict[str, str] = {}
        self.results: dict[str, dict] = {}
        self.status: dict[str, str] = {}
        self._log_fn = log or print

    def log(self, message: str) -> None:
        with self._lock:
            self.root.mkdir(parents=True, exist_ok=True)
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

    def run(self, steps: list[Step]) -> dict[str, dict]:
        """Run (or skip) every step; returns the results by step name."""
        by_name = {s.name: s for s in steps}
        for s in steps:
            for d in s.deps:
                if d not in by_name:
                    raise ValueError(f"step {s.name!r} depends on unknown step {d!r}")
        pending = [s for s in steps if s.name not in self.results]  # done earlier in this run
        running: dict = {}
        pool = ProcessPoolExecutor(self.jobs) if self.jobs > 1 else None
        stop = threading.Event()
        threading.Thread(target=self._heartbeat, args=(stop,), daemon=True).start()
        try:
            while pending or running:
                ready = [s for s in pending if all(d in self.results for d in s.deps)]
                for step in ready:
                    if pool is not None and len(running) >= self.jobs:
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
                    self._started[step.name] = time.perf_counter()
                    if pool is None:
                        t0 = time.perf_counter()
                        result = _call(step.func, str(folder), step.kwargs)
                        self._finish(step, digest, result, time.perf_counter() - t0)
                    else:
                        running[pool.submit(_call, step.func, str(folder), step.kwargs)] = (step, digest, time.perf_counter())
                if running:
                    done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    for fut in done:
                        step, digest, t0 = running.pop(fut)
                        self._finish(step, digest, fut.result(), time.perf_counter() - t0)
                elif pending and not ready:
                    raise ValueError(f"steps {[s.name for s in pending]} wait on steps that never ran")
        finally:
            stop.set()
            self._started.clear()
            if pool is not None:
                pool.shutdown(cancel_futures=True)
        return self.results

    def _finish(self, step: Step, digest: str, result: dict, seconds: float) -> None:
        self._started.pop(step.name, None)
        result = dict(result)
        result.setdefault("step_seconds", round(seconds, 3))
        write_json_atomic(self.folder(step.name) / "result.json", {"digest": digest, "result": result})
        self.results[step.name] = result
        self.status[step.name] = "ran"
        self.log(f"step {step.name}: done in {seconds:.1f} s")
