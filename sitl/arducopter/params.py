"""The built-in ArduCopter-like's parameters: MAVLink names, defaults (ArduPilot units) and the ranges
ArduCopter documents for them.

Follows the parameter tables (var_info) of ArduPilot 90700977: libraries/AC_WPNav/AC_WPNav.cpp
(WPNAV_*), AC_WPNav/AC_Loiter.cpp (LOIT_*), AC_AttitudeControl/AC_PosControl.cpp (PSC_*),
AC_AttitudeControl/AC_AttitudeControl.cpp and AC_AttitudeControl_Multi.cpp (ATC_*),
AP_Motors/AP_MotorsMulticopter.cpp (MOT_*), ArduCopter/Parameters.cpp (ANGLE_MAX, WP_YAW_BEHAVIOR,
LAND_*, RTL_*, AUTO_OPTIONS, DISARM_DELAY), AP_Mission/AP_Mission.cpp (MIS_OPTIONS),
AP_Arming/AP_Arming.cpp (ARMING_CHECK).

Data only (sitl/parameters.py reads it for the built-in process and for the harness's SPEC checks;
the modules of sitl/arducopter/ fly by it). Ranges are ArduPilot's own parameter documentation, the
@Range (or, where there is none, the @Values / @Bitmask) comments beside each parameter in those
files (Copter 4.6 / master of July 2025, the shared build). ArduPilot's own code does not enforce
@Range (it is what Mission Planner and QGroundControl hold a user to); the built-in does, so that a
value no ground station would send is refused before it is flown into a timeout that looks like a
finding.
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

from sitl.core import Renamed
from sitl.parameters import ParamRange, ParamTable

# Defaults, MAVLink names and ArduPilot units (cm, cm/s, cdeg ...). Sources: sitl/README.md.
DEFAULTS: dict[str, float] = {
    # waypoint navigation (AC_WPNav)
    "WPNAV_SPEED": 1000.0, "WPNAV_RADIUS": 200.0, "WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0,
    "WPNAV_ACCEL": 250.0, "WPNAV_ACCEL_Z": 100.0, "WPNAV_JERK": 1.0, "WPNAV_ACCEL_C": 0.0,
    "WP_YAW_BEHAVIOR": 2.0,
    # loiter / brake (AC_Loiter)
    "LOIT_SPEED": 1250.0, "LOIT_ACC_MAX": 500.0, "LOIT_BRK_ACCEL": 250.0, "LOIT_BRK_JERK": 500.0,
    # position controller (AC_PosControl)
    "PSC_POSXY_P": 1.0, "PSC_VELXY_P": 2.0, "PSC_VELXY_I": 1.0, "PSC_VELXY_D": 0.5,
    "PSC_VELXY_IMAX": 1000.0, "PSC_VELXY_FLTE": 5.0, "PSC_VELXY_FLTD": 5.0,
    "PSC_POSZ_P": 1.0, "PSC_VELZ_P": 5.0, "PSC_ACCZ_P": 0.5, "PSC_ACCZ_I": 1.0, "PSC_ACCZ_D": 0.0,
    "PSC_ACCZ_IMAX": 800.0, "PSC_ACCZ_FLTE": 20.0, "PSC_JERK_XY": 5.0, "PSC_JERK_Z": 5.0,
    "ANGLE_MAX": 3000.0,
    # attitude controller (AC_AttitudeControl / _Multi)
    "ATC_ANG_RLL_P": 4.5, "ATC_ANG_PIT_P": 4.5, "ATC_ANG_YAW_P": 4.5,
    "ATC_ACCEL_R_MAX": 110000.0, "ATC_ACCEL_P_MAX": 110000.0, "ATC_ACCEL_Y_MAX": 27000.0,
    "ATC_INPUT_TC": 0.15, "ATC_SLEW_YAW": 6000.0, "ATC_RATE_FF_ENAB": 1.0, "ATC_ANGLE_BOOST": 1.0,
    "ATC_THR_MIX_MIN": 0.1, "ATC_THR_MIX_MAX": 0.5,
    "ATC_RAT_RLL_P": 0.135, "ATC_RAT_RLL_I": 0.135, "ATC_RAT_RLL_D": 0.0036, "ATC_RAT_RLL_IMAX": 0.5,
    "ATC_RAT_RLL_FLTT": 20.0, "ATC_RAT_RLL_FLTE": 0.0, "ATC_RAT_RLL_FLTD": 20.0, "ATC_RAT_RLL_FF": 0.0,
    "ATC_RAT_PIT_P": 0.135, "ATC_RAT_PIT_I": 0.135, "ATC_RAT_PIT_D": 0.0036, "ATC_RAT_PIT_IMAX": 0.5,
    "ATC_RAT_PIT_FLTT": 20.0, "ATC_RAT_PIT_FLTE": 0.0, "ATC_RAT_PIT_FLTD": 20.0, "ATC_RAT_PIT_FF": 0.0,
    "ATC_RAT_YAW_P": 0.18, "ATC_RAT_YAW_I": 0.018, "ATC_RAT_YAW_D": 0.0, "ATC_RAT_YAW_IMAX": 0.5,
    "ATC_RAT_YAW_FLTT": 20.0, "ATC_RAT_YAW_FLTE": 2.5, "ATC_RAT_YAW_FLTD": 0.0, "ATC_RAT_YAW_FF": 0.0,
    # motors (AP_MotorsMulticopter)
    "MOT_SPIN_ARM": 0.10, "MOT_SPIN_MIN": 0.15, "MOT_SPIN_MAX": 0.95, "MOT_THST_EXPO": 0.65,
    "MOT_THST_HOVER": 0.35, "MOT_HOVER_LEARN": 2.0, "MOT_YAW_HEADROOM": 200.0, "MOT_SPOOL_TIME": 0.5,
    "MOT_PWM_MIN": 1000.0, "MOT_PWM_MAX": 2000.0,
    # landing, RTL, mission, arming
    "LAND_SPEED": 50.0, "LAND_SPEED_HIGH": 0.0, "LAND_ALT_LOW": 1000.0,
    "RTL_ALT": 1500.0, "RTL_SPEED": 0.0, "RTL_ALT_FINAL": 0.0, "RTL_LOIT_TIME": 5000.0,
    "RTL_CLIMB_MIN": 0.0, "RTL_CONE_SLOPE": 3.0,
    "MIS_OPTIONS": 4.0, "AUTO_OPTIONS": 0.0, "DISARM_DELAY": 10.0,
    "ARMING_CHECK": 1.0,        # 1 = all checks (AP_Arming); the built-in's only check is the mode
}

# Spellings newer ArduPilot uses for parameters this built-in keeps under their 4.6 names: master
# after the shared build (AC_WPNav's "SPD", index 14, m/s, "0 was SPEED") replaced WPNAV_SPEED (cm/s).
RENAMED: Mapping[str, Renamed] = MappingProxyType({"WP_SPD": Renamed("WPNAV_SPEED", 100.0)})

R = ParamRange
_RATE_RP = {"P": R(0.01, 0.5), "I": R(0.01, 2.0), "D": R(0.0, 0.05), "IMAX": R(0.0, 1.0), "FLTT": R(5.0, 100.0, "Hz"),
            "FLTE": R(0.0, 100.0, "Hz"), "FLTD": R(5.0, 100.0, "Hz"), "FF": R(0.0, 0.5)}
# RAT_YAW_FLTD documents 5..50 Hz, but its default is 0 (no D-term filter): 0 is taken too
_RATE_YAW = {"P": R(0.10, 2.50), "I": R(0.01, 1.0), "D": R(0.0, 0.02), "IMAX": R(0.0, 1.0), "FLTT": R(1.0, 50.0, "Hz"),
             "FLTE": R(0.0, 20.0, "Hz"), "FLTD": R(0.0, 50.0, "Hz"), "FF": R(0.0, 0.5)}

RANGES: Mapping[str, ParamRange] = MappingProxyType({
    # AC_WPNav
    "WPNAV_SPEED": R(10.0, 2000.0, "cm/s"), "WPNAV_RADIUS": R(5.0, 1000.0, "cm"),
    "WPNAV_SPEED_UP": R(10.0, 1000.0, "cm/s"), "WPNAV_SPEED_DN": R(10.0, 500.0, "cm/s"),
    "WPNAV_ACCEL": R(50.0, 500.0, "cm/s/s"), "WPNAV_ACCEL_Z": R(50.0, 500.0, "cm/s/s"),
    "WPNAV_JERK": R(1.0, 20.0, "m/s/s/s"), "WPNAV_ACCEL_C": R(0.0, 500.0, "cm/s/s"),
    "WP_YAW_BEHAVIOR": R(0.0, 3.0, whole=True),                     # @Values 0..3
    # AC_Loiter
    "LOIT_SPEED": R(20.0, 3500.0, "cm/s"), "LOIT_ACC_MAX": R(100.0, 981.0, "cm/s/s"),
    "LOIT_BRK_ACCEL": R(25.0, 250.0, "cm/s/s"), "LOIT_BRK_JERK": R(500.0, 5000.0, "cm/s/s/s"),
    # AC_PosControl
    "PSC_POSXY_P": R(0.5, 2.0), "PSC_VELXY_P": R(0.1, 6.0), "PSC_VELXY_I": R(0.02, 1.0), "PSC_VELXY_D": R(0.0, 1.0),
    "PSC_VELXY_IMAX": R(0.0, 4500.0, "cm/s/s"), "PSC_VELXY_FLTE": R(0.0, 100.0, "Hz"),
    "PSC_VELXY_FLTD": R(0.0, 100.0, "Hz"),
    "PSC_POSZ_P": R(1.0, 3.0), "PSC_VELZ_P": R(1.0, 8.0), "PSC_ACCZ_P": R(0.2, 1.5), "PSC_ACCZ_I": R(0.0, 3.0),
    "PSC_ACCZ_D": R(0.0, 0.4), "PSC_ACCZ_IMAX": R(0.0, 1000.0, "d%"), "PSC_ACCZ_FLTE": R(1.0, 100.0, "Hz"),
    "PSC_JERK_XY": R(1.0, 20.0, "m/s/s/s"), "PSC_JERK_Z": R(5.0, 50.0, "m/s/s/s"),
    "ANGLE_MAX": R(1000.0, 8000.0, "cdeg"),
    # AC_AttitudeControl, AC_AttitudeControl_Multi
    "ATC_ANG_RLL_P": R(3.0, 12.0), "ATC_ANG_PIT_P": R(3.0, 12.0), "ATC_ANG_YAW_P": R(3.0, 12.0),
    "ATC_ACCEL_R_MAX": R(0.0, 180000.0, "cdeg/s/s"), "ATC_ACCEL_P_MAX": R(0.0, 180000.0, "cdeg/s/s"),
    "ATC_ACCEL_Y_MAX": R(0.0, 72000.0, "cdeg/s/s"),
    "ATC_INPUT_TC": R(0.0, 1.0, "s"), "ATC_SLEW_YAW": R(500.0, 18000.0, "cdeg/s"),
    "ATC_RATE_FF_ENAB": R(0.0, 1.0, whole=True), "ATC_ANGLE_BOOST": R(0.0, 1.0, whole=True),   # @Values 0, 1
    "ATC_THR_MIX_MIN": R(0.1, 0.25), "ATC_THR_MIX_MAX": R(0.5, 0.9),
    **{f"ATC_RAT_RLL_{k}": r for k, r in _RATE_RP.items()},
    **{f"ATC_RAT_PIT_{k}": r for k, r in _RATE_RP.items()},
    **{f"ATC_RAT_YAW_{k}": r for k, r in _RATE_YAW.items()},
    # AP_MotorsMulticopter (SPIN_*: @Values only, "a number from 0 to 1")
    "MOT_SPIN_ARM": R(0.0, 1.0), "MOT_SPIN_MIN": R(0.0, 1.0), "MOT_SPIN_MAX": R(0.0, 1.0),
    "MOT_THST_EXPO": R(-1.0, 1.0), "MOT_THST_HOVER": R(0.2, 0.8), "MOT_HOVER_LEARN": R(0.0, 2.0, whole=True),
    "MOT_YAW_HEADROOM": R(0.0, 500.0, "PWM"), "MOT_SPOOL_TIME": R(0.0, 2.0, "s"),
    "MOT_PWM_MIN": R(0.0, 2000.0, "PWM"), "MOT_PWM_MAX": R(0.0, 2000.0, "PWM"),
    # ArduCopter/Parameters.cpp
    "LAND_SPEED": R(30.0, 200.0, "cm/s"), "LAND_SPEED_HIGH": R(0.0, 500.0, "cm/s"),
    "LAND_ALT_LOW": R(100.0, 10000.0, "cm"),
    "RTL_ALT": R(30.0, 300000.0, "cm"), "RTL_SPEED": R(0.0, 2000.0, "cm/s"), "RTL_ALT_FINAL": R(0.0, 1000.0, "cm"),
    "RTL_LOIT_TIME": R(0.0, 60000.0, "ms"), "RTL_CLIMB_MIN": R(0.0, 3000.0, "cm"), "RTL_CONE_SLOPE": R(0.0, 10.0),
    "MIS_OPTIONS": R(0.0, 7.0, whole=True),                         # @Bitmask bits 0..2
    "AUTO_OPTIONS": R(0.0, 255.0, whole=True),                      # @Bitmask bits 0, 1, 2, 7
    "DISARM_DELAY": R(0.0, 127.0, "s"),
    "ARMING_CHECK": R(0.0, float(2 ** 20 - 1), whole=True),         # @Bitmask bits 0..19
})

TABLE = ParamTable("arducopter", MappingProxyType(DEFAULTS), RANGES, RENAMED, MappingProxyType({"WP_SPD": "m/s"}),
                   "ArduCopter's documented @Range")
