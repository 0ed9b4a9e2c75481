"""Executors without Ray: the packed-step body a Ray task runs, the run-folder lock, named failures."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from learners.executors import (
    RAY_MISSING,
    ExecutorError,
    ProcessExecutor,
    RayExecutor,
    pack_folder,
    rewrite_paths,
    run_packed_step,
)
from learners.reproduce.pipeline import Pipeline, RunFolderLocked, Step, StepFailed
from pe_game.cli import main

HERE = "tests.learners.test_executors"


def copy_step(out: Path, source: str, factor: int) -> dict:
    """A toy step that reads a dependency's file by absolute path and writes one of its own."""
    value = int(Path(source).read_text()) * factor
    (out / "sub").mkdir()
    (out / "sub" / "value.txt").write_text(str(value))
    return {"value": value, "file": str((out / "sub" / "value.txt").resolve()), "source": source}


def test_a_packed_step_runs_in_scratch_and_returns_its_files_with_driver_paths(tmp_path):
    root = (tmp_path / "run").resolve()
    spec = {"name": "b/y", "func": f"{HERE}:copy_step", "cpus": 1, "root": str(root), "deps": ["a/x"],
            "kwargs": {"source": str(root / "steps/a/x/in.txt"), "factor": 3}}
    out = run_packed_step(spec, {"in.txt": b"7", ".in.txt.host-1.abc.tmp": b"debris"})
    assert out["result"] == {"value": 21, "file": str(root / "steps/b/y/sub/value.txt"),
                             "source": str(root / "steps/a/x/in.txt")}
    assert out["files"] == {"sub/value.txt": b"21"} and out["seconds"] >= 0
    assert not root.exists()  # the step never touched the driver's folder


def test_pack_and_rewrite(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "f.bin").write_bytes(b"\0\1")
    (tmp_path / ".x.h-1.r.tmp").write_text("debris")
    (tmp_path / ".pe-game-report").write_text("kept")
    assert pack_folder(tmp_path) == {".pe-game-report": b"kept", "d/f.bin": b"\0\1"}
    value = {"a": ["/r/x", "/rx", "/r"], "b": ("/r/y/z",), "n": 3}
    assert rewrite_paths(value, "/r", "/s") == {"a": ["/s/x", "/rx", "/s"], "b": ("/s/y/z",), "n": 3}


def fails(out: Path) -> dict:
    raise KeyError("no such thing")


def ok(out: Path, value: int) -> dict:
    return {"value": value}


@pytest.mark.parametrize("jobs", [1, ProcessExecutor(2)], ids=["inline", "processes"])
def test_a_failing_step_is_named_and_the_others_stay_cached(tmp_path, jobs):
    steps = [Step("good", f"{HERE}:ok", {"value": 1}), Step("bad/one", f"{HERE}:fails"),
             Step("late", f"{HERE}:ok", {"value": 2}, deps=("bad/one",))]
    pipe = Pipeline(tmp_path, jobs=jobs, log=lambda _: None)
    with pytest.raises(StepFailed, match=r"^step bad/one failed: KeyError: 'no such thing'$") as info:
        pipe.run(steps)
    assert isinstance(info.value.__cause__, KeyError)
    assert pipe.status == {"good": "ran", "bad/one": "failed"}
    assert (tmp_path / "steps/good/result.json").exists() and not (tmp_path / "steps/late").exists()
    if not isinstance(jobs, int):
        jobs.close()


def test_a_second_driver_on_a_run_folder_is_refused_and_writes_nothing(tmp_path):
    first = Pipeline(tmp_path, log=lambda _: None)
    first.log("first driver")
    first.run([Step("a", f"{HERE}:ok", {"value": 1})])
    log = (tmp_path / "pipeline.log").read_text()
    second = Pipeline(tmp_path, force=("a",), log=lambda _: None)
    with pytest.raises(RunFolderLocked, match=r"another driver runs this folder \(pid \d+ on .*\); wait"):
        second.run([Step("a", f"{HERE}:ok", {"value": 2})])
    with pytest.raises(RunFolderLocked):
        second.log("second driver")
    assert (tmp_path / "pipeline.log").read_text() == log
    assert '"value": 1' in (tmp_path / "steps/a/result.json").read_text()
    first.close()
    assert second.run([Step("a", f"{HERE}:ok", {"value": 2})])["a"]["value"] == 2  # free again
    second.close()


def test_ray_flags_without_ray_or_a_cluster_are_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(ExecutorError, match=r"^Ray is not installed: pip install -e \"\.\[ray\]\""):
        RayExecutor().start()
    assert main(["reproduce", "--quick", "--ray", "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err == f"pe-game: error: {RAY_MISSING}\n"
    with pytest.raises(SystemExit):  # they exclude each other (argparse)
        main(["reproduce", "--ray", "--jobs", "2"])
    assert "not allowed with argument" in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--ray", "nohost", "--out", str(tmp_path / "r")]) == 2
    assert "--ray 'nohost': expected auto, HOST:PORT or ray://HOST:PORT" in capsys.readouterr().err
    sweep = tmp_path / "s.toml"
    sweep.write_text('trainer = "smp"\nmaps = ["env1"]\n')
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:9")  # --ray alone joins $RAY_ADDRESS
    assert main(["sweep", str(sweep), "--ray", "--out", str(tmp_path / "sw")]) == 2
    assert "--ray '127.0.0.1:9': no Ray cluster answers there" in capsys.readouterr().err
    assert not (tmp_path / "sw").exists() and not (tmp_path / "r").exists()


def nap(out: Path, seconds: float) -> dict:
    import time

    time.sleep(seconds)
    return {"slept": seconds}


def test_results_come_in_plan_order_whatever_order_the_steps_finish_in(tmp_path):
    steps = [Step("slow", f"{HERE}:nap", {"seconds": 0.5}), Step("quick", f"{HERE}:nap", {"seconds": 0.0})]
    executor = ProcessExecutor(2)
    logs: list[str] = []
    try:
        results = Pipeline(tmp_path, jobs=executor, log=logs.append).run(steps)
    finally:
        executor.close()
    done = [line.split(":")[0] for line in logs if ": done in " in line]
    assert done == ["step quick", "step slow"] and list(results) == ["slow", "quick"]


def test_a_failed_step_reaches_the_command_line_as_one_line():
    from learners.executors import RunFailed, run_failures

    with pytest.raises(RunFailed, match=r"^step rl/env1/rmp failed: KeyError: 'k'; the finished steps are "
                       r"cached: run the same command again to resume$") as info:
        with run_failures():
            raise StepFailed("rl/env1/rmp", KeyError("k"))
    assert isinstance(info.value, ValueError) and isinstance(info.value.__cause__, StepFailed)
