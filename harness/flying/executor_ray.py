"""RayExecutor: each evaluation (one paired run) is one Ray task on a cluster (issue 8).

    with RayExecutor("auto", None, FlightSetup.from_scenario(scenario)) as ex:   # workers: the cluster's slots
        for job, evaluation in ex.map(jobs):
            ...

This module is imported only for `--executor ray`; `ray` itself is imported on first use
(`pip install 'cpsdiff[ray]'`), so everything below the Ray-specific class also works without it.

* **Task.** `_evaluate(setup, job, cfg)` runs on a Ray worker: it starts both autopilots there
  (FlightSetup.fly -> fly_pair, real SITL processes on that node), and returns the Evaluation.
  Resources: `num_cpus=cpus_per_task` per task (default 2: a paired run is two busy processes), so
  Ray never runs more paired runs on a node than it has CPUs for. `workers` (default: the
  cluster's CPUs // cpus_per_task) is how many tasks this executor keeps in flight; the campaign
  asks its algorithm for batches of that size; results stream back with ray.wait as each task
  finishes, and the campaign stores them in index order.
* **Ports.** SITL instance numbers (hence ports) are per node. A task takes its two instances from
  the node's range `instance_base..top` (top 500 for the built-ins, 255 with a real ArduCopter) by
  holding an flock on `<lock_dir>/instance-<i>.lock` per instance for the whole flight, and only
  after checking the instance's ports are free (InstancePool's check). Concurrent tasks on a node,
  from any number of campaigns, therefore never share an instance, and a lock dies with its holder
  (the kernel drops it even on SIGKILL): no slot table to leak or to clean up.
* **Retries.** A worker process or node that dies mid-task: Ray runs the task again (on any node
  with room) up to `max_retries` times (system failures only; a flight that fails is a result, not
  an exception). Each ObjectRef resolves once, so the campaign stores each index exactly once;
  after the last retry the job comes back as an evaluation with status `died` on both sides.
* **No orphans.** Every process a task starts inherits `CPSDIFF_RAY_HOLDER=<worker pid>:<its start
  time>`. The built-in SITL and the physics bridge exit by themselves once their parent is gone
  (their parent check sees the Ray worker's death as it sees any parent's); on top of that, every
  task first kills, on its node, each tagged process whose holder is no longer alive (what a
  killed attempt left, real ArduCopter/PX4 binaries included), and at its end whatever of its
  own is still running; close() sweeps every node once more.
* **Logs.** `logs="auto"` (default): a task on the driver's node writes straight into the job's
  folder (`<db>.runs/<campaign>/<idx>/{a,b}`); a task elsewhere writes to a node-local temporary
  folder, returns it as a .tar.gz with the result, and the driver unpacks it into the job's folder
  (so the store's log folders are complete on the driver whatever ran where). `logs="ship"`: always
  ship (the only choice through a `ray://` client). `logs=DIR`: a folder mounted at the same path on
  every node (the driver included): idx's logs go to `DIR/<db>.runs/<campaign>/<idx>/{a,b}` and the
  store records those absolute paths.
"""
from __future__ import annotations

import fcntl
import hashlib
import io
import os
import shutil
import signal
import socket
import tarfile
import tempfile
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterable, Iterator

from harness.errors import InputError
from harness.flying.executor import MAX_INSTANCE, STOP_GRACE_S, Executor, FlightSetup, Job, failed_evaluation
from harness.flying.launch import InstancePool, instance_ports_free
from harness.model import Evaluation, Status

HOLDER_ENV = "CPSDIFF_RAY_HOLDER"
DEFAULT_CPUS_PER_TASK = 2.0
DEFAULT_MAX_RETRIES = 2
LOCK_WAIT_S = 600.0        # a task waits this long for two free instances on its node


def default_lock_dir() -> str:
    """Node-local folder of the per-instance lock files (one per user)."""
    return os.path.join(tempfile.gettempdir(), f"cpsdiff-instances-{os.getuid()}")


# -- instance numbers held by flock --------------------------------------------------------------
class NodeInstancePool(InstancePool):
    """SITL instance numbers lo..hi on this node, each held by an flock while this task flies it.

    `reserve(k)` holds the k lowest instances that no other holder has locked and whose ports are
    free, all or none, waiting (up to `wait_s`) while there are not k; `take()` hands them out (and
    reserves one more if asked for more); `release()` drops them all (so does death).
    """

    def __init__(self, lo: int, hi: int, lock_dir: str | None = None, wait_s: float = LOCK_WAIT_S) -> None:
        super().__init__(start=lo, count=hi - lo + 1)
        self.lo, self.hi, self.wait_s = lo, hi, wait_s
        self.lock_dir = lock_dir or default_lock_dir()
        os.makedirs(self.lock_dir, exist_ok=True)
        self._held: dict[int, int] = {}
        self._reserved: list[int] = []

    @property
    def held(self) -> list[int]:
        return sorted(self._held)

    def _try(self, i: int) -> bool:
        fd = os.open(os.path.join(self.lock_dir, f"instance-{i}.lock"), os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        if not instance_ports_free(i):        # someone outside the locks (or an orphan) has its ports
            os.close(fd)
            return False
        self._held[i] = fd
        return True

    def reserve(self, k: int = 2) -> list[int]:
        """Hold k instances at once, or none (and wait): two tasks each holding one of the last two
        instances and waiting for a second would never fly. take() hands the reserved ones out first."""
        import random

        deadline = time.monotonic() + self.wait_s
        while True:
            got = []
            for i in range(self.lo, self.hi + 1):
                if len(got) == k:
                    break
                if i not in self._held and self._try(i):
                    got.append(i)
            if len(got) == k:
                self._reserved.extend(got)
                return got
            for i in got:
                os.close(self._held.pop(i))
            if time.monotonic() >= deadline:
                raise RuntimeError(f"no {k} free SITL instances in {self.lo}..{self.hi} on {socket.gethostname()} "
                                   f"after {self.wait_s:.0f} s (more paired runs on this node than instances / 2?)")
            time.sleep(0.1 + 0.3 * random.random())

    def take(self) -> int:
        if not self._reserved:
            self.reserve(1)
        return self._reserved.pop(0)

    def release(self) -> None:
        for fd in self._held.values():
            os.close(fd)
        self._held.clear()
        self._reserved.clear()


# -- process tags and the reaper -----------------------------------------------------------------
def _start_time(pid: int) -> str | None:
    """The process's start time (clock ticks since boot, /proc/PID/stat field 22), None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
    except (OSError, IndexError):
        return None
    if fields[0] == b"Z":
        return None                       # a zombie is dead; its children are orphans already
    return fields[19].decode()


def holder_tag(pid: int | None = None) -> str:
    """`pid:start time` of a process (default this one): names it even after its pid is reused."""
    pid = os.getpid() if pid is None else pid
    return f"{pid}:{_start_time(pid)}"


def tagged_processes() -> dict[int, str]:
    """pid -> holder tag of every process of ours started with CPSDIFF_RAY_HOLDER in its environment."""
    out: dict[int, str] = {}
    key = HOLDER_ENV.encode() + b"="
    me = os.getpid()
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == me:
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                env = f.read()
        except OSError:
            continue
        for entry in env.split(b"\0"):
            if entry.startswith(key):
                out[int(d)] = entry[len(key):].decode(errors="replace")
                break
    return out


def _alive(tag: str) -> bool:
    pid, _, start = tag.partition(":")
    try:
        return _start_time(int(pid)) == start
    except ValueError:
        return False


def reap_orphans(own_tag: str | None = None) -> list[int]:
    """SIGKILL (with its process group) every tagged process whose holder is dead, or, given `own_tag`,
    every process of that holder. Returns the pids killed."""
    killed = []
    for pid, tag in tagged_processes().items():
        if (own_tag is not None and tag == own_tag) or (own_tag is None and not _alive(tag)):
            # a launched process leads its own process group (start_new_session): kill the group with it
            try:
                if os.getpgid(pid) == pid:
                    os.killpg(pid, signal.SIGKILL)
                else:
                    os.kill(pid, signal.SIGKILL)
            except OSError:
                continue
            killed.append(pid)
    return killed


# -- code identity -------------------------------------------------------------------------------
PACKAGES = ("harness", "sitl", "aircraft")
_CODE_SUFFIXES = (".py", ".xml", ".parm", ".params")


def code_fingerprint() -> str:
    """A hash of the cpsdiff code this process would run (harness, sitl, aircraft: sources and model files)."""
    import harness

    root = Path(harness.__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pkg in PACKAGES:
        base = root / pkg
        for p in sorted(base.rglob("*")):
            if p.suffix in _CODE_SUFFIXES and "__pycache__" not in p.parts and p.is_file():
                h.update(p.relative_to(root).as_posix().encode() + b"\0")
                h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _probe() -> dict:
    """What the driver checks on every node: the code fingerprint; and it sweeps orphans there."""
    import harness

    reaped = reap_orphans()
    return {"host": socket.gethostname(), "fingerprint": code_fingerprint(), "harness": harness.__file__,
            "reaped": reaped}


# -- the task ------------------------------------------------------------------------------------
_WARM: dict = {}      # the Ray worker process's harness.flying.warm.WarmPool (it lives as long as the process)


def fly_job(setup: FlightSetup, job: Job, pool: InstancePool) -> Evaluation:
    """What a task does by default: fly the job's pair with this node's instances (warm, unless setup says not)."""
    if setup.warm and "pool" not in _WARM:
        from harness.flying.warm import WarmPool
        _WARM["pool"] = WarmPool()
    return setup.fly(job, pool, _WARM.get("pool"))


@dataclass(frozen=True)
class TaskConfig:
    """How a task flies: its node's instance range and lock folder, where logs go, the fly function."""

    lo: int
    hi: int
    lock_dir: str | None
    logs: str                       # "auto" | "ship" | an absolute folder shared by every node
    driver_node: str
    fly: Callable[[FlightSetup, Job, InstancePool], Evaluation] = fly_job
    wait_s: float = LOCK_WAIT_S


@dataclass
class TaskResult:
    evaluation: Evaluation
    logs: bytes | None              # the job's log folder as .tar.gz when shipped
    pid: int
    node: str
    host: str


def shared_log_dir(root: str, log_dir: str) -> str:
    """The job's folder under a shared log root: ROOT/<db>.runs/<campaign>/<idx>."""
    return os.path.join(root, *Path(log_dir).parts[-3:])


def _rebase(ev: Evaluation, old: str, new: str) -> Evaluation:
    """The evaluation with its runs' log folders moved from under `old` to under `new`."""
    def move(p: str) -> str:
        if p and (p == old or p.startswith(old.rstrip("/") + "/")):
            return new + p[len(old.rstrip("/")):]
        return p
    return replace(ev, a=replace(ev.a, log_dir=move(ev.a.log_dir)), b=replace(ev.b, log_dir=move(ev.b.log_dir)))


def _pack(folder: str) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz", compresslevel=1) as tar:
        if os.path.isdir(folder):
            for name in sorted(os.listdir(folder)):
                tar.add(os.path.join(folder, name), arcname=name)
    return buf.getvalue()


def unpack_logs(data: bytes, folder: str) -> None:
    """Unpack a shipped log folder into `folder` (replacing what an earlier attempt left there)."""
    if os.path.exists(folder):
        shutil.rmtree(folder, ignore_errors=True)
    os.makedirs(folder, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        try:
            tar.extractall(folder, filter="data")
        except TypeError:                   # Python < 3.11.4: no extraction filters; check the names
            for m in tar.getmembers():
                if m.name.startswith("/") or ".." in Path(m.name).parts or not (m.isfile() or m.isdir()):
                    raise ValueError(f"shipped logs: refusing member {m.name!r}") from None
            tar.extractall(folder)


def _evaluate(setup: FlightSetup, job: Job, cfg: TaskConfig) -> TaskResult:
    """One Ray task: sweep orphans, take two instances on this node, fly, hand back the evaluation."""
    import ray

    node = ray.get_runtime_context().get_node_id()
    reap_orphans()                              # what a killed attempt left on this node
    tag = holder_tag()
    os.environ[HOLDER_ENV] = tag                # inherited by every process this flight starts
    pool = NodeInstancePool(cfg.lo, cfg.hi, cfg.lock_dir, cfg.wait_s)
    ship = cfg.logs == "ship" or (cfg.logs == "auto" and node != cfg.driver_node)
    scratch = None
    if ship:
        scratch = tempfile.mkdtemp(prefix=f"cpsdiff-ray-{job.idx}-")
        run_dir = os.path.join(scratch, "run")
    elif cfg.logs == "auto":
        run_dir = job.log_dir
    else:
        run_dir = shared_log_dir(cfg.logs, job.log_dir)
    if os.path.exists(run_dir):
        shutil.rmtree(run_dir, ignore_errors=True)      # an earlier attempt's files
    t0 = time.monotonic()
    try:
        try:
            pool.reserve(2)                     # both instances of the pair at once
            ev = cfg.fly(setup, Job(job.idx, job.input, run_dir), pool)
        except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
            ev = failed_evaluation(Job(job.idx, job.input, run_dir), Status.ERROR,
                                   f"{type(exc).__name__}: {exc}", time.monotonic() - t0, setup.seed)
        logs = None
        if ship:
            logs = _pack(run_dir)
            ev = _rebase(ev, run_dir, job.log_dir)
        return TaskResult(ev, logs, os.getpid(), node, socket.gethostname())
    finally:
        reap_orphans(tag)                       # anything of ours the flight did not stop
        os.environ.pop(HOLDER_ENV, None)
        pool.release()
        if scratch:
            shutil.rmtree(scratch, ignore_errors=True)


# -- the executor --------------------------------------------------------------------------------
def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """InputError unless the cluster address (HOST:PORT, ray://HOST:PORT, or auto's) accepts a TCP
    connection: ray.init keeps retrying an address nobody listens on for minutes."""
    target = address
    if address == "auto":
        try:
            from ray._private.services import get_ray_address_from_environment
            target = get_ray_address_from_environment("auto", None)
        except Exception:  # noqa: BLE001 - private API, or no cluster: ray.init says why
            return
    host, sep, port = target.split("://", 1)[-1].rpartition(":")
    if not sep or not port.isdigit():
        raise InputError(f"--ray-address: {address!r} is not auto, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise InputError(f"--ray-address: no Ray cluster answers at {target} ({exc.strerror or exc}); start one "
                         f"with `ray start --head` (docs/ray.md)") from None


def _import_ray():
    try:
        import ray
    except ImportError:
        raise InputError("--executor ray: the ray package is not installed "
                         "(pip install 'cpsdiff[ray]', i.e. ray[default]>=2.9,<3)") from None
    return ray


class RayExecutor(Executor):
    """Runs each job as a Ray task (see the module docstring for ports, retries, orphans and logs).

    `address`: None starts a new local Ray instance, even where a cluster runs (unless ray is already
    initialised in this process, which is then used as it is), "auto" joins the cluster this node
    belongs to (`ray start`),
    "HOST:PORT" a cluster's head (GCS), "ray://HOST:10001" through Ray Client.
    `workers`: tasks in flight (default: the cluster's CPUs // cpus_per_task, at least 1).
    `instance_base`, `instances`: each node's SITL instance range (default base..500, ..255 when
    a real ArduCopter is compared). `check_code`: refuse a node whose cpsdiff code differs.
    """

    def __init__(self, address: str | None, workers: int | None, setup: FlightSetup, *,
                 cpus_per_task: float = DEFAULT_CPUS_PER_TASK, max_retries: int = DEFAULT_MAX_RETRIES,
                 instance_base: int = 0, instances: int | None = None, logs: str = "auto",
                 lock_dir: str | None = None, check_code: bool = True,
                 fly: Callable[[FlightSetup, Job, InstancePool], Evaluation] = fly_job) -> None:
        from harness.flying.launch import instance_limit
        top = instance_limit((setup.spec_a, setup.spec_b), MAX_INSTANCE)
        hi = top if instances is None else instance_base + instances - 1
        if instance_base < 0 or hi > top or hi - instance_base + 1 < 2:
            raise InputError(f"--instance-base: SITL instances {instance_base}..{hi} per node: need at least 2 "
                             f"within 0..{top}")
        if not cpus_per_task > 0:
            raise InputError(f"--ray-cpus-per-task: must be above 0, got {cpus_per_task}")
        if max_retries < 0:
            raise ValueError(f"max_retries: must be 0 or more, got {max_retries}")
        if workers is not None and workers < 1:
            raise ValueError(f"workers: must be at least 1, got {workers}")
        if logs not in ("auto", "ship"):
            if not os.path.isabs(logs):
                raise InputError(f"--ray-logs: {logs!r} is not auto, ship or an absolute folder shared by every node")
        ray = _import_ray()
        self.setup, self.cpus_per_task, self.max_retries = setup, float(cpus_per_task), int(max_retries)
        self.instance_base, self.instance_top = instance_base, hi
        self._owns_ray = False
        self._inflight: dict = {}
        if not ray.is_initialized():
            # ray.init replaces the driver's SIGTERM handler with sys.exit; cpsdiff's CLI turns SIGTERM
            # into KeyboardInterrupt (flights unwind, the campaign is marked interrupted): keep that
            keep = signal.getsignal(signal.SIGTERM) if threading.current_thread() is threading.main_thread() else None
            try:
                if address is None:
                    ray.init(address="local", include_dashboard=False, log_to_driver=False)
                else:
                    check_reachable(address)
                    ray.init(address=address, log_to_driver=False)
            except InputError:
                raise
            except Exception as exc:  # noqa: BLE001 - connection errors come in many types
                where = "a local Ray instance" if address is None else f"the Ray cluster at {address!r}"
                raise InputError(f"--ray-address: cannot start or reach {where}: "
                                 f"{str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__}"
                                 ) from None
            finally:
                if keep is not None:
                    signal.signal(signal.SIGTERM, keep)
            self._owns_ray = True
        try:
            client = bool(address and address.startswith("ray://"))
            if client and logs == "auto":
                logs = "ship"                   # through Ray Client the driver's folders are on no node
            nodes = [n for n in ray.nodes() if n.get("Alive")]
            biggest = max((n.get("Resources", {}).get("CPU", 0.0) for n in nodes), default=0.0)
            if biggest < self.cpus_per_task:
                raise InputError(f"--ray-cpus-per-task: a paired run asks for {self.cpus_per_task:g} CPUs, but the "
                                 f"largest Ray node has {biggest:g}")
            cpus = ray.cluster_resources().get("CPU", 0.0)
            self.slots = max(1, int(cpus // self.cpus_per_task))
            self.workers = self.slots if workers is None else int(workers)
            self.nodes = [n["NodeID"] for n in nodes]
            self.logs = logs
            self._setup_ref = ray.put(setup)
            self._cfg = TaskConfig(instance_base, hi, lock_dir, logs, ray.get_runtime_context().get_node_id(), fly)
            self._task = ray.remote(_evaluate).options(num_cpus=self.cpus_per_task, max_retries=self.max_retries,
                                                        retry_exceptions=False, name="cpsdiff.evaluate")
            if check_code:
                self._check_code()
        except BaseException:
            self.close()
            raise

    # -- per-node probes ---------------------------------------------------------------------
    def _on_every_node(self, timeout_s: float) -> list:
        ray = _import_ray()
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        probe = ray.remote(_probe)
        refs = [probe.options(num_cpus=0, max_retries=0,
                              scheduling_strategy=NodeAffinitySchedulingStrategy(n, soft=False)).remote()
                for n in self.nodes]
        ready, pending = ray.wait(refs, num_returns=len(refs), timeout=timeout_s)
        for r in pending:
            ray.cancel(r, force=True)
        out = []
        for r in ready:
            try:
                out.append(ray.get(r))
            except Exception:  # noqa: BLE001 - a node that went away meanwhile
                pass
        return out

    def _check_code(self) -> None:
        mine = code_fingerprint()
        for info in self._on_every_node(120.0):
            if info["fingerprint"] != mine:
                raise InputError(f"--executor ray: node {info['host']} runs other cpsdiff code (fingerprint "
                                 f"{info['fingerprint']} at {info['harness']}, the driver's is {mine}): install the "
                                 "same cpsdiff on every node (or pass check_code=False)")

    # -- Executor ---------------------------------------------------------------------------------
    def map(self, jobs: Iterable[Job]) -> Iterator[tuple[Job, Evaluation]]:
        ray = _import_ray()
        todo = sorted(jobs, key=lambda j: j.idx)
        todo.reverse()
        inflight = self._inflight
        try:
            while todo or inflight:
                while todo and len(inflight) < self.workers:
                    job = todo.pop()
                    inflight[self._task.remote(self._setup_ref, job, self._cfg)] = job
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    job = inflight.pop(ref)
                    yield job, self._result(ray, job, ref)
        finally:
            self._cancel()

    def _result(self, ray, job: Job, ref) -> Evaluation:
        from ray import exceptions as rx

        try:
            res: TaskResult = ray.get(ref)
        except rx.RayTaskError as exc:     # the task raised (it catches flight errors: a harness bug)
            first = str(exc).strip().splitlines()
            return failed_evaluation(job, Status.ERROR, f"Ray task failed: {first[-1] if first else exc}",
                                     seed=self.setup.seed)
        except rx.TaskCancelledError:
            raise KeyboardInterrupt from None
        except rx.RayError as exc:         # worker or node died, every retry included
            text = str(exc).strip().splitlines()
            why = f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")
            return failed_evaluation(job, Status.DIED, f"the Ray worker running it died "
                                     f"({self.max_retries + 1} attempts): {why}", seed=self.setup.seed)
        if res.logs is not None:
            unpack_logs(res.logs, job.log_dir)
        return res.evaluation

    def _cancel(self) -> None:
        """Cancel the tasks in flight (KeyboardInterrupt in each: its flight unwinds and stops its processes)."""
        if not self._inflight:
            return
        ray = _import_ray()
        refs = list(self._inflight)
        self._inflight.clear()
        for r in refs:
            try:
                ray.cancel(r)
            except Exception:  # noqa: BLE001
                pass
        ray.wait(refs, num_returns=len(refs), timeout=STOP_GRACE_S + 5.0)

    def close(self) -> None:
        try:
            import ray
        except ImportError:
            return
        if not ray.is_initialized():
            return
        self._cancel()
        if getattr(self, "nodes", None):
            try:
                self._on_every_node(10.0)        # sweep every node for orphans of killed attempts
            except Exception:  # noqa: BLE001
                pass
            self.nodes = []
        if self._owns_ray:
            self._owns_ray = False
            ray.shutdown()
