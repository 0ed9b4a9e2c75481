"""The reproduce step runner: digest cache, dependencies, force, resume after a failure, --jobs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from learners.reproduce.pipeline import Pipeline, Step

HERE = "tests.learners.test_reproduce_pipeline"


def double(out: Path, value: int, fail: bool = False) -> dict:
    """A toy step: counts its calls in its folder (so worker processes count too)."""
    with open(out / "calls", "a") as fh:
        fh.write("x")
    if fail:
        raise RuntimeError("step failed")
    return {"value": 2 * value}


def triple(out: Path, value: int) -> dict:
    with open(out / "calls", "a") as fh:
        fh.write("x")
    return {"value": 3 * value}


def _steps(b_value: int = 2, func: str = "double", fail: bool = False) -> list[Step]:
    return [Step("a/x", f"{HERE}:double", {"value": 1}),
            Step("a/y", f"{HERE}:{func}", {"value": b_value} | ({"fail": True} if fail else {}), deps=("a/x",)),
            Step("ab/z", f"{HERE}:double", {"value": 5}, deps=("a/y",)),
            Step("c", f"{HERE}:double", {"value": 7})]


def _calls(root: Path) -> dict[str, int]:
    return {p.parent.relative_to(root / "steps").as_posix(): len(p.read_text()) for p in root.rglob("calls")}


def _run(root: Path, steps: list[Step], **kw) -> tuple[dict, dict]:
    pipe = Pipeline(root, log=lambda _: None, **kw)
    return pipe.run(steps), pipe.status


def _values(results: dict) -> dict:
    return {k: v["value"] for k, v in results.items()}


def test_rerun_comes_from_the_cache(tmp_path):
    results, status = _run(tmp_path, _steps())
    assert _values(results) == {"a/x": 2, "a/y": 4, "ab/z": 10, "c": 14}
    assert set(status.values()) == {"ran"}
    again, status = _run(tmp_path, _steps())
    assert set(status.values()) == {"cached"} and again == results
    assert _calls(tmp_path) == {"a/x": 1, "a/y": 1, "ab/z": 1, "c": 1}


@pytest.mark.parametrize("change", ["kwargs", "func"])
def test_digest_depends_on_function_kwargs_and_dependencies(tmp_path, change):
    _run(tmp_path, _steps())
    steps = _steps(b_value=3) if change == "kwargs" else _steps(func="triple")
    results, status = _run(tmp_path, steps)
    # the changed step and the step that depends on it run again; the others come from the cache
    assert status == {"a/x": "cached", "a/y": "ran", "ab/z": "ran", "c": "cached"}
    assert results["a/y"]["value"] == 6  # 2 * 3 or 3 * 2
    assert _calls(tmp_path) == {"a/x": 1, "a/y": 2, "ab/z": 2, "c": 1}


def test_force_names_a_step_or_a_prefix_of_whole_names(tmp_path):
    _run(tmp_path, _steps())
    _, status = _run(tmp_path, _steps(), force=("a",))
    assert status == {"a/x": "ran", "a/y": "ran", "ab/z": "cached", "c": "cached"}  # "a" is not "ab/..."
    _, status = _run(tmp_path, _steps(), force=("a/y",))
    assert status == {"a/x": "cached", "a/y": "ran", "ab/z": "cached", "c": "cached"}


def test_a_failed_step_leaves_no_result_and_the_next_run_resumes_there(tmp_path):
    with pytest.raises(RuntimeError, match="step failed"):
        _run(tmp_path, _steps(fail=True))
    assert (tmp_path / "steps/a/x/result.json").exists()
    assert not (tmp_path / "steps/a/y/result.json").exists() and not (tmp_path / "steps/ab/z").exists()
    _, status = _run(tmp_path, _steps())
    assert status["a/x"] == "cached" and status["a/y"] == status["ab/z"] == "ran"


def test_a_corrupt_or_foreign_result_is_recomputed(tmp_path):
    _run(tmp_path, _steps())
    (tmp_path / "steps/c/result.json").write_text("{not json")
    saved = json.loads((tmp_path / "steps/a/x/result.json").read_text())
    saved["digest"] = "0" * 64
    (tmp_path / "steps/a/x/result.json").write_text(json.dumps(saved))
    _, status = _run(tmp_path, _steps())
    assert status["c"] == "ran" and status["a/x"] == "ran" and status["ab/z"] == "cached"


def test_jobs_run_in_worker_processes_with_the_same_results_and_cache(tmp_path):
    serial, _ = _run(tmp_path / "one", _steps())
    parallel, status = _run(tmp_path / "two", _steps(), jobs=2)
    assert set(status.values()) == {"ran"} and _values(parallel) == _values(serial)
    _, status = _run(tmp_path / "two", _steps(), jobs=1)
    assert set(status.values()) == {"cached"}
    with pytest.raises(ValueError, match="unknown step 'nowhere'"):
        _run(tmp_path / "three", [Step("x", f"{HERE}:double", {"value": 1}, deps=("nowhere",))])


def slow(out: Path, seconds: float) -> dict:
    """A toy step that takes ``seconds``."""
    import time

    time.sleep(seconds)
    return {"value": seconds}


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_long_step_logs_a_heartbeat_and_a_short_one_does_not(tmp_path, jobs):
    logs: list[str] = []
    pipe = Pipeline(tmp_path, jobs=jobs, log=logs.append, heartbeat_after=0.6, heartbeat_every=0.4)
    # the quick step waits for the slow one, so that it does not pay for starting a worker process
    pipe.run([Step("slow", f"{HERE}:slow", {"seconds": 1.6}),
              Step("quick", f"{HERE}:double", {"value": 1}, deps=("slow",))])
    beats = [line for line in logs if line.startswith("step slow: running, ")]
    assert len(beats) >= 2, logs  # at about 0.6, 1.0 and 1.4 s
    assert all(line.endswith(" s") for line in beats)
    assert not [line for line in logs if line.startswith("step quick: running, ")]
    done = next(i for i, line in enumerate(logs) if line.startswith("step slow: done in "))
    assert logs.index(beats[-1]) < done
    assert beats[0] in (tmp_path / "pipeline.log").read_text()
