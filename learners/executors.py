"""Where the steps of a :class:`learners.reproduce.pipeline.Pipeline` run: ``inline``, ``processes``, ``ray``.

An executor runs one step call ``function(out_dir, **kwargs)`` (``func`` is ``"module:function"``)
and hands back an :class:`Outcome`. The pipeline asks :meth:`Executor.can_take` before each
submission, :meth:`Executor.submit` returns a handle, :meth:`Executor.wait` returns the finished
handles, :meth:`Executor.outcome` the outcome of one (or raises the step's exception).

* :class:`InlineExecutor` runs each step in the driver process, one at a time.
* :class:`ProcessExecutor` runs up to ``jobs`` steps in local worker processes (``--jobs N``).
* :class:`RayExecutor` runs each step as a Ray task (``--ray``, ``--ray ADDRESS``, ``--ray auto``)
  declaring ``num_cpus`` = the step's ``cpus``; the task sets torch's threads and
  ``OMP_NUM_THREADS`` to match. A task lost with its worker or node is retried
  (``max_retries``, default 3); a step that raises is not retried.

**Where a Ray step's files go.** A Ray task never writes into the driver's run folder. It runs in
a scratch folder of its own node laid out like the run folder (``SCRATCH/steps/NAME``), with its
dependencies' step folders unpacked there from the object store; every path under the driver's
run folder in its keyword arguments is rewritten to the scratch folder, every scratch path in its
result back to the run folder. It returns its folder's files as bytes and the driver writes them
into ``steps/NAME`` (each file atomically, then ``result.json`` last). So a run works the same
whether or not the nodes share a file system, needs no storage to configure, and the step results
(paths included) are those of the inline executor. The cost is one transfer of each step folder
through Ray's object store (kilobytes to a few megabytes per step here).
"""

from __future__ import annotations

import importlib
import os
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

#: How often a lost Ray task (worker or node died) is started again before the run fails.
RAY_MAX_RETRIES = 3
#: The line printed when ``--ray`` is asked for and Ray is not installed.
RAY_MISSING = 'Ray is not installed: pip install -e ".[ray]" (or pip install "ray==2.58.0")'


class ExecutorError(ValueError):
    """An executor cannot be set up (Ray missing, an address that does not answer, too few CPUs)."""


class StepFailed(RuntimeError):
    """A step raised; the message names the step and its error (the error is ``__cause__``)."""

    def __init__(self, step: str, error: BaseException):
        super().__init__(f"step {step} failed: {type(error).__name__}: {error}")
        self.step = step


@dataclass(frozen=True)
class Outcome:
    """A finished step: its result, the seconds its function ran, and where it ran ("" locally)."""

    result: dict
    seconds: float
    where: str = ""


def call_step(func: str, out_dir: str, kwargs: dict) -> dict:
    """Import ``func`` (``"module:function"``) and call it as ``function(Path(out_dir), **kwargs)``."""
    module, _, name = func.partition(":")
    fn = getattr(importlib.import_module(module), name)
    return fn(Path(out_dir), **kwargs)


def _timed_call(func: str, out_dir: str, kwargs: dict) -> tuple[dict, float]:
    t0 = time.perf_counter()
    result = call_step(func, out_dir, kwargs)
    return result, time.perf_counter() - t0


class Executor:
    """The interface; see the module docstring."""

    name = "executor"

    def start(self) -> None:
        """Connect or start workers (raises :class:`ExecutorError` with one line)."""

    def can_take(self, cpus: int, running: list[int]) -> bool:
        """Whether a step needing ``cpus`` may start while steps needing ``running`` CPUs run."""
        return not running

    def check_step(self, name: str, cpus: int) -> None:
        """Refuse (:class:`ExecutorError`) a step that no worker could ever run."""

    def bind(self, root: Path) -> None:
        """The driver's run folder (an executor whose steps run elsewhere maps its paths)."""

    def submit(self, name: str, func: str, folder: Path, kwargs: dict, cpus: int, deps: dict[str, Path]):
        raise NotImplementedError

    def wait(self, handles: list, timeout: float) -> list:
        """The handles among ``handles`` that finished, waiting up to ``timeout`` s for one."""
        raise NotImplementedError

    def outcome(self, handle) -> Outcome:
        """The outcome of a finished handle; raises the step's own exception if it raised."""
        raise NotImplementedError

    def cancel(self, handles: list) -> None:
        """Stop the given running steps where the executor can (a Ctrl-C)."""

    def close(self) -> None:
        """Release the workers (idempotent)."""

    def describe(self) -> str:
        return self.name


class _Done:
    """A handle of a step that already ran: its outcome or its exception."""

    def __init__(self, outcome: Outcome | None = None, error: BaseException | None = None):
        self.value, self.error = outcome, error


class InlineExecutor(Executor):
    """Each step runs in the driver process when it is submitted."""

    name = "inline"

    def submit(self, name, func, folder, kwargs, cpus, deps):
        try:
            result, seconds = _timed_call(func, str(folder), kwargs)
        except Exception as exc:  # handed to the pipeline, which names the step
            return _Done(error=exc)
        return _Done(Outcome(result, seconds))

    def wait(self, handles, timeout):
        return list(handles)

    def outcome(self, handle):
        if handle.error is not None:
            raise handle.error
        return handle.value


class ProcessExecutor(Executor):
    """Up to ``jobs`` steps at once in local worker processes (today's ``--jobs N``)."""

    name = "processes"

    def __init__(self, jobs: int):
        self.jobs = max(1, int(jobs))
        self._pool: ProcessPoolExecutor | None = None

    def start(self):
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.jobs)

    def can_take(self, cpus, running):
        return len(running) < self.jobs

    def submit(self, name, func, folder, kwargs, cpus, deps):
        return self._pool.submit(_timed_call, func, str(folder), kwargs)

    def wait(self, handles, timeout):
        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def outcome(self, handle):
        result, seconds = handle.result()
        return Outcome(result, seconds)

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def describe(self):
        return f"processes ({self.jobs})"


def local_executor(jobs: int) -> Executor:
    """``inline`` for one job, else ``processes``."""
    return InlineExecutor() if int(jobs) <= 1 else ProcessExecutor(jobs)


# -- Ray -----------------------------------------------------------------------------------------


def _is_debris(name: str) -> bool:
    return name.startswith(".") and name.endswith(".tmp")


def pack_folder(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative POSIX path -> bytes), atomic-write debris left out."""
    folder = Path(folder)
    files = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not _is_debris(path.name):
            files[path.relative_to(folder).as_posix()] = path.read_bytes()
    return files


def unpack_folder(folder: Path, files: dict[str, bytes]) -> None:
    """Write ``files`` (from :func:`pack_folder`) under ``folder``, each atomically."""
    from pe_game.atomic import write_bytes_atomic

    for rel, data in files.items():
        target = Path(folder) / rel
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise ExecutorError(f"step file {rel!r}: not a path inside the step folder")
        write_bytes_atomic(target, data)


def rewrite_paths(value, old: str, new: str):
    """``value`` (JSON-able) with every string equal to ``old`` or starting with ``old + "/"``
    rewritten to start with ``new`` instead."""
    if isinstance(value, str):
        if value == old or value.startswith(old + "/"):
            return new + value[len(old):]
        return value
    if isinstance(value, dict):
        return {k: rewrite_paths(v, old, new) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(rewrite_paths(v, old, new) for v in value)
    return value


def _node_name() -> str:
    """``HOST node ID8`` inside a Ray task (several nodes may share a host), else the host name."""
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():  # never starts or joins Ray itself
        return f"{socket.gethostname()} node {ray.get_runtime_context().get_node_id()[:8]}"
    return socket.gethostname()


def run_packed_step(spec: dict, *dep_files: dict[str, bytes]) -> dict:
    """The body of a Ray step task (see the module docstring): unpack the dependencies into a
    scratch run folder, run the step there, and return ``{"result", "files", "seconds", "node"}``."""
    cpus = int(spec["cpus"])
    os.environ["OMP_NUM_THREADS"] = str(cpus)
    scratch = Path(tempfile.mkdtemp(prefix="pe-game-step-")).resolve()
    try:
        for dep, files in zip(spec["deps"], dep_files, strict=True):
            unpack_folder(scratch / "steps" / dep, files)
        folder = scratch / "steps" / spec["name"]
        folder.mkdir(parents=True, exist_ok=True)
        kwargs = rewrite_paths(spec["kwargs"], spec["root"], str(scratch))
        try:
            import torch

            torch.set_num_threads(cpus)
        except ImportError:
            pass
        result, seconds = _timed_call(spec["func"], str(folder), kwargs)
        return {"result": rewrite_paths(result, str(scratch), spec["root"]), "files": pack_folder(folder),
                "seconds": seconds, "node": _node_name()}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


#: An HTTP/2 client's opening (preface and an empty SETTINGS frame): Ray's GCS and Ray Client
#: servers speak gRPC, so they answer it with a SETTINGS frame of their own.
_HTTP2_OPENING = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])


def _answers_http2(sock: socket.socket) -> bool:
    """Whether the server on ``sock`` answers an HTTP/2 opening with a SETTINGS frame (within the
    socket's timeout)."""
    try:
        sock.sendall(_HTTP2_OPENING)
        head = b""
        while len(head) < 9:
            chunk = sock.recv(9 - len(head))
            if not chunk:
                return False
            head += chunk
    except OSError:
        return False
    return head[3] == 4


def _check_reachable(address: str) -> None:
    """A one-line :class:`ExecutorError` unless a gRPC server (as Ray's is) answers at ``HOST:PORT``:
    nothing listening, no answer within 5 s, or a server of another kind there (e.g. the
    dashboard's HTTP port, where joining would wait for ever)."""
    target = address.split("://", 1)[-1]
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise ExecutorError(f"--ray {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    try:
        sock = socket.create_connection((host, int(port)), timeout=5)
    except OSError as exc:
        raise ExecutorError(f"--ray {address!r}: no Ray cluster answers there ({exc.strerror or exc})") from None
    with sock:
        if not _answers_http2(sock):
            raise ExecutorError(f"--ray {address!r}: a server answers there, but not Ray's (give the head's "
                                "address as 'ray start --head' prints it, e.g. HEAD_IP:6379)")


@contextmanager
def _held_stderr(hold: bool) -> Iterator[None]:
    """While joining a cluster, Ray's C++ client writes a line to the process' stderr (file
    descriptor 2) per failed try, e.g. for a port where something else than Ray answers; hold
    those lines back so that a failure stays one line (they are dropped)."""
    if not hold:
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as held:
            os.dup2(held.fileno(), 2)
            try:
                yield
            finally:
                sys.stderr.flush()
                os.dup2(saved, 2)
    finally:
        os.close(saved)


class RayExecutor(Executor):
    """Steps as Ray tasks. ``address``: None starts a Ray instance on this machine (unless
    ``RAY_ADDRESS`` names a cluster), ``"auto"`` joins the cluster running on this machine,
    ``HOST:PORT`` (or ``ray://HOST:PORT``) joins that cluster. ``ray.shutdown()`` at :meth:`close`."""

    name = "ray"

    def __init__(self, address: str | None = None, max_retries: int = RAY_MAX_RETRIES):
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self.max_retries = int(max_retries)
        self._ray = None
        self._remote = None
        self._dep_refs: dict[str, object] = {}
        self._root: Path | None = None
        self._specs: dict = {}

    def start(self):
        if self._ray is not None:
            return
        if self.address not in (None, "auto", "local"):
            _check_reachable(self.address)
        try:
            import ray
        except ImportError:
            raise ExecutorError(RAY_MISSING) from None
        local = self.address in (None, "local")
        extra = {"include_dashboard": False} if local else {}
        try:
            with _held_stderr(not local):
                ray.init(address="local" if local else self.address, log_to_driver=False,
                         logging_level="warning", **extra)
        except (ConnectionError, RuntimeError) as exc:
            shown = self.address or "local"
            raise ExecutorError(f"--ray {shown}: cannot join a Ray cluster ({str(exc).splitlines()[0]})") from None
        self._ray = ray
        self._remote = ray.remote(run_packed_step)

    def _node_cpus(self) -> list[float]:
        return [n["Resources"].get("CPU", 0.0) for n in self._ray.nodes() if n.get("Alive")]

    def check_step(self, name, cpus):
        largest = max(self._node_cpus(), default=0.0)
        if cpus > largest:
            raise ExecutorError(f"step {name}: needs num_cpus={cpus}, but the largest node of the Ray "
                                f"cluster has {largest:g} CPUs")

    def can_take(self, cpus, running):
        return sum(running) + cpus <= sum(self._node_cpus())

    def bind(self, root: Path) -> None:
        """The driver's run folder, whose paths the tasks rewrite."""
        self._root = Path(root).resolve()

    def _dep_ref(self, dep: str, folder: Path):
        if dep not in self._dep_refs:
            self._dep_refs[dep] = self._ray.put(pack_folder(folder))
        return self._dep_refs[dep]

    def submit(self, name, func, folder, kwargs, cpus, deps):
        spec = {"name": name, "func": func, "kwargs": kwargs, "cpus": cpus, "root": str(self._root),
                "deps": list(deps)}
        refs = [self._dep_ref(d, f) for d, f in deps.items()]
        task = self._remote.options(num_cpus=cpus, max_retries=self.max_retries, retry_exceptions=False,
                                    name=f"step {name}")
        handle = task.remote(spec, *refs)
        self._specs[handle] = folder
        return handle

    def wait(self, handles, timeout):
        done, _ = self._ray.wait(handles, num_returns=1, timeout=timeout)
        return done

    def outcome(self, handle):
        from ray.exceptions import RayTaskError

        folder = self._specs.pop(handle)
        try:
            out = self._ray.get(handle)
        except RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            raise (cause if isinstance(cause, BaseException) else exc) from None
        unpack_folder(folder, out["files"])
        return Outcome(out["result"], out["seconds"], out["node"])

    def cancel(self, handles):
        for h in handles:
            self._ray.cancel(h, force=True)

    def close(self):
        if self._ray is not None:
            self._ray.shutdown()
            self._ray = None
        self._dep_refs.clear()

    def describe(self):
        return f"ray ({self.address or 'local'}, {sum(self._node_cpus()):g} CPUs)" if self._ray else "ray"


def add_executor_arguments(parser) -> None:
    """``--jobs N`` and ``--ray [ADDRESS]`` (they exclude each other)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--jobs", type=int, default=1, metavar="N",
                       help="steps run in N parallel local processes (default 1: one after the other)")
    group.add_argument("--ray", metavar="ADDRESS", nargs="?", const="", default=None,
                       help="run each step as a Ray task. Alone: on the cluster in $RAY_ADDRESS, else on a "
                       "Ray instance started on this machine for the run; 'auto': the cluster running "
                       "here; HOST:PORT: that cluster (needs the [ray] extra)")


def executor_from_args(args) -> Executor:
    """The executor the flags of :func:`add_executor_arguments` ask for (not started)."""
    if getattr(args, "ray", None) is not None:
        return RayExecutor(args.ray or None)
    if args.jobs < 1:
        raise ExecutorError(f"--jobs {args.jobs}: must be >= 1")
    return local_executor(args.jobs)


class RunFailed(ValueError):
    """A step of a run raised (one line: the step, its error, and that the run resumes)."""


@contextmanager
def run_failures() -> Iterator[None]:
    """Turn a pipeline's ``StepFailed`` into one :class:`RunFailed` line for the command line
    (``pe-game --debug`` still shows the step's traceback)."""
    try:
        yield
    except StepFailed as exc:
        raise RunFailed(f"{exc}; the finished steps are cached: run the same command again to resume") from exc
