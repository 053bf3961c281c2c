"""The Ray executor (issue 8): a campaign through a local Ray instance, and a worker killed mid-flight.

* the same random campaign on paper.yaml through LocalExecutor and through Ray (logs shipped back as
  from a remote node) stores identical inputs and statuses, and bit-identical energies and Diffs;
* SIGKILL of the Ray worker process flying evaluation 0 (its pid written by the task itself): the
  task is retried, the campaign stores every index exactly once, the retried evaluation is the one
  the local executor got, and no autopilot process of the killed attempt is left (logs in a shared
  folder, --ray-logs DIR);
* a whole node removed mid-flight (ray.cluster_utils.Cluster: three Ray nodes on this machine, the
  driver's with no CPU): the task is retried on the other node and its logs are shipped back
  (opt-in, CPSDIFF_TEST_RAY_NODES=1: it costs 20-30 s over the file's minute);
* the pieces without a cluster: per-node instance locks, the orphan reaper, ray not imported for
  the local executor, and the CLI's refusals.

Skipped when ray is not installed (pip install '.[ray]').
"""
from __future__ import annotations

import functools
import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from harness.campaigns.campaign import run_campaign  # noqa: E402
from harness.config import load_scenario  # noqa: E402
from harness.flying.executor import FlightSetup, LocalExecutor  # noqa: E402
from harness.flying.executor_ray import (HOLDER_ENV, NodeInstancePool, RayExecutor, holder_tag,  # noqa: E402
                                  reap_orphans, tagged_processes)
from harness.campaigns.store import Store  # noqa: E402
from tests.support import sitl_processes

REPO = Path(__file__).resolve().parents[1]
PAPER = load_scenario(REPO / "scenarios" / "paper.yaml")
BASE, COUNT = 40, 40          # SITL instances of these tests (local: 40..119, ray: 40..79)
SEED, N = 7, 4
CPSDIFF = [sys.executable, "-m", "harness.cli"]

# the fly hook below runs on Ray workers: ship it by value (the workers need not import tests/)
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def our_sitl_processes() -> list[int]:
    """PIDs of built-in SITL processes with an instance number of these tests."""
    return sitl_processes(instances=range(BASE, BASE + 2 * COUNT))


def gone(pids, timeout=20.0) -> list[int]:
    """The pids still alive (zombies count as gone) after waiting up to `timeout`."""
    def alive(p):
        try:
            return open(f"/proc/{p}/stat", "rb").read().rsplit(b")", 1)[1].split()[0] != b"Z"
        except OSError:
            return False
    deadline = time.monotonic() + timeout
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    return [p for p in pids if alive(p)]


def rows(db: Path) -> dict[int, dict]:
    """Per index: the input, both statuses, the Diff and both run results (wall time and log folder dropped)."""
    out = {}
    with sqlite3.connect(db) as c:
        for idx, inp, sa, sb, diff, a, b in c.execute(
                "SELECT idx, input, status_a, status_b, diff, a, b FROM evaluations ORDER BY idx"):
            runs = {}
            for side, r in (("a", a), ("b", b)):
                d = json.loads(r)
                d.pop("wall_s"), d.pop("log_dir")
                runs[side] = d
            out[idx] = {"input": inp, "status": (sa, sb), "diff": diff, **runs}
    return out


def assert_same_evaluations(mine: dict, ref: dict) -> None:
    """Inputs, statuses, every run result and every Diff bit-identical (the built-ins are deterministic)."""
    assert sorted(mine) == sorted(ref)
    for idx in ref:
        m, r = mine[idx], ref[idx]
        assert m["input"] == r["input"] and m["status"] == r["status"], idx
        for side in ("a", "b"):
            assert m[side] == r[side], (idx, side, {k: (m[side][k], r[side][k]) for k in r[side]
                                                    if m[side][k] != r[side][k]})
        assert m["diff"] == r["diff"] and (m["diff"] is None or m["diff"].hex() == r["diff"].hex()), idx


@pytest.fixture(scope="module")
def local_db(tmp_path_factory) -> Path:
    """The reference: the campaign through the local process pool."""
    db = tmp_path_factory.mktemp("local") / "local.db"
    with LocalExecutor(2, FlightSetup.from_scenario(PAPER), instance_base=BASE) as ex:
        s = run_campaign(PAPER, "random", N, SEED, db, workers=2, executor=ex, warn=lambda m: None)
    assert s.evaluations == N and s.status_counts["pair"] == {"ok": N}, s.status_counts
    return db


@pytest.fixture(scope="module")
def local_ray():
    if ray.is_initialized():
        ray.shutdown()
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_campaign_matches_the_local_executor(local_db, local_ray, tmp_path):
    db = tmp_path / "ray.db"
    s = run_campaign(PAPER, "random", N, SEED, db, workers=None, executor_kind="ray", instance_base=BASE,
                     ray_options={"cpus_per_task": 1, "instances": COUNT, "logs": "ship"}, warn=lambda m: None)
    assert s.evaluations == N and s.new == N
    with Store(db) as st:
        assert st.campaign(s.campaign_id).params["batch"] == 2      # workers = 2 CPUs // 1 CPU per task
        for se in st.evaluations(s.campaign_id):                     # shipped logs unpacked on the driver
            for side in ("a", "b"):
                assert st.log_dir(se, side) == st.run_dir(s.campaign_id, se.idx, side).resolve()
                assert (st.log_dir(se, side) / "trace.npz").exists() and (st.log_dir(se, side) / "flight.tlog").exists()
    mine, ref = rows(db), rows(local_db)
    assert sorted(mine) == list(range(N))
    assert_same_evaluations(mine, ref)
    assert gone(our_sitl_processes()) == []
    assert not any(tag.startswith(f"{os.getpid()}:") for tag in tagged_processes().values())


def fly_recording_attempts(folder: str, setup, job, pool):
    """The task's fly: note this worker's pid (one line per attempt), then fly as usual."""
    with open(os.path.join(folder, f"attempts-{job.idx}"), "a") as f:
        f.write(f"{os.getpid()}\n")
    return setup.fly(job, pool)


def test_a_killed_worker_is_retried_and_its_evaluation_stored_once(local_db, local_ray, tmp_path):
    db = tmp_path / "kill.db"
    notes = tmp_path / "attempts"
    notes.mkdir()
    shared = tmp_path / "shared"                                   # --ray-logs DIR: a folder every node mounts
    ex = RayExecutor(None, 2, FlightSetup.from_scenario(PAPER), cpus_per_task=1, instance_base=BASE,
                     instances=COUNT, logs=str(shared), fly=functools.partial(fly_recording_attempts, str(notes)))
    box: dict = {}

    def campaign():
        try:
            box["summary"] = run_campaign(PAPER, "random", 2, SEED, db, workers=2, executor=ex, warn=lambda m: None)
        except BaseException as exc:  # noqa: BLE001
            box["error"] = exc

    t = threading.Thread(target=campaign, daemon=True)
    t.start()
    try:
        deadline = time.monotonic() + 60
        victim, flying = None, []
        while time.monotonic() < deadline and not flying:        # evaluation 0's worker, once it is flying
            time.sleep(0.1)
            f = notes / "attempts-0"
            if victim is None and f.exists() and f.read_text().strip():
                victim = int(f.read_text().split()[0])
            if victim is not None:
                flying = [p for p, tag in tagged_processes().items() if tag.startswith(f"{victim}:")]
        assert flying, "evaluation 0 never started its autopilots"
        time.sleep(1.0)                                          # mid-flight
        assert t.is_alive()
        os.kill(victim, signal.SIGKILL)
        t.join(90)
        assert not t.is_alive(), "campaign did not finish after the worker was killed"
    finally:
        ex.close()
    assert "error" not in box, box.get("error")
    s = box["summary"]
    assert s.evaluations == 2 and s.new == 2
    attempts = (notes / "attempts-0").read_text().split()
    assert len(attempts) == 2 and attempts[0] != attempts[1], attempts      # retried, in another worker
    assert len((notes / "attempts-1").read_text().split()) == 1
    with sqlite3.connect(db) as c:
        assert c.execute("SELECT idx, COUNT(*) FROM evaluations GROUP BY idx ORDER BY idx").fetchall() == [(0, 1), (1, 1)]
    with Store(db) as st:                                           # the logs are where the shared folder has them
        for se in st.evaluations(s.campaign_id):
            for side in ("a", "b"):
                where = st.log_dir(se, side)
                assert where == shared / f"{db.name}.runs" / str(s.campaign_id) / str(se.idx) / side
                assert (where / "trace.npz").exists() and (where / "flight.tlog").exists()
    assert sorted(p.name for p in (shared / f"{db.name}.runs" / str(s.campaign_id)).iterdir()) == ["0", "1"]
    mine, ref = rows(db), rows(local_db)
    assert_same_evaluations(mine, {i: ref[i] for i in (0, 1)})     # the retried flight is the local one
    assert gone(flying) == [], "the killed attempt's autopilot processes outlived it"
    assert gone(our_sitl_processes()) == []


# -- without a cluster -----------------------------------------------------------------------------
def test_instances_are_held_per_node_by_locks_that_die_with_their_holder(tmp_path):
    # instances 192..197: no flying test uses them (a PX4 flown on 460 by test_logs leaves its TCP port
    # in TIME_WAIT for a minute, and the pool rightly skips an instance whose ports are taken)
    a = NodeInstancePool(192, 197, str(tmp_path), wait_s=0.5)
    b = NodeInstancePool(192, 197, str(tmp_path), wait_s=0.5)
    ia = [a.take(), a.take()]
    ib = [b.take(), b.take()]
    assert len(set(ia + ib)) == 4
    a.release()
    assert b.take() in ia                                   # released instances are free again
    b.release()
    code = ("import sys, time; sys.path.insert(0, %r); from harness.flying.executor_ray import NodeInstancePool; "
            "p = NodeInstancePool(192, 193, %r); print(p.take(), p.take(), flush=True); time.sleep(60)"
            % (str(REPO), str(tmp_path)))
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    try:
        assert holder.stdout.readline().split() == [b"192", b"193"]
        c = NodeInstancePool(192, 194, str(tmp_path), wait_s=0.3)
        with pytest.raises(RuntimeError, match="no 2 free SITL instances"):
            c.reserve(2)                                    # only 194 is free: all or nothing
        assert c.held == []
        holder.kill()
        holder.wait()
        assert c.reserve(2) == [192, 193]                   # the kernel dropped the dead holder's locks
        assert (c.take(), c.take(), c.take()) == (192, 193, 194)
        c.release()
    finally:
        holder.kill()
        holder.wait()


def test_reaper_kills_what_a_dead_holder_left_and_spares_the_living():
    dead = subprocess.Popen(["true"])
    dead_tag = holder_tag(dead.pid)
    dead.wait()
    sleeper = [sys.executable, "-c", "import time; time.sleep(60)"]
    orphan = subprocess.Popen(sleeper, env={**os.environ, HOLDER_ENV: dead_tag}, start_new_session=True)
    mine = subprocess.Popen(sleeper, env={**os.environ, HOLDER_ENV: holder_tag()}, start_new_session=True)
    try:
        deadline = time.monotonic() + 5
        while {orphan.pid, mine.pid} - set(tagged_processes()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert orphan.pid in reap_orphans()
        assert orphan.wait(5) == -signal.SIGKILL
        assert mine.poll() is None                          # its holder (this process) is alive
        assert reap_orphans(holder_tag()) == [mine.pid]
        assert mine.wait(5) == -signal.SIGKILL
    finally:
        for p in (orphan, mine):
            p.kill()
            p.wait()


def test_local_executor_and_cli_do_not_import_ray():
    code = ("import sys; import harness.cli, harness.campaigns.campaign; harness.cli.build_parser(); "
            "assert 'ray' not in sys.modules, 'ray imported'")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=60)


@pytest.mark.parametrize("extra, message", [
    (["--ray-address", "auto"], b"--ray-address: only with --executor ray"),
    (["--executor", "ray", "--ray-cpus-per-task", "0"], b"--ray-cpus-per-task: must be above 0"),
    (["--executor", "ray", "--ray-logs", "relative/dir"], b"--ray-logs:"),
    (["--executor", "ray", "--ray-address", "127.0.0.1:1"], b"--ray-address: no Ray cluster answers at 127.0.0.1:1"),
])
def test_cli_refuses_bad_ray_options_before_storing_anything(tmp_path, extra, message):
    db = tmp_path / "bad.db"
    out = subprocess.run(CPSDIFF + ["search", "--scenario", str(REPO / "scenarios" / "paper.yaml"), "--iterations",
                                    "1", "--db", str(db)] + extra, cwd=REPO, capture_output=True, timeout=60)
    assert out.returncode == 2 and message in out.stderr, out.stderr.decode()[-800:]
    assert not db.exists()


def fly_recording_nodes(folder: str, setup, job, pool):
    """The task's fly: note this attempt's node, then fly as usual."""
    with open(os.path.join(folder, f"nodes-{job.idx}"), "a") as f:
        f.write(f"{ray.get_runtime_context().get_node_id()} {os.getpid()}\n")
    return setup.fly(job, pool)


@pytest.mark.skipif(os.environ.get("CPSDIFF_TEST_RAY_NODES") != "1",
                    reason="three Ray nodes: 20-30 s more; CPSDIFF_TEST_RAY_NODES=1 runs it")
def test_a_node_that_dies_mid_flight_is_replaced_and_the_logs_come_back(local_db, tmp_path):
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()                                          # the module's single-node instance
    fast = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 300, "health_check_timeout_ms": 300,
            "health_check_failure_threshold": 3}           # notice the dead node in about a second, not 15
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False,
                                                            "_system_config": fast})
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        notes = tmp_path / "nodes"
        notes.mkdir()
        ex = RayExecutor(None, 1, FlightSetup.from_scenario(PAPER), cpus_per_task=1, instance_base=BASE,
                         instances=COUNT, fly=functools.partial(fly_recording_nodes, str(notes)))
        assert ex.slots == 2 and len(ex.nodes) == 3
        db, box = tmp_path / "node.db", {}

        def campaign():
            try:
                box["summary"] = run_campaign(PAPER, "random", 1, SEED, db, workers=1, executor=ex,
                                              warn=lambda m: None)
            except BaseException as exc:  # noqa: BLE001
                box["error"] = exc

        t = threading.Thread(target=campaign, daemon=True)
        t.start()
        deadline, first, flying = time.monotonic() + 60, None, []
        while time.monotonic() < deadline and not flying:
            time.sleep(0.1)
            f = notes / "nodes-0"
            if first is None and f.exists() and f.read_text().strip():
                first = f.read_text().split()
            if first is not None:
                flying = [p for p, tag in tagged_processes().items() if tag.startswith(f"{first[1]}:")]
        assert flying, "evaluation 0 never started its autopilots"
        time.sleep(1.0)
        victim = next(n for n in nodes if n.node_id == first[0])
        cluster.remove_node(victim, allow_graceful=False)
        t.join(90)
        assert not t.is_alive(), "campaign did not finish after its node was removed"
        ex.close()
        assert "error" not in box, box.get("error")
        attempts = [line.split() for line in (notes / "nodes-0").read_text().splitlines()]
        assert len(attempts) == 2 and attempts[0][0] != attempts[1][0], attempts     # on the other node
        with Store(db) as st:
            (se,) = st.evaluations(box["summary"].campaign_id)
            assert se.idx == 0 and st.log_dir(se, "a") == st.run_dir(se.campaign_id, 0, "a").resolve()
            assert (st.log_dir(se, "a") / "trace.npz").exists() and (st.log_dir(se, "b") / "flight.tlog").exists()
        assert_same_evaluations(rows(db), {0: rows(local_db)[0]})
        assert gone(flying) == [] and gone(our_sitl_processes()) == []
    finally:
        ray.shutdown()
        cluster.shutdown()
