"""Atomic writes: a temporary file (or folder) beside the target, renamed into place on success.

A reader never sees a half-written file; a failed write leaves the old file (or none) and no
temporary behind. Every writer of results, checkpoints, caches and figures goes through here.

Temporaries are hidden and carry their writer: ``.NAME.HOST-PID.RANDOM.tmp``. A process killed
outright (SIGKILL, power loss) leaves one behind; the next atomic write into the same folder
removes it (:func:`remove_debris`) once its writer is gone.

A report folder (:func:`atomic_folder`) is written whole in a temporary folder and then renamed
into place, so a killed re-run never mixes old figures with a new ``report.json``. It replaces
only a folder that is missing, empty, or an earlier report (it holds :data:`REPORT_MARKER`, or
only the files an earlier version's reports held).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: The file that marks a folder as a pe-game report folder, which a later report may replace.
REPORT_MARKER = ".pe-game-report"
#: Debris of another host is removed only when it is older than this (seconds).
FOREIGN_DEBRIS_AGE_S = 86_400.0
_DEBRIS = re.compile(r"^\..+\.(?P<host>[A-Za-z0-9_-]*)-(?P<pid>\d+)\.[^.]+\.tmp$")


class FolderInUse(ValueError):
    """A report would replace a folder holding files that pe-game did not write."""


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname())[:40]


def _prefix(name: str) -> str:
    return f".{name}.{_host()}-{os.getpid()}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def remove_debris(folder: str | Path) -> int:
    """Remove the temporaries that killed writers left in ``folder``: this host's whose process is
    gone, another host's after :data:`FOREIGN_DEBRIS_AGE_S`. Returns how many went; never raises."""
    gone = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        match = _DEBRIS.match(entry.name)
        if match is None:
            continue
        try:
            if match["host"] == _host():
                stale = not _alive(int(match["pid"]))
            else:
                stale = time.time() - entry.stat(follow_symlinks=False).st_mtime > FOREIGN_DEBRIS_AGE_S
            if stale:
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path)
                else:
                    os.unlink(entry.path)
                gone += 1
        except OSError:
            continue
    return gone


@contextmanager
def atomic_file(path: str | Path, mode: str = "w", **open_kwargs) -> Iterator:
    """``with atomic_file(path, "wb") as fh: ...``: ``fh`` writes a temporary file that replaces
    ``path`` when the block ends without an exception (parent folders are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_debris(path.parent)
    fd, tmp = tempfile.mkstemp(prefix=_prefix(path.name), suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; the result gets the usual mode
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write text to ``path`` atomically."""
    with atomic_file(path, "w") as fh:
        fh.write(text)
    return Path(path)


def write_json_atomic(path: str | Path, data) -> Path:
    """Write JSON (sorted keys, two-space indent, final newline) to ``path`` atomically."""
    return write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write bytes to ``path`` atomically."""
    with atomic_file(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def save_figure_atomic(fig, path: str | Path, **savefig_kwargs) -> Path:
    """``fig.savefig`` to ``path`` atomically; the format follows the suffix (default PNG)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    with atomic_file(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **savefig_kwargs)
    return Path(path)


#: Names the reports of pe-game versions without :data:`REPORT_MARKER` wrote; a folder holding
#: only these (and folders of them) is an earlier report too.
_OLD_REPORT_FILE = re.compile(r"^((report|comparison|exploit|offsets)\.(json|md|html|npz)|trajectories\.npz|.+\.png)$")


def _earlier_report(path: Path) -> bool:
    names = [p for p in path.iterdir()]
    if any(p.name == REPORT_MARKER for p in names):
        return True
    return bool(names) and all(
        _earlier_report(p) if p.is_dir() and not p.is_symlink() else bool(_OLD_REPORT_FILE.match(p.name))
        for p in names
    )


def check_replaceable(path: str | Path) -> None:
    """A report may go to ``path``: it is missing, an empty folder or an earlier report folder;
    else :class:`FolderInUse` naming a few of the files it holds."""
    path = Path(path)
    if not path.exists():
        return
    if not path.is_dir():
        raise FolderInUse(f"{path} is a file, not a folder; choose another output folder")
    held = sorted(p.name for p in path.iterdir())
    if held and not _earlier_report(path):
        shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
        raise FolderInUse(
            f"{path} holds files pe-game did not write ({shown}); choose a new or empty output folder"
        )


@contextmanager
def atomic_folder(path: str | Path) -> Iterator[Path]:
    """``with atomic_folder(out) as stage: ...``: write a report's files into ``stage``; when the
    block ends without an exception the whole folder replaces ``out`` (see the module docstring).
    Refused up front (:class:`FolderInUse`) when ``out`` holds files of something else."""
    path = Path(path)
    check_replaceable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_debris(path.parent)
    stage = Path(tempfile.mkdtemp(prefix=_prefix(path.name), suffix=".tmp", dir=path.parent))
    try:
        os.chmod(stage, 0o777 & ~_umask())
        yield stage
        (stage / REPORT_MARKER).write_text("written by pe-game; a later report replaces this folder whole\n")
        check_replaceable(path)
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=_prefix(path.name), suffix=".tmp", dir=path.parent))
            os.replace(path, old / path.name)
        os.replace(stage, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
