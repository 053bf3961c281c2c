"""Benchmark group `real`: the real autopilot binaries, per family and as a real-against-real campaign.

Runs where the binaries are: CPSDIFF_ARDUCOPTER / CPSDIFF_PX4, else the shared builds next to the
repository (../shared/autopilots; harness.flying.launch.real_autopilot). Each new figure is printed next to
the old way, measured in the same run (the machine is shared: compare within a run). Per family
(`real.arducopter.*`, `real.px4.*`; ArduCopter at SIM_RATE_HZ 800, PX4 at 250 Hz):

* ``flight_rtf`` / ``flight_rtf_stock``: real-time factor (simulated s per wall s) of Fig. 3's
  horizontal mission through the bridge and the whole harness, over the motors-running part of the
  flight, in the configuration campaigns fly (native logs off; PX4 ``mavlink=lean``) and in the stock
  one (ArduCopter logging DataFlash; PX4 logging ULog with its four MAVLink instances, ``mavlink=stock``);
* ``ceiling_rtf`` (lean) / ``ceiling_rtf_*`` (PX4 ``_nolog_stock_mavlink``; both ``_stock``): the binary
  idle against a trivial responder (a precomputed resting state; the autopilot's own limit), and
  ``autopilot_cpu_ms*``: the autopilot's CPU (all its threads) per simulated second in those runs;
* ``bridge_rtf`` / ``bridge_rtf_old``: idle against the bridge (the JsonServer / HilServer that `cpsdiff
  physics` runs, in a thread here) stepping JSBSim every frame (``--rest step``: what a frame in
  flight costs) with its new encoder (ArduCopter: float32 numbers; PX4: frames packed by
  aircraft.links.mavlink_frames) and its old one (the 17-digit text; pymavlink's packing,
  aircraft.links.reference); ArduCopter's ``bridge_rtf_python``: the same bridge all in Python where
  the C modules (aircraft/native.py: the reply and servo packets, the vehicle's step) are used; ``bridge_rtf_at_rest``: the new encoder with the vehicle held at rest
  (``--rest hold``, the default: what a boot costs); ``bridge_share*`` = bridge / ceiling in %;
  ``bridge_cpu_us*``: the bridge thread's CPU per physics step;
* ``start_to_armed_s``, ``disarm_to_exit_s``: the fixed cost of one run of the smoke mission in wall
  seconds: from launching the processes to the armed vehicle (boot, readiness, upload, read-back, the
  wait for the start time through the clock gate), and from the disarm to every process ended;
  ``start_to_armed_s_step`` the same with ``?rest=step`` (JSBSim stepped through the boot).

Idle runs alternate between the kinds, ROUNDS times; the best of each is reported (a shared machine
only ever makes a run slower). CPU figures are the least sensitive to the machine's other load.

And for the pair, real ArduCopter against real PX4 on the paper's input space (random search, seed 1,
CAMPAIGN_EVALS evaluations), next to the built-in pair on the same inputs:

* ``real.campaign.workersW.evaluations_per_min`` and ``builtin.campaign.workersW.evaluations_per_min``
  for W = 1 and 2, and ``real.campaign.workersW.builtin_ratio`` (built-in / real);
  ``real.campaign.workers2.evaluations_per_min_step``: the real campaign with ``?rest=step``.

Nothing is yielded where neither binary is found.
"""
from __future__ import annotations

import os
import select
import socket
import struct
import tempfile
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterator

from harness.benchmarks.measure import process_cpu_s, require_flown, thread_cpu_s

CEILING_S = 5.0          # wall seconds measured per idle run (after its warm-up)
ROUNDS = 2               # idle runs of each kind, alternating; the best of each is reported
AC_RATE_HZ = 800.0       # SIM_RATE_HZ of sitl/params/arducopter-iris.parm, what cpsdiff flies
CAMPAIGN_EVALS = 4       # evaluations per campaign figure
AC_WARMUP_S, PX4_WARMUP_S = 2.0, 5.0


@dataclass(frozen=True)
class Idle:
    """One idle run: its real-time factor and what it cost, per simulated second and per step."""

    rtf: float                 # simulated s per wall s
    autopilot_cpu_s: float     # the autopilot's CPU (all threads) per simulated s
    responder_cpu_us: float    # the responder's (bridge or trivial) thread CPU per physics step


def _measure(proc, thread: threading.Thread, steps: Callable[[], int], dt: float, warmup_s: float) -> Idle:
    """Wait `warmup_s`, then count steps, wall time and CPU over CEILING_S."""
    time.sleep(warmup_s)
    s0, w0, a0, r0 = steps(), time.monotonic(), process_cpu_s(proc.pid), thread_cpu_s(thread)
    time.sleep(CEILING_S)
    s1, w1, a1, r1 = steps(), time.monotonic(), process_cpu_s(proc.pid), thread_cpu_s(thread)
    n = s1 - s0
    if n <= 0:
        raise RuntimeError("the autopilot did not run in lockstep")
    sim = n * dt
    return Idle(sim / (w1 - w0), (a1 - a0) / sim, (r1 - r0) / n * 1e6)


def _best(runs: list[Idle]) -> Idle:
    """The best of each figure over runs (the machine's other load only makes a run slower)."""
    return Idle(max(r.rtf for r in runs), min(r.autopilot_cpu_s for r in runs),
                min(r.responder_cpu_us for r in runs))


def _flight_rtf(spec_text: str, log_dir: str, native_logs: bool = False) -> float:
    """Fly Fig. 3 horizontal; real-time factor over the motors-running part of the flight."""
    from harness.config import load_scenario
    from harness.flying.launch import InstancePool, parse_spec
    from harness.model import Input, Status
    from harness.flying.run import RunOptions, fly_one

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sc = load_scenario(os.path.join(root, "scenarios", "fig3.yaml"))
    mission = sc.mission("horizontal")
    samples: list[tuple[float, float]] = []

    def listener(m) -> None:
        if m.get_type() == "SERVO_OUTPUT_RAW" and m.servo1_raw > 1000:
            samples.append((m.time_usec / 1e6, time.monotonic()))

    opts = RunOptions(budgets=sc.budgets.to_watchdog(mission, sc.home), energy=sc.energy,
                      fence=sc.fence.to_watchdog(), seed=sc.seed, native_logs=native_logs)
    flight = fly_one(parse_spec(spec_text), Input(mission), sc.home, opts, log_dir,
                     InstancePool(start=248, count=8).take(), listener=listener)
    if flight.result.status is not Status.OK or len(samples) < 2:
        raise RuntimeError(f"{spec_text}: the benchmark flight ended {flight.result.status.value}: "
                           f"{flight.result.reason}")
    (s0, w0), (s1, w1) = samples[0], samples[-1]
    return (s1 - s0) / (w1 - w0)


def _responder(stop: threading.Event, serve) -> threading.Thread:
    t = threading.Thread(target=serve, args=(stop,), daemon=True)
    t.start()
    return t


def _arducopter_idle(binary: str, log_dir: str, responder: str = "float32", native_logs: bool = False,
                     rest: str = "step") -> Idle:
    """ArduCopter idle on the ground at AC_RATE_HZ for CEILING_S against the bridge or a trivial responder.

    `responder`: "trivial" answers every servo packet with a precomputed resting state whose
    timestamp advances 1/frame_rate per new frame; "float32" / "exact" is the bridge (the JsonServer
    `cpsdiff physics` runs, in a thread of this process) with that ReplyEncoder, stepping JSBSim;
    "float32-python" the same bridge all in Python where the C modules (aircraft/native.py) were built.
    `native_logs`: ArduCopter logs DataFlash (its default) or not (LOG_BACKEND_TYPE 0, as campaigns fly).
    `rest`: the bridge's --rest; "step" (JSBSim every frame, what a frame in flight costs) unless the
    figure is the boot's ("hold": disarmed on the ground the vehicle is held at rest).
    """
    from aircraft.physics import BridgeOptions, Stopper
    from aircraft.geo import Home
    from aircraft.links.ardupilot_json import JsonServer, decode_servo, port_for
    from harness.families.arducopter import arducopter_command
    from harness.flying.launch import InstancePool, Launched, parse_spec
    from harness.families.runfiles import fresh_dir
    from harness.flying.processes import start_process

    inst = InstancePool(start=240, count=8).take()   # ArduCopter: instances < 256
    home = Home(40.4222, -86.9322, 180.0)
    frames = [0]
    stop = threading.Event()
    if responder == "trivial":
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", port_for(inst)))
        head = '\n{"timestamp":'
        tail = (',"imu":{"gyro":[0.0,0.0,0.0],"accel_body":[0.0,0.0,-9.80665]},"position":[0.0,0.0,0.0],'
                '"quaternion":[1.0,0.0,0.0,0.0],"velocity":[0.0,0.0,0.0]}\n')

        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("ll", 0, 200_000))

        def serve(stop: threading.Event) -> None:
            # as lean as the bridge's loop: one blocking recvfrom and one sendto per frame
            last, t = None, 0.0
            reply = b""
            recv, send = sock.recvfrom, sock.sendto
            while not stop.is_set():
                try:
                    data, addr = recv(2048)
                except OSError:
                    continue
                pkt = decode_servo(data)
                if pkt is None:
                    continue
                rate, count, _ = pkt
                if count != last:
                    t = 0.0 if (last is None or count < last) else t + 1.0 / AC_RATE_HZ
                    last = count
                    reply = (head + repr(t) + tail).encode()
                    frames[0] += 1
                send(reply, addr)
        count = lambda: frames[0]          # noqa: E731
        close = sock.close
    else:
        numbers = "float32" if responder == "float32-python" else responder
        # "float32-python": the Python code even where the C modules were built (aircraft/native.py)
        server = JsonServer(BridgeOptions(instance=inst, home=home, rate_hz=AC_RATE_HZ, json_numbers=numbers,
                                          rest=rest), compiled=False if responder == "float32-python" else None)
        stopper = Stopper()

        def serve(stop: threading.Event) -> None:
            server.serve(stopper)
        count = lambda: server.core.steps  # noqa: E731

        def close() -> None:
            stopper.stop = True
    th = _responder(stop, serve)
    spec = parse_spec(f"arducopter:{binary}")
    work = fresh_dir(os.path.join(log_dir, "arducopter"))
    proc = start_process(arducopter_command(spec, inst, 9, home, work, native_logs=native_logs), log_dir, "arducopter",
                  cwd=work)
    launched = Launched([proc], ["arducopter"], log_dir)
    try:
        return _measure(proc, th, count, 1.0 / AC_RATE_HZ, AC_WARMUP_S)
    finally:
        launched.stop()
        stop.set()
        if responder != "trivial":
            close()
        th.join(2.0)
        if responder == "trivial":
            close()
        else:
            server.close()


def _px4_idle(build: str, log_dir: str, responder: str = "struct", mavlink: str = "lean",
              native_logs: bool = False, rest: str = "step") -> Idle:
    """PX4 idle on the ground for CEILING_S against the bridge or a trivial responder.

    `responder`: "trivial" answers each HIL_ACTUATOR_CONTROLS with the next resting HIL_SENSOR (a
    constant reading, the time advanced; a HIL_GPS every 0.1 s); "struct" / "pymavlink" is the
    bridge (a HilServer in a thread of this process) packing its frames with
    aircraft.links.mavlink_frames or with pymavlink (aircraft.links.reference). `mavlink` is the SPEC
    option (lean, gcs, stock), `native_logs` the ULog logger (SDLOG_BACKEND 0 without it), `rest` the
    bridge's --rest (as for _arducopter_idle).
    """
    from pymavlink.dialects.v20 import common as mavlink_dialect

    from aircraft.physics import BridgeOptions, Stopper
    from aircraft.geo import Home
    from aircraft.links.mavlink_frames import FramePacker
    from aircraft.links.px4_hil import CLOCK_START_US, FIELDS_ALL, GPS_EPOCH_US, HilServer, MavStream, port_for
    from aircraft.links.reference import pymavlink_batch
    from harness.families.px4 import prepare_px4
    from harness.flying.launch import InstancePool, Launched, parse_spec
    from harness.families.runfiles import fresh_dir
    from harness.flying.processes import start_process

    inst = InstancePool(start=240, count=8).take()
    stop = threading.Event()
    dt_us = 4000
    if responder == "trivial":
        lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lst.bind(("127.0.0.1", port_for(inst)))
        lst.listen(1)
        steps = [0]
        sensor = FramePacker(mavlink_dialect.MAVLink_hil_sensor_message, 1, 51)
        gps = FramePacker(mavlink_dialect.MAVLink_hil_gps_message, 1, 51)

        def serve(stop: threading.Event) -> None:
            while not stop.is_set():
                r, _, _ = select.select([lst], [], [], 0.2)
                if r:
                    break
            else:
                return
            conn, _ = lst.accept()
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            rx = MavStream((mavlink_dialect.MAVLink_hil_actuator_controls_message,))
            t = CLOCK_START_US
            lockstep = False

            def send() -> None:
                out = sensor.pack(t, 0.0, 0.0, -9.80665, 0.0, 0.0, 0.0, 0.21, 0.0, 0.42, 991.8, 0.0, 180.0, 13.8,
                                  FIELDS_ALL, 0)
                if (t - CLOCK_START_US) % 100_000 == 0:
                    out = gps.pack(GPS_EPOCH_US + t, 404222000, -869322000, 180000, 100, 150, 0, 0, 0, 0, 65535,
                                   3, 12, 0, 0) + out
                conn.sendall(out)

            send()
            while not stop.is_set():
                r, _, _ = select.select([conn], [], [], 0.2 if lockstep else dt_us / 1e6)
                got = False
                if r:
                    try:
                        data = conn.recv(65536)
                    except OSError:             # PX4 stopped: the measurement is over
                        return
                    if not data:
                        return
                    got = any(n == "HIL_ACTUATOR_CONTROLS" for n, _ in rx.feed(data))
                if got or (not lockstep and not r):      # lockstep once PX4 answers; free-running before
                    lockstep = lockstep or got
                    t += dt_us
                    steps[0] += 1
                    send()
            conn.close()
        count = lambda: steps[0]          # noqa: E731

        def close() -> None:
            lst.close()
    else:
        server = HilServer(BridgeOptions(link="px4-hil", instance=inst, home=Home(40.4222, -86.9322, 180.0),
                                         rate_hz=1e6 / dt_us, rest=rest))
        if responder == "pymavlink":
            server.batch = lambda state: pymavlink_batch(server, state)
        stopper = Stopper()

        def serve(stop: threading.Event) -> None:
            server.serve(stopper)
        count = lambda: server.core.steps  # noqa: E731

        def close() -> None:
            server.close()
    th = _responder(stop, serve)
    spec = parse_spec(f"px4:{build}?mavlink={mavlink}")
    work = fresh_dir(os.path.join(log_dir, "px4"))
    cmd, env = prepare_px4(spec, inst, 9, work, native_logs=native_logs)
    proc = start_process(cmd, log_dir, "px4", cwd=os.path.join(work, "rootfs"), env=env)
    launched = Launched([proc], ["px4"], log_dir)
    try:
        return _measure(proc, th, count, dt_us / 1e6, PX4_WARMUP_S)
    finally:
        launched.stop()
        stop.set()
        if responder != "trivial":
            stopper.stop = True
        th.join(2.0)
        close()


def _alternate(kinds: dict[str, Callable[[str], Idle]], tmp: str) -> dict[str, Idle]:
    """Run each kind ROUNDS times, alternating; the best figures of each."""
    runs: dict[str, list[Idle]] = {k: [] for k in kinds}
    for i in range(ROUNDS):
        for k, run in kinds.items():
            runs[k].append(run(os.path.join(tmp, f"{k}{i}")))
    return {k: _best(v) for k, v in runs.items()}


def _campaign_rate(scenario_file: str, specs: tuple[str, str] | None, workers: int, db: str) -> float:
    """Evaluations per minute of a CAMPAIGN_EVALS random campaign (seed 1) on the paper's input space."""
    from harness.campaigns.campaign import run_campaign
    from harness.config import load_scenario

    sc = load_scenario(scenario_file, {"a": specs[0], "b": specs[1]} if specs else None)
    summary = run_campaign(sc, "random", CAMPAIGN_EVALS, 1, db, workers=workers, instance_base=100)
    if summary.new != CAMPAIGN_EVALS:
        raise RuntimeError(f"{scenario_file}: {summary.new} of {CAMPAIGN_EVALS} evaluations flown")
    require_flown(summary, scenario_file)
    return 60.0 * summary.new / summary.wall_s


def real_autopilots() -> Iterator["Figure"]:
    """The real binaries: real-time factors and costs (new next to old), fixed cost per run, a real campaign's rate."""
    from harness.benchmarks.flight import smoke_fixed_cost
    from harness.benchmarks.registry import Figure
    from harness.flying.launch import real_autopilot

    ac = real_autopilot("arducopter")
    px4 = real_autopilot("px4")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if ac:
        with tempfile.TemporaryDirectory(prefix="cpsdiff-bench-") as tmp:
            flight = _flight_rtf(f"arducopter:{ac}", os.path.join(tmp, "flight"))
            flight_stock = _flight_rtf(f"arducopter:{ac}", os.path.join(tmp, "flight-stock"), native_logs=True)
            start, stop = smoke_fixed_cost(f"arducopter:{ac}", os.path.join(tmp, "cost"), 250)
            start_step, _ = smoke_fixed_cost(f"arducopter:{ac}?rest=step", os.path.join(tmp, "cost-step"), 250)
            idle = _alternate({
                "bridge": lambda d: _arducopter_idle(ac, d, "float32"),
                "bridge_python": lambda d: _arducopter_idle(ac, d, "float32-python"),
                "bridge_at_rest": lambda d: _arducopter_idle(ac, d, "float32", rest="hold"),
                "bridge_old": lambda d: _arducopter_idle(ac, d, "exact"),
                "ceiling": lambda d: _arducopter_idle(ac, d, "trivial"),
                "ceiling_stock": lambda d: _arducopter_idle(ac, d, "trivial", native_logs=True)}, tmp)
        yield from _family_figures(Figure, "arducopter", flight, flight_stock, idle, ("ceiling_stock",), "frame")
        yield Figure("real.arducopter.start_to_armed_s", start, "s")
        yield Figure("real.arducopter.start_to_armed_s_step", start_step, "s (JSBSim stepped at rest)")
        yield Figure("real.arducopter.disarm_to_exit_s", stop, "s")
    if px4:
        with tempfile.TemporaryDirectory(prefix="cpsdiff-bench-") as tmp:
            flight = _flight_rtf(f"px4:{px4}", os.path.join(tmp, "flight"))
            flight_stock = _flight_rtf(f"px4:{px4}?mavlink=stock", os.path.join(tmp, "flight-stock"), native_logs=True)
            start, stop = smoke_fixed_cost(f"px4:{px4}", os.path.join(tmp, "cost"), 251)
            start_step, _ = smoke_fixed_cost(f"px4:{px4}?rest=step", os.path.join(tmp, "cost-step"), 251)
            idle = _alternate({
                "bridge": lambda d: _px4_idle(px4, d, "struct"),
                "bridge_at_rest": lambda d: _px4_idle(px4, d, "struct", rest="hold"),
                "bridge_old": lambda d: _px4_idle(px4, d, "pymavlink"),
                "ceiling": lambda d: _px4_idle(px4, d, "trivial"),
                "ceiling_nolog_stock_mavlink": lambda d: _px4_idle(px4, d, "trivial", mavlink="stock"),
                "ceiling_stock": lambda d: _px4_idle(px4, d, "trivial", mavlink="stock", native_logs=True)}, tmp)
        yield from _family_figures(Figure, "px4", flight, flight_stock, idle,
                                   ("ceiling_nolog_stock_mavlink", "ceiling_stock"), "step")
        yield Figure("real.px4.start_to_armed_s", start, "s")
        yield Figure("real.px4.start_to_armed_s_step", start_step, "s (JSBSim stepped at rest)")
        yield Figure("real.px4.disarm_to_exit_s", stop, "s")
    if ac and px4:
        specs = (f"arducopter:{ac}", f"px4:{px4}")
        with tempfile.TemporaryDirectory(prefix="cpsdiff-bench-") as tmp:
            for workers in (1, 2):
                real = _campaign_rate(os.path.join(root, "scenarios", "paper-real.yaml"), specs, workers,
                                      os.path.join(tmp, f"real{workers}.db"))
                builtin = _campaign_rate(os.path.join(root, "scenarios", "paper.yaml"), None, workers,
                                         os.path.join(tmp, f"builtin{workers}.db"))
                yield Figure(f"real.campaign.workers{workers}.evaluations_per_min", real, "eval/min")
                yield Figure(f"builtin.campaign.workers{workers}.evaluations_per_min", builtin, "eval/min")
                yield Figure(f"real.campaign.workers{workers}.builtin_ratio", builtin / real, "x")
            step = _campaign_rate(os.path.join(root, "scenarios", "paper-real.yaml"),
                                  tuple(s + "?rest=step" for s in specs), 2, os.path.join(tmp, "real-step.db"))
            yield Figure("real.campaign.workers2.evaluations_per_min_step", step, "eval/min (JSBSim stepped at rest)")


def _family_figures(Figure, family: str, flight: float, flight_stock: float, idle: dict[str, Idle],
                    stock_kinds: tuple[str, ...], step: str) -> Iterator:
    """The figures of one family: flights, ceilings (lean and stock), bridge new and old, shares, CPU."""
    p = f"real.{family}."
    yield Figure(p + "flight_rtf", flight, "x real time")
    yield Figure(p + "flight_rtf_stock", flight_stock, "x real time")
    yield Figure(p + "flight_ratio", flight / flight_stock, "x (lean / stock)")
    ceiling = idle["ceiling"]
    yield Figure(p + "ceiling_rtf", ceiling.rtf, "x real time")
    for kind in stock_kinds:
        yield Figure(p + kind.replace("ceiling", "ceiling_rtf"), idle[kind].rtf, "x real time")
    yield Figure(p + "ceiling_ratio", ceiling.rtf / idle[stock_kinds[-1]].rtf, "x (lean / stock)")
    yield Figure(p + "autopilot_cpu_ms", 1e3 * ceiling.autopilot_cpu_s, "ms CPU per simulated s")
    for kind in stock_kinds:
        yield Figure(p + kind.replace("ceiling", "autopilot_cpu_ms"), 1e3 * idle[kind].autopilot_cpu_s,
                     "ms CPU per simulated s")
    bridges = tuple((k, s) for k, s in (("bridge", ""), ("bridge_python", "_python"), ("bridge_old", "_old"),
                                        ("bridge_at_rest", "_at_rest")) if k in idle)
    for kind, suffix in bridges:
        yield Figure(p + "bridge_rtf" + suffix, idle[kind].rtf, "x real time")
    for kind, suffix in bridges:
        yield Figure(p + "bridge_share" + suffix, 100.0 * idle[kind].rtf / ceiling.rtf, "% of ceiling_rtf")
    for kind, suffix in bridges:
        yield Figure(p + "bridge_cpu_us" + suffix, idle[kind].responder_cpu_us, f"us CPU per {step}")
    yield Figure(p + "trivial_cpu_us", ceiling.responder_cpu_us, f"us CPU per {step}")
