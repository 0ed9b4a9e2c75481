"""Run the attack corpus (``tests/attacks/*.toml``) and count, by class, the cases handled.

A case file holds ``class = "NAME"`` and ``[[case]]`` tables::

    [[case]]
    id = "map-name-traversal"          # unique over the corpus
    argv = ["maps", "m.toml"]          # the command line after ``pe-game``
    files = { "m.toml" = "..." }       # text files written first (paths relative to the work folder)
    binary = { "c.safetensors" = "..." }   # bytes, base64
    setup = [["solve", "env1"]]        # commands run first, each must exit 0
    edit = [{ file = "r/state.safetensors", op = "truncate", size = 100 }]  # after setup
    env = { PE_GAME_MAX_MEMORY = "1K" }    # environment of the case
    expect = "error"                   # or "ok"
    contains = ["field 'name'"]        # error: stderr must hold each; ok: stdout must
    outputs = ["runs/x/report.json"]   # ok: files that must exist afterwards
    xfail = "why"                      # a known failure outside this corpus' fixes
    address_space = 2                  # GiB more address space the command may take (default 4)
    seconds = 3                        # longest the command may run (default 20)
    skip = "why"                       # a known failure that would take the test process down: not
                                       # run, counted as not handled

``expect = "error"``: exit code not 0, stderr one line starting ``pe-game: error:`` (or argparse's
usage lines, then ``pe-game CMD: error: ...``, exit code 2), no ``Traceback``, and each ``contains``
text in that line. ``expect = "ok"``: exit code 0 and each
``contains`` text in stdout. Edits: ``truncate`` (to ``size`` bytes), ``replace`` (bytes
``old`` -> ``new``, text), ``append`` (text ``data``), ``write`` (text ``data`` or base64 ``b64``),
``remove``, ``mkdir`` (the file becomes a folder), ``json`` (a JSON file: a dotted ``key`` set to
``value``, or ``drop = true``), and on safetensors files ``st_json`` (the same on its JSON metadata, or
``raw`` text), ``st_fill`` (a ``tensor``'s float32 values set to ``value``), ``st_drop``, ``st_rename``.

Usage: ``python tools/attack_count.py [--json] [--only CLASS] [CASE_FILE ...]``; prints
``CLASS: N tried, N handled`` per class and a total (exit code 1 when a case is not handled).
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import json
import os
import re
import signal
import struct
import sys
import tempfile
import tomllib
import traceback
from pathlib import Path

CORPUS = Path(__file__).resolve().parents[1] / "tests" / "attacks"
CASE_KEYS = {"id", "argv", "files", "binary", "setup", "edit", "env", "expect", "contains", "outputs", "xfail",
             "class", "address_space", "seconds", "skip"}
#: Every case runs with ``PE_GAME_MAX_MEMORY`` at this value (unless its ``env`` says otherwise), so
#: that the size guards answer alike on every machine ...
MEMORY_ENV, DEFAULT_MEMORY = "PE_GAME_MAX_MEMORY", "2G"
#: ... and under an address-space cap this many GiB above the process' size, so that a missing
#: guard fails the case (MemoryError) instead of exhausting the machine.
DEFAULT_ADDRESS_SPACE = 4


class CorpusError(ValueError):
    """A case file of the corpus is malformed."""


def load_cases(paths: list[Path] | None = None) -> list[dict]:
    """Every case of the given case files (default: all of :data:`CORPUS`), each with its ``class``."""
    cases, seen = [], set()
    for path in sorted(paths or CORPUS.glob("*.toml")):
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise CorpusError(f"{path}: unreadable case file ({exc})") from None
        for case in data.get("case", []):
            extra = sorted(set(case) - CASE_KEYS)
            if extra or "id" not in case or "argv" not in case or case.get("expect") not in ("ok", "error"):
                raise CorpusError(f"{path}: case {case.get('id')!r}: needs id, argv, expect ok|error (extra {extra})")
            if case["id"] in seen:
                raise CorpusError(f"{path}: case id {case['id']!r} used twice")
            seen.add(case["id"])
            cases.append({"class": data.get("class", Path(path).stem), **case})
    return cases


class CaseTimeout(BaseException):
    """A case ran past :data:`CASE_SECONDS` (a BaseException: the command line catches no such thing)."""


#: Longest a command of a case may run (wall-clock seconds) before it counts as not handled.
CASE_SECONDS = 20


def _alarm(signum, frame):
    raise CaseTimeout


def _call(argv: list[str], seconds: int = 0) -> tuple[int, str, str]:
    """``pe_game.cli.main(argv)`` with stdout / stderr captured: ``(code, stdout, stderr)``."""
    from pe_game.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        old = signal.signal(signal.SIGALRM, _alarm)
        signal.alarm(seconds or CASE_SECONDS)
        try:
            code = main(list(argv))
        except CaseTimeout:
            print(f"timed out after {seconds or CASE_SECONDS} s", file=sys.stderr)
            code = 124
        except SystemExit as exc:  # argparse exits on usage errors
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        except Exception:  # what the real command would print: a traceback
            print(traceback.format_exc().strip().replace("\n", " | "), file=sys.stderr)
            code = 1
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)
    return int(code or 0), out.getvalue(), err.getvalue()


def _st_parts(path: Path) -> tuple[dict, bytes]:
    blob = path.read_bytes()
    (n,) = struct.unpack("<Q", blob[:8])
    return json.loads(blob[8 : 8 + n]), blob[8 + n :]


def _st_write(path: Path, header: dict, data: bytes) -> None:
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    path.write_bytes(struct.pack("<Q", len(text)) + text + data)


def _set_key(data: dict, edit: dict) -> dict:
    *parents, last = edit["key"].split(".")
    node = data
    for part in parents:
        node = node[part]
    if edit.get("drop"):
        del node[last]
    else:
        node[last] = edit["value"]
    return data


def _edit_safetensors(path: Path, edit: dict) -> None:
    """``st_json``: a key of the (first) JSON metadata value, or ``raw`` text for it; ``st_fill``: every
    float32 of ``tensor`` set to ``value``; ``st_drop`` / ``st_rename``: a tensor's header entry."""
    header, data = _st_parts(path)
    op = edit["op"]
    if op == "st_json":
        meta = header["__metadata__"]
        key = edit.get("meta") or next(iter(meta))
        meta[key] = edit["raw"] if "raw" in edit else json.dumps(_set_key(json.loads(meta[key]), edit))
    elif op == "st_fill":
        a, b = header[edit["tensor"]]["data_offsets"]
        data = data[:a] + struct.pack("<f", float(edit["value"])) * ((b - a) // 4) + data[b:]
    elif op == "st_drop":
        del header[edit["tensor"]]
    elif op == "st_rename":
        header[edit["to"]] = header.pop(edit["tensor"])
    _st_write(path, header, data)


def _edit(root: Path, edit: dict) -> None:
    """Apply one ``edit`` of a case (see the module docstring) to a file under ``root``."""
    path = root / edit["file"]
    op = edit["op"]
    if op == "truncate":
        path.write_bytes(path.read_bytes()[: edit["size"]])
    elif op == "replace":
        blob = path.read_bytes()
        old, new = edit["old"].encode(), edit["new"].encode()
        if old not in blob:
            raise CorpusError(f"edit of {edit['file']}: {edit['old']!r} not in the file")
        path.write_bytes(blob.replace(old, new, edit.get("count", 1)))
    elif op == "append":
        path.write_bytes(path.read_bytes() + edit["data"].encode())
    elif op == "write":
        path.write_bytes(base64.b64decode(edit["b64"]) if "b64" in edit else edit["data"].encode())
    elif op == "remove":
        path.unlink()
    elif op == "mkdir":
        path.unlink()
        path.mkdir()
    elif op == "json":
        path.write_text(json.dumps(_set_key(json.loads(path.read_text()), edit)))
    elif op.startswith("st_"):
        _edit_safetensors(path, edit)
    else:
        raise CorpusError(f"unknown edit op {op!r}")


#: The error line: ``pe-game: error: ...``, or argparse's ``pe-game CMD: error: ...`` after its usage lines.
ARGPARSE = re.compile(r"pe-game( [\w-]+)*: error: ")


def _judge(case: dict, code: int, out: str, err: str, root: Path) -> str | None:
    """None when the outcome is the one the case names, else why not (one line)."""
    wants = case.get("contains", [])
    if case["expect"] == "error":
        # what a terminal shows: a progress bar redrawn with "\r" leaves only its last state
        lines = [line.rsplit("\r", 1)[-1] for line in err.strip().split("\n")]
        lines = [line for line in lines if line.strip()]
        if code == 0:
            return f"exit code 0, expected an error; stdout {out.strip()[-120:]!r}"
        usage = code == 2 and len(lines) > 1 and lines[0].startswith("usage: ") and ARGPARSE.match(lines[-1])
        if "Traceback" in err or not lines or not (len(lines) == 1 or usage) or not ARGPARSE.match(lines[-1]):
            return f"exit {code}, stderr not one 'pe-game: error:' line: {err.strip()[-300:]!r}"
        missing = [w for w in wants if w not in lines[-1]]
        return f"stderr lacks {missing[0]!r}: {lines[-1][:300]!r}" if missing else None
    if code != 0:
        return f"exit code {code}, expected 0; stderr {err.strip()[-300:]!r}"
    missing = [w for w in wants if w not in out]
    if missing:
        return f"stdout lacks {missing[0]!r}: {out.strip()[-300:]!r}"
    absent = [p for p in case.get("outputs", []) if not (root / p).exists()]
    return f"output {absent[0]!r} not written" if absent else None


@contextlib.contextmanager
def _address_space(gib: float | None):
    """Cap this process' address space at its current size plus ``gib`` GiB meanwhile (Linux)."""
    if gib is None:
        yield
        return
    import resource

    with open("/proc/self/status") as fh:
        size = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
    old = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (size + int(gib * (1 << 30)), old[1]))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, old)


def run_case(case: dict, root: Path) -> str | None:
    """Run one case in the empty folder ``root`` (the working folder meanwhile); None when handled."""
    for name, text in case.get("files", {}).items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text, encoding="utf-8")
    for name, b64 in case.get("binary", {}).items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(base64.b64decode(b64))
    old_cwd, old_env = os.getcwd(), dict(os.environ)
    os.chdir(root)
    os.environ[MEMORY_ENV] = DEFAULT_MEMORY
    try:
        for argv in case.get("setup", []):
            code, _, err = _call(argv)
            if code != 0:
                return f"setup {argv} failed: {err.strip()[-300:]!r}"
        for edit in case.get("edit", []):
            _edit(root, edit)
        os.environ.update({k: str(v) for k, v in case.get("env", {}).items()})
        with _address_space(case.get("address_space", DEFAULT_ADDRESS_SPACE)):
            code, out, err = _call(case["argv"], case.get("seconds", 0))
        return _judge(case, code, out, err, root)
    finally:
        os.chdir(old_cwd)
        os.environ.clear()
        os.environ.update(old_env)


def count(cases: list[dict], progress=None) -> dict:
    """``{"classes": {CLASS: {"tried", "handled", "failed": [ids]}}, "tried", "handled"}``."""
    classes: dict[str, dict] = {}
    for i, case in enumerate(cases):
        with tempfile.TemporaryDirectory(prefix="pe-attack-") as tmp:
            why = f"not run: {case['skip']}" if "skip" in case else run_case(case, Path(tmp))
        row = classes.setdefault(case["class"], {"tried": 0, "handled": 0, "failed": []})
        row["tried"] += 1
        if why is None:
            row["handled"] += 1
        else:
            row["failed"].append({"id": case["id"], "why": why})
        if progress:
            progress(i + 1, len(cases), case["id"], why)
    tried = sum(r["tried"] for r in classes.values())
    return {"classes": classes, "tried": tried, "handled": sum(r["handled"] for r in classes.values())}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=Path, help="case files (default: tests/attacks/*.toml)")
    parser.add_argument("--only", help="run the cases of this class only")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        cases = [c for c in load_cases(args.files) if args.only in (None, c["class"])]
    except CorpusError as exc:
        print(f"attack_count: error: {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="pe-attack-cache-") as cache:
        os.environ.setdefault("PE_GAME_CACHE", cache)

        def progress(i, n, case_id, why):
            if not args.json:
                print(f"\r{i}/{n} {case_id[:50]:<50}", end="", file=sys.stderr, flush=True)

        result = count(cases, progress)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(file=sys.stderr)
        for name, row in sorted(result["classes"].items()):
            print(f"{name}: {row['tried']} tried, {row['handled']} handled")
            for failed in row["failed"]:
                print(f"  not handled: {failed['id']}: {failed['why']}")
        print(f"total: {result['tried']} tried, {result['handled']} handled")
    return 0 if result["tried"] == result["handled"] else 1


if __name__ == "__main__":
    sys.exit(main())
