"""Physics links: the wire formats through which an autopilot process flies the JSBSim vehicle.

Two links, the two that real SITL autopilots speak (facts in ../shared/PROTOCOLS.md):

* ``ardupilot-json`` (:mod:`aircraft.links.ardupilot_json`): ArduPilot SITL's "JSON" backend.
  The autopilot sends a binary servo packet to UDP 9002 + 10 x instance; the physics steps once
  and answers with one line of compact JSON (lockstep on frame_count). Its float32 reply line is
  written in C where ``make setup`` built :mod:`aircraft.links._json32` (the same bytes).
* ``px4-hil`` (:mod:`aircraft.links.px4_hil`): PX4's simulator MAVLink link. The physics is
  the TCP server on 4560 + instance; it sends HIL_SENSOR / HIL_GPS / HIL_STATE_QUATERNION and
  steps when HIL_ACTUATOR_CONTROLS answers (lockstep on time_usec).

The bridge process (:mod:`aircraft.bridge`, ``cpsdiff physics``) serves one Vehicle over one
link; the built-in autopilots' side of both links is :mod:`sitl.physics_client`.

Motor mapping, per family, explicit
-----------------------------------
The Vehicle's canonical quad-X order (see aircraft/vehicle.py) is
0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW (spin seen from above).

* ArduCopter, FRAME_CLASS 1 (quad) / FRAME_TYPE 1 (X) (AP_MotorsMatrix, MOTOR_FRAME_TYPE_X):
  M1 at +45 deg CCW, M2 at -135 deg CCW, M3 at -45 deg CW, M4 at +135 deg CW, output on
  SERVO1..4 = pwm[0..3] of the servo packet; 1000 us = motor off, 2000 us = full.
* PX4, airframe 10016 (none_iris), quad-X geometry: actuator outputs 0..3 = front-right CCW,
  rear-left CCW, front-left CW, rear-right CW; HIL_ACTUATOR_CONTROLS.controls[0..3] 0..1.

Both therefore map to the canonical order one to one. The tables below say so explicitly (one
entry per canonical motor: the channel that drives it) so that a family with another order is a
one-line change, and tests/test_bridges.py flies each channel and checks which way the airframe
rolls, pitches and yaws.
"""
from __future__ import annotations

from typing import Sequence

LINKS = ("ardupilot-json", "px4-hil")

PWM_MIN = 1000
PWM_MAX = 2000

# canonical motor i is driven by servo packet channel ARDUPILOT_CHANNEL_OF_MOTOR[i] (0 = SERVO1)
ARDUPILOT_CHANNEL_OF_MOTOR: tuple[int, int, int, int] = (0, 1, 2, 3)
# canonical motor i is driven by HIL_ACTUATOR_CONTROLS.controls[PX4_CHANNEL_OF_MOTOR[i]]
PX4_CHANNEL_OF_MOTOR: tuple[int, int, int, int] = (0, 1, 2, 3)

MOTOR_NAMES = ("front-right CCW", "rear-left CCW", "front-left CW", "rear-right CW")


def _unit(x: float) -> float:
    # max(0, x) also maps NaN to 0 (motor off)
    return min(1.0, max(0.0, x))


_SPAN = float(PWM_MAX - PWM_MIN)


def motors_from_pwm(pwm: Sequence[int]) -> tuple[float, float, float, float]:
    """Canonical motor commands 0..1 from an ArduPilot servo packet's pwm[] (µs; 0 = unused = off).

    Called once per physics frame: the clipping is written out (the values of _unit, whose
    min/max calls cost more than the rest of the conversion).
    """
    n = len(pwm)
    out = []
    for ch in ARDUPILOT_CHANNEL_OF_MOTOR:
        p = pwm[ch] if ch < n else 0
        if p <= 0:
            out.append(0.0)
            continue
        x = (p - PWM_MIN) / _SPAN
        out.append((x if x < 1.0 else 1.0) if x > 0.0 else 0.0)
    return out[0], out[1], out[2], out[3]


def pwm_from_motors(motors: Sequence[float], channels: int = 16) -> list[int]:
    """The servo packet pwm[] (µs) an ArduCopter quad-X outputs for canonical motor commands 0..1."""
    pwm = [0] * channels
    span = PWM_MAX - PWM_MIN
    for i, ch in enumerate(ARDUPILOT_CHANNEL_OF_MOTOR):
        pwm[ch] = int(PWM_MIN + span * _unit(motors[i]) + 0.5)
    return pwm


def motors_from_controls(controls: Sequence[float], armed: bool = True) -> tuple[float, float, float, float]:
    """Canonical motor commands 0..1 from HIL_ACTUATOR_CONTROLS.controls (all off while disarmed)."""
    if not armed:
        return 0.0, 0.0, 0.0, 0.0
    c0, c1, c2, c3 = PX4_CHANNEL_OF_MOTOR
    x0, x1, x2, x3 = controls[c0], controls[c1], controls[c2], controls[c3]
    # _unit written out (NaN > 0 is false: off)
    return ((x0 if x0 < 1.0 else 1.0) if x0 > 0.0 else 0.0, (x1 if x1 < 1.0 else 1.0) if x1 > 0.0 else 0.0,
            (x2 if x2 < 1.0 else 1.0) if x2 > 0.0 else 0.0, (x3 if x3 < 1.0 else 1.0) if x3 > 0.0 else 0.0)


def controls_from_motors(motors: Sequence[float], channels: int = 16) -> list[float]:
    """HIL_ACTUATOR_CONTROLS.controls for canonical motor commands 0..1."""
    out = [0.0] * channels
    for i, ch in enumerate(PX4_CHANNEL_OF_MOTOR):
        out[ch] = _unit(motors[i])
    return out
