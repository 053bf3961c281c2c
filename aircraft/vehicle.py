"""The JSBSim IRIS+ as a Python vehicle: four motor commands in, one physics step, the state out.

    v = Vehicle(Home(47.397742, 8.545594, 488.0))
    s = v.step((0.55, 0.55, 0.55, 0.55))    # one step of v.dt seconds

Motor order is the quad-X canonical one, the same for ArduCopter (M1..M4 on SERVO1..4)
and PX4 (outputs 0..3): 0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW
(spin seen from above). Each command is a normalised ESC input 0..1 (0 = motor off,
1 = full pack voltage); values outside are clipped.

The model is loaded from this repository (``aircraft/<model>/<model>.xml`` with its engine
and propeller files in ``aircraft/<model>/engine``), never from the jsbsim package's folders.

Wind: the steady wind and the 1-cos gust of :class:`aircraft.wind.Wind` are computed here in
Python and written into JSBSim's ``atmosphere/wind-{north,east,down}-fps`` (the steady value
once, the gust profile at every step of its window). JSBSim's own ``atmosphere/cosine-gust/*``
is not used: it would have to be triggered at the start time from here anyway, and computing
the profile directly keeps the gust's shape and timing exact and visible in ``state.wind_ned``.

Where `make setup` built aircraft/_vehicle.c, `step` runs there (`compiled`; aircraft/native.py):
the same operations in the same order, the same VehicleState bit for bit (tests/test_aircraft_model.py
compares both).
"""
from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import jsbsim

from aircraft import native
from aircraft.geo import Home, earth_radii
from aircraft.wind import Gust, Wind, from_direction_to_ned

_vehicle = native.load("aircraft._vehicle")     # Vehicle.step in C (setup.py; optional: else Python)

__all__ = ["Vehicle", "VehicleState", "MODELS_DIR"]

MODELS_DIR = Path(__file__).resolve().parent

_FT = 0.3048                 # m per ft
_LBF = 4.4482216152605       # N per lbf
_G0 = 9.80665
_SETTLE_S = 1.0              # seconds of physics run before time 0, motors off, to rest on the legs
_TWO_PI = 2.0 * math.pi


@dataclass(slots=True)
class VehicleState:
    """Ground-truth state after a physics step. Units SI; frames NED (earth) and FRD (body)."""

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float                                     # AMSL, of the centre of gravity
    pos_ned: tuple[float, float, float]              # m from home (down negative when above home)
    vel_ned: tuple[float, float, float]              # m/s, ground-relative
    quat: tuple[float, float, float, float]          # [w, x, y, z], body FRD -> NED
    euler: tuple[float, float, float]                # roll, pitch, yaw (rad); yaw 0 = north, in (-pi, pi]
    gyro: tuple[float, float, float]                 # body rates p, q, r (rad/s, FRD, inertial)
    accel_body: tuple[float, float, float]           # specific force (m/s^2, FRD); level at rest ~ [0, 0, -9.81]
    motor_rpm: tuple[float, float, float, float]
    motor_current_a: tuple[float, float, float, float]   # per motor, at its applied voltage (see battery_current_a)
    on_ground: bool                                  # a leg is touching the ground
    wind_ned: tuple[float, float, float]             # m/s, where the air goes


class _QuietLogger(jsbsim.FGLogger):
    """Drops JSBSim's start-up chatter; keeps warnings and errors (printed to stderr)."""

    def __init__(self) -> None:
        super().__init__()
        self._level = jsbsim.LogLevel.BULK
        self._parts: list[str] = []

    def set_level(self, level) -> None:
        self._level = level
        self._parts = []

    def file_location(self, filename: str, line: int) -> None:
        if self._level >= jsbsim.LogLevel.WARN:
            self._parts.append(f"{filename}:{line}: ")

    def message(self, message: str) -> None:
        if self._level >= jsbsim.LogLevel.WARN:
            self._parts.append(message)

    def format(self, format) -> None:  # noqa: A002 - JSBSim's callback name
        pass

    def flush(self) -> None:
        if self._parts:
            sys.stderr.write("JSBSim: " + "".join(self._parts).rstrip() + "\n")
            self._parts = []


_QUIET = _QuietLogger()


def _make_reader(getters, home: Home, deg_n: float, deg_e: float):
    """A function (t, wind_ned) -> VehicleState reading the JSBSim properties `getters` (the order of
    `Vehicle._build`'s paths). A closure, so that the 400 Hz read costs no attribute look-ups."""
    (g_lat, g_lon, g_alt, g_vn, g_ve, g_vd, g_phi, g_theta, g_psi, g_p, g_q, g_r, g_ax, g_ay, g_az,
     g_r0, g_r1, g_r2, g_r3, g_i0, g_i1, g_i2, g_i3, g_gx, g_gy, g_gz) = getters
    h_lat, h_lon, h_alt = home.lat_deg, home.lon_deg, home.alt_m
    cos, sin = math.cos, math.sin
    pi, two_pi = math.pi, _TWO_PI
    ft = _FT
    state = VehicleState

    def read(t: float, wind_ned) -> VehicleState:
        lat = g_lat()
        lon = g_lon()
        alt = g_alt()
        phi = g_phi()
        theta = g_theta()
        psi = g_psi()
        cr, sr = cos(0.5 * phi), sin(0.5 * phi)
        cp, sp = cos(0.5 * theta), sin(0.5 * theta)
        cy, sy = cos(0.5 * psi), sin(0.5 * psi)
        qw = cr * cp * cy + sr * sp * sy
        if qw < 0.0:
            quat = (-qw, -(sr * cp * cy - cr * sp * sy), -(cr * sp * cy + sr * cp * sy), -(cr * cp * sy - sr * sp * cy))
        else:
            quat = (qw, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
        # yaw wrapped to (-pi, pi]
        yaw = psi - two_pi if psi > pi else (psi + two_pi if psi <= -pi else psi)
        gx = g_gx()
        gy = g_gy()
        gz = g_gz()
        return state(
            t, lat, lon, alt,
            ((lat - h_lat) * deg_n, (lon - h_lon) * deg_e, h_alt - alt),
            (g_vn() * ft, g_ve() * ft, g_vd() * ft),
            quat,
            (phi, theta, yaw),
            (g_p(), g_q(), g_r()),
            (g_ax() * ft, g_ay() * ft, g_az() * ft),
            (g_r0(), g_r1(), g_r2(), g_r3()),
            (g_i0(), g_i1(), g_i2(), g_i3()),
            (gx * gx + gy * gy + gz * gz) > 1e-8,
            wind_ned,
        )

    return read


@dataclass(frozen=True)
class _ModelInfo:
    """The figures of a model read from its XML files (for helpers; JSBSim reads the same files)."""

    mass_kg: float
    kv: float
    resistance: float
    no_load_a: float
    max_volts: float
    diameter_m: float
    ct0: float
    cp0: float
    leg_z_m: float            # lowest contact point below the CG (m, positive)
    spring_n_m: float         # sum of contact spring coefficients


def _read_model_info(model_dir: Path, model: str) -> _ModelInfo:
    root = ET.parse(model_dir / f"{model}.xml").getroot()
    mass = float(root.find("mass_balance/emptywt").text)
    contacts = root.findall("ground_reactions/contact")
    leg_z = max(-float(c.find("location/z").text) for c in contacts)
    # the contacts the vehicle stands on: the lowest ones (crash points higher up never touch)
    spring = sum(float(c.find("spring_coeff").text) for c in contacts
                 if -float(c.find("location/z").text) > leg_z - 1e-3)
    engine = root.find("propulsion/engine")
    eng = ET.parse(model_dir / "engine" / f"{engine.get('file')}.xml").getroot()
    prop = ET.parse(model_dir / "engine" / f"{engine.find('thruster').get('file')}.xml").getroot()

    def first_row(name: str) -> float:
        for table in prop.findall("table"):
            if table.get("name") == name:
                return float(table.find("tableData").text.split()[1])
        raise ValueError(f"{model}: propeller has no {name} table")

    d = float(prop.find("diameter").text)
    unit = (prop.find("diameter").get("unit") or "IN").upper()
    d_m = d * 0.0254 if unit == "IN" else d * _FT if unit == "FT" else d
    return _ModelInfo(
        mass_kg=mass, kv=float(eng.find("velocityconstant").text),
        resistance=float(eng.find("coilresistance").text), no_load_a=float(eng.find("noloadcurrent").text),
        max_volts=float(eng.find("maxvolts").text), diameter_m=d_m,
        ct0=first_row("C_THRUST"), cp0=first_row("C_POWER"), leg_z_m=leg_z, spring_n_m=spring,
    )


class Vehicle:
    """A JSBSim multicopter stepped at a fixed rate, at rest on the ground at `home` at time 0.

    `step(motors)` advances one physics step of `dt` and returns the new :class:`VehicleState`.
    The same inputs always give bit-identical states (JSBSim is deterministic; there is no noise
    in the physics; sensor noise lives in :mod:`aircraft.sensors`).
    """

    def __init__(self, home: Home, *, rate_hz: float = 400.0, wind: Wind | None = None,
                 model: str = "iris_plus", compiled: bool | None = None) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        model_dir = MODELS_DIR / model
        if not (model_dir / f"{model}.xml").is_file():
            raise ValueError(f"unknown vehicle model {model!r}: no file {model_dir / (model + '.xml')}")
        self.home = home
        self.model = model
        self._use_c = native.use(_vehicle, compiled)      # None: unless CPSDIFF_PURE_PYTHON=1
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self._model_dir = model_dir
        self._info = _read_model_info(model_dir, model)
        rm, rn = earth_radii(math.radians(home.lat_deg))
        self._deg_n = math.radians(1.0) * rm                                   # m per degree of latitude
        self._deg_e = math.radians(1.0) * rn * math.cos(math.radians(home.lat_deg))
        self._wind: Wind | None = None
        self._steady_ne = (0.0, 0.0)
        self._gust_ne = (0.0, 0.0)
        self._gust: Gust | None = None
        self._wind_ned = (0.0, 0.0, 0.0)
        self._wind_written: tuple[float, float, float] | None = None
        self.fdm: jsbsim.FGFDMExec
        self.state: VehicleState
        self.set_wind(wind)
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _build(self) -> None:
        """Create the JSBSim executive, load the model, set the initial conditions."""
        previous = jsbsim.get_logger()
        jsbsim.set_logger(_QUIET)
        try:
            fdm = jsbsim.FGFDMExec(str(MODELS_DIR))
            fdm.set_debug_level(0)
            fdm.set_aircraft_path(str(MODELS_DIR))
            fdm.set_engine_path(str(self._model_dir / "engine"))
            fdm.set_systems_path(str(self._model_dir))
            if not fdm.load_model(self.model):
                raise RuntimeError(f"JSBSim could not load {self._model_dir / (self.model + '.xml')}")
            fdm.disable_output()
            fdm.set_dt(self.dt)
            info = self._info
            h = self.home
            fdm["ic/lat-geod-deg"] = h.lat_deg
            fdm["ic/long-gc-deg"] = h.lon_deg
            fdm["ic/terrain-elevation-ft"] = h.alt_m / _FT
            # the CG where the legs carry the weight (springs compressed by m g / k)
            sag = info.mass_kg * _G0 / info.spring_n_m
            fdm["ic/h-agl-ft"] = (info.leg_z_m - sag) / _FT
            fdm["ic/psi-true-deg"] = 0.0
            fdm["ic/u-fps"] = fdm["ic/v-fps"] = fdm["ic/w-fps"] = 0.0
            fdm["ic/p-rad_sec"] = fdm["ic/q-rad_sec"] = fdm["ic/r-rad_sec"] = 0.0
            if not fdm.run_ic():
                raise RuntimeError("JSBSim run_ic failed")
        finally:
            jsbsim.set_logger(previous)
        self.fdm = fdm
        pm = fdm.get_property_manager()

        def node(path: str):
            n = pm.get_node(path)
            if n is None:
                raise RuntimeError(f"{self.model}: JSBSim property {path} missing")
            return n

        self._esc_set = tuple(node(f"fcs/esc-cmd-norm[{i}]").set_double_value for i in range(4))
        self._wind_set = tuple(node(f"atmosphere/wind-{a}-fps").set_double_value
                               for a in ("north", "east", "down"))
        paths = (
            "position/lat-geod-deg", "position/long-gc-deg", "position/h-sl-meters",
            "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
            "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
            "velocities/pi-rad_sec", "velocities/qi-rad_sec", "velocities/ri-rad_sec",
            "accelerations/a-pilot-x-ft_sec2", "accelerations/a-pilot-y-ft_sec2",
            "accelerations/a-pilot-z-ft_sec2",
            "propulsion/engine[0]/propeller-rpm", "propulsion/engine[1]/propeller-rpm",
            "propulsion/engine[2]/propeller-rpm", "propulsion/engine[3]/propeller-rpm",
            "propulsion/engine[0]/current-amperes", "propulsion/engine[1]/current-amperes",
            "propulsion/engine[2]/current-amperes", "propulsion/engine[3]/current-amperes",
            "forces/fbx-gear-lbs", "forces/fby-gear-lbs", "forces/fbz-gear-lbs",
        )
        self._get = tuple(node(p).get_double_value for p in paths)
        self._read_fn = _make_reader(self._get, self.home, self._deg_n, self._deg_e)
        self._run = fdm.run
        h = self.home
        self._c_step = (_vehicle.Stepper(self._esc_set, fdm.run, self._get, (h.lat_deg, h.lon_deg, h.alt_m),
                                         self._deg_n, self._deg_e, VehicleState).step
                        if self._use_c else None)

    @property
    def compiled(self) -> bool:
        """True if `step` runs in C (aircraft/_vehicle.c)."""
        return self._c_step is not None

    def reset(self) -> None:
        """Back to rest on the ground at home, motors off, time 0 (the wind setting is kept)."""
        self._build()
        self._wind_written = None
        self._apply_wind(0.0)
        for s in self._esc_set:
            s(0.0)
        run = self._run
        for _ in range(int(round(_SETTLE_S / self.dt))):
            run()
        self._steps = 0
        self._cmd = (0.0, 0.0, 0.0, 0.0)
        self.time_s = 0.0
        self._apply_wind(0.0)
        self.state = self._read(0.0)

    # ------------------------------------------------------------------ wind
    def set_wind(self, wind: Wind | None) -> None:
        """Steady wind plus optional 1-cos gust; `Gust.start_s` counts from time 0 of this vehicle.

        The gust adds `speed * (1 - cos(2 pi tau / duration)) / 2` (tau = time since its start)
        from its own direction during [start_s, start_s + duration_s], and nothing outside.
        """
        self._wind = wind
        if wind is None:
            self._steady_ne = (0.0, 0.0)
            self._gust = None
        else:
            self._steady_ne = from_direction_to_ned(wind.direction_deg, wind.speed_mps)
            g = wind.gust
            self._gust = g if (g is not None and g.duration_s > 0.0 and g.speed_mps != 0.0) else None
            if self._gust is not None:
                self._gust_ne = from_direction_to_ned(g.direction_deg, 1.0)
        if hasattr(self, "_wind_set"):
            self._apply_wind(self.time_s)
            self.state = _copy(self.state, self.state.time_s, self._wind_ned)

    def wind_at(self, t: float) -> tuple[float, float, float]:
        """Wind (NED m/s, where the air goes) of the current setting at simulation time `t`."""
        n, e = self._steady_ne
        g = self._gust
        if g is not None:
            tau = t - g.start_s
            if 0.0 <= tau <= g.duration_s:
                k = 0.5 * g.speed_mps * (1.0 - math.cos(_TWO_PI * tau / g.duration_s))
                n += k * self._gust_ne[0]
                e += k * self._gust_ne[1]
        return (n, e, 0.0)

    def _apply_wind(self, t: float) -> None:
        w = self.wind_at(t)
        self._wind_ned = w
        if w != self._wind_written:
            ws = self._wind_set
            ws[0](w[0] / _FT)
            ws[1](w[1] / _FT)
            ws[2](w[2] / _FT)
            self._wind_written = w

    # ------------------------------------------------------------------ stepping
    def step(self, motors: Sequence[float]) -> VehicleState:
        """Set the four ESC commands (0..1, canonical order), advance one step of `dt`, return the state."""
        c = self._c_step
        if c is not None:
            if self._gust is not None:
                self._apply_wind(self.time_s)
            n = self._steps + 1
            t = n * self.dt
            r = c(motors, t, self._wind_ned)      # None: not four floats, the Python step below
            if r is not None:
                self._steps = n
                self.time_s = t
                self.state, self._cmd = r
                return self.state
        m0, m1, m2, m3 = motors
        # NaN maps to 0 (motor off: NaN > 0 is false); JSBSim clips to 0..1 as well
        m0 = m0 if m0 > 0.0 else 0.0
        m1 = m1 if m1 > 0.0 else 0.0
        m2 = m2 if m2 > 0.0 else 0.0
        m3 = m3 if m3 > 0.0 else 0.0
        cmd = (m0 if m0 < 1.0 else 1.0, m1 if m1 < 1.0 else 1.0, m2 if m2 < 1.0 else 1.0, m3 if m3 < 1.0 else 1.0)
        e0, e1, e2, e3 = self._esc_set
        e0(cmd[0])
        e1(cmd[1])
        e2(cmd[2])
        e3(cmd[3])
        self._cmd = cmd
        if self._gust is not None:
            self._apply_wind(self.time_s)
        self._run()
        n = self._steps + 1
        self._steps = n
        t = n * self.dt
        self.time_s = t
        self.state = s = self._read_fn(t, self._wind_ned)
        return s

    def rest(self) -> VehicleState:
        """Advance the clock one step of `dt` without stepping JSBSim: the vehicle stays as it rests.

        For a vehicle that has not been stepped since `reset` (on its legs, motors off, steady wind):
        JSBSim would move it by less than 1e-7 m and 1e-6 m/s^2 in a minute (rounding in its ground
        contact), so the state is the one after `reset` at the new time. A bridge answers an
        autopilot's boot (ArduCopter's 45 s before its EKF uses GPS) this way, at the cost of a reply.
        """
        if self._gust is not None:
            raise RuntimeError("a vehicle in a gust is not at rest: step it")
        n = self._steps + 1
        self._steps = n
        t = n * self.dt
        self.time_s = t
        s = self.state
        self.state = s = _copy(s, t, s.wind_ned)
        return s

    def _read(self, t: float) -> VehicleState:
        return self._read_fn(t, self._wind_ned)

    # ------------------------------------------------------------------ helpers
    @property
    def mass_kg(self) -> float:
        """All-up mass (kg) including any payload set on the model's point mass."""
        return self.fdm["inertia/weight-lbs"] * 0.45359237

    @property
    def battery_voltage_v(self) -> float:
        """Pack voltage the ESCs switch (V). Constant: the model has no discharge or sag curve."""
        return self._info.max_volts

    @property
    def battery_current_a(self) -> float:
        """Current drawn from the pack in the last step (A), for ideal ESCs.

        `state.motor_current_a` is each motor's own current at its applied voltage
        (max volts x command); an ideal ESC draws command x that from the pack, so the pack
        current is the sum of command_i x motor_current_i (negative when the motors brake and
        regenerate). At hover the pack current is about 0.55 of the summed motor currents.
        """
        c = self._cmd
        i = self.state.motor_current_a
        return c[0] * i[0] + c[1] * i[1] + c[2] * i[2] + c[3] * i[3]

    @property
    def cg_height_m(self) -> float:
        """Height of the centre of gravity above the ground when resting on the legs (m)."""
        info = self._info
        return info.leg_z_m - info.mass_kg * _G0 / info.spring_n_m

    @property
    def hover_throttle_estimate(self) -> float:
        """ESC command (0..1) that holds a level hover in still air at the current altitude.

        Solved from the model's own figures (motor Kv, R, I0, max volts; propeller CT and CP at
        J = 0; air density from JSBSim's atmosphere), the same equations JSBSim integrates:
        thrust m g / 4 = CT rho n^2 D^4 gives n; torque CP rho n^2 D^5 / (2 pi) gives the current
        I = torque * 2 pi Kv / 60 + I0; the voltage is rpm / Kv + I R, over max volts.
        """
        info = self._info
        rho = self.fdm["atmosphere/rho-slugs_ft3"] * 515.378818
        d = info.diameter_m
        n = math.sqrt(self.mass_kg * _G0 / 4.0 / (info.ct0 * rho * d ** 4))     # rev/s
        torque = info.cp0 * rho * n * n * d ** 5 / _TWO_PI
        current = torque * _TWO_PI * info.kv / 60.0 + info.no_load_a
        volts = n * 60.0 / info.kv + current * info.resistance
        return volts / info.max_volts


    def static_thrust_n(self, throttle: float = 1.0, seconds: float = 3.0) -> float:
        """Total static thrust (N) at `throttle` on all four motors, measured on a thrust stand.

        A separate copy of this vehicle (same model, home and rate; still air) is held on the
        ground by a 20 kg ballast on the model's payload point mass, so the propellers run at
        zero advance ratio; after `seconds` the four JSBSim thrusts are summed. This vehicle is
        not touched.
        """
        stand = Vehicle(self.home, rate_hz=self.rate_hz, model=self.model)
        stand.fdm["inertia/pointmass-weight-lbs[0]"] = 20.0 / 0.45359237
        cmd = (throttle, throttle, throttle, throttle)
        for _ in range(int(round(seconds / stand.dt))):
            stand.step(cmd)
        fdm = stand.fdm
        return sum(fdm[f"propulsion/engine[{i}]/thrust-lbs"] for i in range(4)) * _LBF

    @property
    def thrust_to_weight(self) -> float:
        """Static thrust at full throttle over the all-up weight (thrust stand, see static_thrust_n)."""
        return self.static_thrust_n(1.0) / (self.mass_kg * _G0)


def _copy(s: VehicleState, t: float, w: tuple[float, float, float]) -> VehicleState:
    """`s` at time `t` in wind `w` (the same tuples otherwise)."""
    return VehicleState(t, s.lat_deg, s.lon_deg, s.alt_m, s.pos_ned, s.vel_ned, s.quat, s.euler,
                        s.gyro, s.accel_body, s.motor_rpm, s.motor_current_a, s.on_ground, w)
