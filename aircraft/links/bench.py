"""Benchmark group `real`: the real autopilot binaries, per family and as a real-against-real campaign.

Runs where the binaries are: CPSDIFF_ARDUCOPTER / CPSDIFF_PX4, else the shared builds next to the
repository (../shared/autopilots; harness.launch.real_autopilot). Figures, per family (`real.arducopter.*`,
`real.px4.*`), measured in the configuration cpsdiff flies (ArduCopter at SIM_RATE_HZ 800, PX4 at 250 Hz):

* ``flight_rtf``: real-time factor (simulated s per wall s) of Fig. 3's horizontal mission through
  the bridge and the whole harness (ground station, clock gate, energy, watchdog), over the
  motors-running part of the flight;
* ``bridge_rtf`` / ``ceiling_rtf`` / ``bridge_share``: the binary idle against the bridge, against a
  trivial responder that only answers with a precomputed resting state (its ceiling), and bridge /
  ceiling in % (like for like: both idle, best of ROUNDS);
* ``start_to_armed_s``, ``disarm_to_exit_s``: the fixed cost of one run of the smoke mission in wall
  seconds: from launching the processes to the armed vehicle (boot, readiness, upload, read-back, the
  wait for the start time through the clock gate), and from the disarm to every process ended.

And for the pair, real ArduCopter against real PX4 on the paper's input space (random search, seed 1,
CAMPAIGN_EVALS evaluations), next to the built-in pair on the same inputs:

* ``real.campaign.workersW.evaluations_per_min`` and ``builtin.campaign.workersW.evaluations_per_min``
  for W = 1 and 2, and ``real.campaign.workersW.builtin_ratio`` (built-in / real).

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
from typing import Iterator

CEILING_S = 5.0          # wall seconds measured per idle run (after its first 2 s)
ROUNDS = 2               # idle runs of each kind, alternating; the best of each is reported
AC_RATE_HZ = 800.0       # SIM_RATE_HZ of sitl/params/arducopter-iris.parm, what cpsdiff flies
CAMPAIGN_EVALS = 4       # evaluations per campaign figure


def _flight_rtf(spec_text: str, log_dir: str) -> float:
    """Fly Fig. 3 horizontal; real-time factor over the motors-running part of the flight."""
    from harness.config import load_scenario
    from harness.launch import InstancePool, parse_spec
    from harness.model import Input, Status
    from harness.run import RunOptions, fly_one

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sc = load_scenario(os.path.join(root, "scenarios", "fig3.yaml"))
    mission = sc.mission("horizontal")
    samples: list[tuple[float, float]] = []

    def listener(m) -> None:
        if m.get_type() == "SERVO_OUTPUT_RAW" and m.servo1_raw > 1000:
            samples.append((m.time_usec / 1e6, time.monotonic()))

    opts = RunOptions(budgets=sc.budgets.to_watchdog(mission, sc.home), energy=sc.energy,
                      fence=sc.fence.to_watchdog(), seed=sc.seed)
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


def _arducopter_idle(binary: str, log_dir: str, trivial: bool, pipeline: bool = False) -> float:
    """ArduCopter idle on the ground at AC_RATE_HZ for CEILING_S: against the bridge or a trivial responder.

    The trivial responder answers every servo packet with a precomputed resting state whose
    timestamp advances 1/frame_rate per new frame; the bridge (the same JsonServer `cpsdiff physics`
    runs, in a thread of this process) steps JSBSim. Returns simulated seconds per wall second.
    """
    from aircraft.bridge import BridgeOptions, Stopper
    from aircraft.geo import Home
    from aircraft.links.ardupilot_json import JsonServer, decode_servo, port_for
    from harness.launch import InstancePool, Launched, _fresh_dir, _start, arducopter_command, parse_spec

    inst = InstancePool(start=240, count=8).take()   # ArduCopter: instances < 256
    home = Home(40.4222, -86.9322, 180.0)
    frames = [0]
    stop = threading.Event()
    if trivial:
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
        server = JsonServer(BridgeOptions(instance=inst, home=home, rate_hz=AC_RATE_HZ, pipeline=pipeline))
        stopper = Stopper()

        def serve(stop: threading.Event) -> None:
            server.serve(stopper)
        count = lambda: server.core.steps  # noqa: E731

        def close() -> None:
            stopper.stop = True
    th = _responder(stop, serve)
    spec = parse_spec(f"arducopter:{binary}")
    work = _fresh_dir(os.path.join(log_dir, "arducopter"))
    proc = _start(arducopter_command(spec, inst, 9, home, work), log_dir, "arducopter", cwd=work)
    launched = Launched([proc], ["arducopter"], log_dir)
    try:
        time.sleep(2.0)
        f0, w0 = count(), time.monotonic()
        time.sleep(CEILING_S)
        f1, w1 = count(), time.monotonic()
    finally:
        launched.stop()
        stop.set()
        if not trivial:
            close()
        th.join(2.0)
        if trivial:
            close()
        else:
            server.close()
    if f1 <= f0:
        raise RuntimeError(f"{binary}: no servo packets reached the {'responder' if trivial else 'bridge'}")
    return (f1 - f0) / AC_RATE_HZ / (w1 - w0)


def _px4_idle(build: str, log_dir: str) -> float:
    """PX4 idle on the ground for CEILING_S against the bridge (a HilServer in a thread of this process)."""
    from aircraft.bridge import BridgeOptions, Stopper
    from aircraft.geo import Home
    from aircraft.links.px4_hil import HilServer
    from harness.launch import InstancePool, Launched, _fresh_dir, _start, parse_spec, prepare_px4

    inst = InstancePool(start=240, count=8).take()
    server = HilServer(BridgeOptions(link="px4-hil", instance=inst, home=Home(40.4222, -86.9322, 180.0),
                                     rate_hz=250.0))
    stopper = Stopper()
    stop = threading.Event()
    th = _responder(stop, lambda _stop: server.serve(stopper))
    spec = parse_spec(f"px4:{build}")
    work = _fresh_dir(os.path.join(log_dir, "px4"))
    cmd, env = prepare_px4(spec, inst, 9, work)
    proc = _start(cmd, log_dir, "px4", cwd=os.path.join(work, "rootfs"), env=env)
    launched = Launched([proc], ["px4"], log_dir)
    try:
        time.sleep(5.0)
        s0, w0 = server.core.steps, time.monotonic()
        time.sleep(CEILING_S)
        s1, w1 = server.core.steps, time.monotonic()
    finally:
        launched.stop()
        stopper.stop = True
        th.join(2.0)
        server.close()
    if s1 <= s0:
        raise RuntimeError(f"{build}: PX4 did not run in lockstep against the bridge")
    return (s1 - s0) * server.core.dt / (w1 - w0)


def _px4_ceiling(build: str, log_dir: str) -> float:
    """PX4 against a responder that answers each HIL_ACTUATOR_CONTROLS with the next resting HIL_SENSOR."""
    from pymavlink.dialects.v20 import common as mavlink

    from harness.launch import InstancePool, Launched, _fresh_dir, _start, parse_spec, prepare_px4
    from aircraft.links.px4_hil import CLOCK_START_US, FIELDS_ALL, GPS_EPOCH_US, MavStream, port_for

    inst = InstancePool(start=240, count=8).take()   # ArduCopter: instances < 256
    lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    lst.bind(("127.0.0.1", port_for(inst)))
    lst.listen(1)
    steps = [0]
    dt_us = 4000

    def serve(stop: threading.Event) -> None:
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=51)
        while not stop.is_set():
            r, _, _ = select.select([lst], [], [], 0.2)
            if r:
                break
        else:
            return
        conn, _ = lst.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        rx = MavStream((mavlink.MAVLink_hil_actuator_controls_message,))
        t = CLOCK_START_US
        lockstep = False

        def send() -> None:
            out = mavlink.MAVLink_hil_sensor_message(t, 0.0, 0.0, -9.80665, 0.0, 0.0, 0.0, 0.21, 0.0, 0.42,
                                                     991.8, 0.0, 180.0, 13.8, FIELDS_ALL, 0).pack(mav)
            if (t - CLOCK_START_US) % 100_000 == 0:
                out = mavlink.MAVLink_hil_gps_message(GPS_EPOCH_US + t, 3, 404222000, -869322000, 180000, 100, 150,
                                                      0, 0, 0, 0, 65535, 12, 0, 0).pack(mav) + out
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

    stop = threading.Event()
    th = _responder(stop, serve)
    spec = parse_spec(f"px4:{build}")
    work = _fresh_dir(os.path.join(log_dir, "px4"))
    cmd, env = prepare_px4(spec, inst, 9, work)
    proc = _start(cmd, log_dir, "px4", cwd=os.path.join(work, "rootfs"), env=env)
    launched = Launched([proc], ["px4"], log_dir)
    try:
        time.sleep(5.0)
        s0, w0 = steps[0], time.monotonic()
        time.sleep(CEILING_S)
        s1, w1 = steps[0], time.monotonic()
    finally:
        launched.stop()
        stop.set()
        th.join(2.0)
        lst.close()
    if s1 <= s0:
        raise RuntimeError(f"{build}: PX4 did not run in lockstep against the trivial responder")
    return (s1 - s0) * dt_us / 1e6 / (w1 - w0)


def _fixed_cost(spec_text: str, log_dir: str, instance: int) -> tuple[float, float]:
    """(launch -> armed, disarm -> all processes ended) in wall seconds, flying smoke.yaml once."""
    from harness.config import load_scenario
    from harness.launch import parse_spec
    from harness.model import Input, Status
    from harness.run import RunOptions, fly_one

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sc = load_scenario(os.path.join(root, "scenarios", "smoke.yaml"))
    mission = sc.mission("smoke")
    marks: dict[str, float] = {}
    armed = [False]

    def listener(m) -> None:
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and m.type not in (6, 18):
            now = bool(m.base_mode & 128)
            if now and "armed" not in marks:
                marks["armed"] = time.monotonic()
            if armed[0] and not now and "disarmed" not in marks:
                marks["disarmed"] = time.monotonic()
            armed[0] = now

    budgets = sc.budgets.to_watchdog(mission, sc.home)
    opts = RunOptions(budgets=budgets, energy=sc.energy, fence=sc.fence.to_watchdog(), seed=sc.seed)
    t0 = time.monotonic()
    flight = fly_one(parse_spec(spec_text), Input(mission), sc.home, opts, log_dir, instance, listener=listener)
    t_end = time.monotonic()
    if flight.result.status is not Status.OK or "disarmed" not in marks:
        raise RuntimeError(f"{spec_text}: the smoke flight ended {flight.result.status.value}: {flight.result.reason}")
    return marks["armed"] - t0, t_end - marks["disarmed"]


def _campaign_rate(scenario_file: str, specs: tuple[str, str] | None, workers: int, db: str) -> float:
    """Evaluations per minute of a CAMPAIGN_EVALS random campaign (seed 1) on the paper's input space."""
    from harness.campaign import run_campaign
    from harness.config import load_scenario

    sc = load_scenario(scenario_file, {"a": specs[0], "b": specs[1]} if specs else None)
    summary = run_campaign(sc, "random", CAMPAIGN_EVALS, 1, db, workers=workers, instance_base=100)
    if summary.new != CAMPAIGN_EVALS:
        raise RuntimeError(f"{scenario_file}: {summary.new} of {CAMPAIGN_EVALS} evaluations flown")
    return 60.0 * summary.new / summary.wall_s


def real_autopilots() -> Iterator["Figure"]:
    """The real binaries: real-time factors, fixed cost per run, and a real-against-real campaign's rate."""
    from harness.bench import Figure
    from harness.launch import real_autopilot

    ac = real_autopilot("arducopter")
    px4 = real_autopilot("px4")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if ac:
        with tempfile.TemporaryDirectory(prefix="cpsdiff-bench-") as tmp:
            flight = _flight_rtf(f"arducopter:{ac}", os.path.join(tmp, "flight"))
            start, stop = _fixed_cost(f"arducopter:{ac}", os.path.join(tmp, "cost"), 250)
            # alternate, best of ROUNDS each: the machine is shared, single runs vary by +-30 %
            bridge = ceiling = 0.0
            for i in range(ROUNDS):
                bridge = max(bridge, _arducopter_idle(ac, os.path.join(tmp, f"bridge{i}"), trivial=False))
                ceiling = max(ceiling, _arducopter_idle(ac, os.path.join(tmp, f"ceiling{i}"), trivial=True))
        yield Figure("real.arducopter.flight_rtf", flight, "x real time")
        yield Figure("real.arducopter.bridge_rtf", bridge, "x real time")
        yield Figure("real.arducopter.ceiling_rtf", ceiling, "x real time")
        yield Figure("real.arducopter.bridge_share", 100.0 * bridge / ceiling, "%")
        yield Figure("real.arducopter.start_to_armed_s", start, "s")
        yield Figure("real.arducopter.disarm_to_exit_s", stop, "s")
    if px4:
        with tempfile.TemporaryDirectory(prefix="cpsdiff-bench-") as tmp:
            flight = _flight_rtf(f"px4:{px4}", os.path.join(tmp, "flight"))
            start, stop = _fixed_cost(f"px4:{px4}", os.path.join(tmp, "cost"), 251)
            bridge = ceiling = 0.0
            for i in range(ROUNDS):
                bridge = max(bridge, _px4_idle(px4, os.path.join(tmp, f"bridge{i}")))
                ceiling = max(ceiling, _px4_ceiling(px4, os.path.join(tmp, f"ceiling{i}")))
        yield Figure("real.px4.flight_rtf", flight, "x real time")
        yield Figure("real.px4.bridge_rtf", bridge, "x real time")
        yield Figure("real.px4.ceiling_rtf", ceiling, "x real time")
        yield Figure("real.px4.bridge_share", 100.0 * bridge / ceiling, "%")
        yield Figure("real.px4.start_to_armed_s", start, "s")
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
