"""The pipeline and the sweep on a real two-node Ray cluster on this machine (needs the [ray] extra).

One cluster serves the module: a head without CPUs (so every step runs on a worker node) and two
worker nodes of one CPU each. The node-killing test comes last; the module checks that no Ray
process it started outlives it.
"""

from __future__ import annotations

import os
import socket
import subprocess
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from learners.executors import ExecutorError, InlineExecutor, RayExecutor
from learners.reproduce.pipeline import Pipeline, Step, StepFailed
from learners.sweep import load_sweep, run_sweep

ray = pytest.importorskip("ray")
cluster_utils = pytest.importorskip("ray.cluster_utils")

HERE = "tests.integration.test_ray"
STEPS = "learners.reproduce.steps"
FAST_HEALTH = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 300, "health_check_failure_threshold": 3}


def _descendants(pid: int) -> set[int]:
    rows = subprocess.run(["ps", "-eo", "pid=,ppid="], capture_output=True, text=True, check=True).stdout.split("\n")
    children: dict[int, list[int]] = {}
    for row in rows:
        if row.strip():
            p, pp = map(int, row.split())
            children.setdefault(pp, []).append(p)
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for p in pids:
        try:
            os.kill(p, 0)
        except ProcessLookupError:
            continue
        alive.add(p)
    return alive


@pytest.fixture(scope="module")
def cluster():
    before = _descendants(os.getpid())
    c = cluster_utils.Cluster(initialize_head=True, head_node_args={
        "num_cpus": 0, "include_dashboard": False, "_system_config": FAST_HEALTH})
    nodes = [c.add_node(num_cpus=1) for _ in range(2)]
    c.wait_for_nodes()
    started = _descendants(os.getpid()) - before
    yield c, nodes
    if ray.is_initialized():
        ray.shutdown()
    c.shutdown()
    deadline = time.time() + 20
    while _alive(started) and time.time() < deadline:
        time.sleep(0.2)
    left = subprocess.run(["ps", "-o", "pid=,args=", "-p", ",".join(map(str, _alive(started)))],
                          capture_output=True, text=True).stdout if _alive(started) else ""
    assert not left.strip(), f"Ray processes left behind:\n{left}"


def step_dataset(out: Path, map: str, res: int, agent: str) -> dict:
    """The SMP data set of one agent, saved in the step folder; its size and label counts."""
    from learners.datasets import build_dataset, save_dataset
    from pe_game.solver import solve

    ds = build_dataset(solve(map, res), agent)
    save_dataset(out / f"{agent}.npz", ds)
    return {"states": len(ds.labels), "labels": [int((ds.labels == k).sum()) for k in range(5)]}


def _timeless(value):
    """``value`` without the wall-clock fields (they differ between any two runs)."""
    if isinstance(value, dict):
        return {k: _timeless(v) for k, v in value.items()
                if not any(w in k for w in ("seconds", "time", "_s", "hours"))}
    if isinstance(value, list):
        return [_timeless(v) for v in value]
    return value


def _small_pipeline(root: Path, executor) -> dict:
    first = [Step("solve/env1/res1", f"{STEPS}:step_solve", {"map": "env1", "res": 1}),
             Step("dataset/env1/res1/pursuer", f"{HERE}:step_dataset", {"map": "env1", "res": 1, "agent": "pursuer"},
                  ("solve/env1/res1",)),
             Step("smp/env1/res1/pursuer", f"{STEPS}:step_smp", {"map": "env1", "res": 1, "agent": "pursuer",
                  "epochs": 2, "patience": None, "batch": 256}, ("solve/env1/res1",))]
    pipe = Pipeline(root, jobs=executor, log=lambda _: None)
    try:
        results = pipe.run(first)
        ckpt = results["smp/env1/res1/pursuer"]["checkpoint"]
        rl = Step("rl/env1/rmp", f"{STEPS}:step_rl", {"map": "env1", "algo": "rmp", "episodes": 48,
                  "smp_checkpoint": ckpt}, ("smp/env1/res1/pursuer",))
        return pipe.run(first + [rl])
    finally:
        pipe.close()


def test_a_small_pipeline_gives_the_inline_results_on_two_nodes(cluster, tmp_path):
    c, _ = cluster
    inline = _small_pipeline(tmp_path / "inline", InlineExecutor())
    executor = RayExecutor(c.address)
    try:
        on_ray = _small_pipeline(tmp_path / "ray", executor)
    finally:
        executor.close()
    assert _timeless(on_ray) == _timeless(_repath(inline, tmp_path / "inline", tmp_path / "ray"))
    # the files came back into the driver's run folder (the nodes' scratch folders are gone)
    from safetensors.numpy import load_file

    for rel in ("smp/env1/res1/pursuer/env1/res1/pursuer.safetensors", "rl/env1/rmp/run/best.safetensors"):
        here, there = (load_file(tmp_path / d / "steps" / rel) for d in ("ray", "inline"))
        assert here.keys() == there.keys() and all((here[k] == there[k]).all() for k in here)
    rel = "dataset/env1/res1/pursuer/pursuer.npz"
    assert (tmp_path / "ray/steps" / rel).read_bytes() == (tmp_path / "inline/steps" / rel).read_bytes()


def _repath(results: dict, old: Path, new: Path) -> dict:
    from learners.executors import rewrite_paths

    return rewrite_paths(results, str(old.resolve()), str(new.resolve()))


def test_bad_address_too_few_cpus_and_a_failing_step_are_named(cluster, tmp_path):
    c, _ = cluster
    with pytest.raises(ExecutorError, match=r"--ray '127.0.0.1:1': no Ray cluster answers there"):
        RayExecutor("127.0.0.1:1").start()
    with _http_listener() as port:  # e.g. the dashboard's port: joining it would wait for ever
        with pytest.raises(ExecutorError, match=rf"--ray '127.0.0.1:{port}': a server answers there, but not Ray's"):
            RayExecutor(f"127.0.0.1:{port}").start()
    executor = RayExecutor(c.address)
    try:
        pipe = Pipeline(tmp_path, jobs=executor, log=lambda _: None)
        with pytest.raises(ExecutorError, match=r"step big: needs num_cpus=4, but the largest node .* has 1 CPUs"):
            pipe.run([Step("big", f"{HERE}:sleeper", {"seconds": 0, "marker": ""}, cpus=4)])
        assert not (tmp_path / "steps").exists()
        # a step that raises is not retried: the run fails naming it, the finished step stays cached
        steps = [Step("fine", f"{HERE}:sleeper", {"seconds": 0, "marker": ""}),
                 Step("broken", f"{HERE}:broken", {"counter": str(tmp_path / "calls")})]
        with pytest.raises(StepFailed, match=r"^step broken failed: KeyError: 'no such key'$"):
            Pipeline(tmp_path / "run", jobs=executor, log=lambda _: None).run(steps)
        run = tmp_path / "run/steps"
        assert (run / "fine/result.json").exists() and not (run / "broken/result.json").exists()
        assert (tmp_path / "calls").read_text() == "x"
    finally:
        executor.close()


@contextmanager
def _http_listener():
    """A local server that answers every connection as an HTTP/1.1 server does; yields its port."""
    server = socket.create_server(("127.0.0.1", 0))

    def answer():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            with conn:
                conn.recv(1024)
                conn.sendall(b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n\r\n")

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    try:
        yield server.getsockname()[1]
    finally:
        server.close()


def broken(out: Path, counter: str) -> dict:
    """A toy step that counts its calls in ``counter`` (outside the run folder) and raises."""
    with open(counter, "a") as fh:
        fh.write("x")
    raise KeyError("no such key")


def test_a_sweep_of_two_maps_and_two_seeds_gives_the_inline_table(cluster, tmp_path):
    c, _ = cluster
    spec = tmp_path / "sweep.toml"
    spec.write_text('trainer = "smp"\nmaps = ["env1", "env2"]\nagents = ["evader"]\nseeds = [0, 1]\n[set]\nepochs = 2\n')
    sweep = load_sweep(spec)
    inline = run_sweep(sweep, tmp_path / "inline", InlineExecutor(), log=lambda _: None)
    executor = RayExecutor(c.address)
    try:
        on_ray = run_sweep(sweep, tmp_path / "ray", executor, log=lambda _: None)
    finally:
        executor.close()
    assert _timeless(on_ray) == _timeless(inline)
    assert [cell["maps"] for cell in on_ray["cells"]] == ["env1", "env2"]


def sleeper(out: Path, seconds: float, marker: str) -> dict:
    """A toy step: marks that it started (outside the run folder), sleeps, writes a file."""
    if marker:
        Path(marker).write_text(str(os.getpid()))
    time.sleep(seconds)
    (out / "value.txt").write_text(f"{seconds}\n")
    return {"value": seconds}


def test_killing_a_worker_node_mid_run_still_completes_the_run(cluster, tmp_path):
    c, nodes = cluster
    marks = [tmp_path / f"started-{i}" for i in range(2)]
    steps = [Step(f"slow/{i}", f"{HERE}:sleeper", {"seconds": 2.0 + i / 10, "marker": str(marks[i])}) for i in range(2)]
    steps.append(Step("after", f"{HERE}:sleeper", {"seconds": 0.0, "marker": ""}, deps=("slow/0", "slow/1")))

    def kill_when_both_run():
        while not all(m.exists() for m in marks):
            time.sleep(0.05)
        c.remove_node(nodes[0], allow_graceful=False)

    killer = threading.Thread(target=kill_when_both_run, daemon=True)
    killer.start()
    executor = RayExecutor(c.address)
    logs: list[str] = []
    try:
        results = Pipeline(tmp_path / "ray", jobs=executor, log=logs.append).run(steps)
    finally:
        executor.close()
    killer.join(timeout=5)
    assert not killer.is_alive()
    assert sorted(results) == ["after", "slow/0", "slow/1"] and results["after"]["value"] == 0.0
    assert [results[f"slow/{i}"]["value"] for i in range(2)] == [2.0, 2.1]
    assert (tmp_path / "ray/steps/slow/0/value.txt").read_text() == "2.0\n"
    assert any(line.startswith("step after: done in") and "[3 done, 0 running, 0 pending]" in line for line in logs)
