"""The built-in PX4-like's parameters: names, defaults (PX4 units) and the ranges the real PX4 takes.

Follows the parameter definitions of PX4 02e73e3b (src/modules/mc_pos_control/*_params.yaml,
mc_att_control/mc_att_control_params.c, mc_rate_control/mc_rate_control_params.c, navigator,
commander, land_detector, sensors' IMU_* and control_allocator's CA_*) with the multicopter airframe
defaults of ROMFS/px4fmu_common/init.d/rc.mc_defaults and the IRIS rotor geometry of
ROMFS/px4fmu_common/init.d-posix/airframes/10016_none_iris.

Data only (sitl/parameters.py reads it for the built-in process and for the harness's SPEC checks;
the modules of sitl/px4/ fly by it). Ranges are the min / max (and, for an enumeration, the values) of the
parameter metadata of the build the built-in follows: PX4-Autopilot main 02e73e3b6f48 (2026-03-02),
../shared/autopilots/px4-main/parameters.json.xz, the same metadata cpsdiff holds a real PX4 SPEC
to (harness/families/px4.py check_px4_params). A bound the metadata leaves open is open here too.
MPC_USE_HTE, which that build no longer has, is the boolean it was (PX4 v1.14's metadata).
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

from sitl.parameters import ParamRange, ParamTable

DEFAULTS: dict[str, float] = {
    # trajectory / auto (mc_pos_control multicopter_autonomous_params, limits, takeoff_land)
    "MPC_XY_CRUISE": 5.0, "MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR": 3.0, "MPC_ACC_HOR_MAX": 5.0,
    "MPC_JERK_AUTO": 4.0, "MPC_XY_TRAJ_P": 0.5, "MPC_XY_ERR_MAX": 2.0,
    "MPC_Z_V_AUTO_UP": 3.0, "MPC_Z_V_AUTO_DN": 1.5, "MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.5,
    "MPC_ACC_UP_MAX": 4.0, "MPC_ACC_DOWN_MAX": 3.0,
    "MPC_TKO_SPEED": 1.5, "MPC_TKO_RAMP_T": 3.0, "MPC_LAND_SPEED": 0.7, "MPC_LAND_ALT1": 10.0,
    "MPC_LAND_ALT2": 5.0, "MPC_YAWRAUTO_MAX": 60.0, "MPC_YAW_MODE": 0.0,
    # position / velocity control
    "MPC_XY_P": 0.95, "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4, "MPC_XY_VEL_D_ACC": 0.2,
    "MPC_Z_P": 1.0, "MPC_Z_VEL_P_ACC": 4.0, "MPC_Z_VEL_I_ACC": 2.0, "MPC_Z_VEL_D_ACC": 0.0,
    "MPC_THR_HOVER": 0.5, "MPC_USE_HTE": 1.0, "MPC_THR_MIN": 0.12, "MPC_THR_MAX": 1.0,
    "MPC_THR_XY_MARG": 0.3, "MPC_TILTMAX_AIR": 45.0, "MPC_TILTMAX_LND": 12.0, "MPC_VELD_LP": 5.0,
    # attitude / rate control
    "MC_ROLL_P": 6.5, "MC_PITCH_P": 6.5, "MC_YAW_P": 2.8, "MC_YAW_WEIGHT": 0.4,
    "MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0, "MC_YAWRATE_MAX": 200.0,
    "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2, "MC_ROLLRATE_D": 0.003, "MC_ROLLRATE_FF": 0.0,
    "MC_ROLLRATE_K": 1.0, "MC_RR_INT_LIM": 0.3,
    "MC_PITCHRATE_P": 0.15, "MC_PITCHRATE_I": 0.2, "MC_PITCHRATE_D": 0.003, "MC_PITCHRATE_FF": 0.0,
    "MC_PITCHRATE_K": 1.0, "MC_PR_INT_LIM": 0.3,
    "MC_YAWRATE_P": 0.2, "MC_YAWRATE_I": 0.1, "MC_YAWRATE_D": 0.0, "MC_YAWRATE_FF": 0.0,
    "MC_YAWRATE_K": 1.0, "MC_YR_INT_LIM": 0.3,
    "IMU_GYRO_CUTOFF": 40.0, "IMU_DGYRO_CUTOFF": 30.0,
    # control allocation: 10016_none_iris airframe
    "CA_ROTOR0_PX": 0.1515, "CA_ROTOR0_PY": 0.245, "CA_ROTOR0_KM": 0.05,
    "CA_ROTOR1_PX": -0.1515, "CA_ROTOR1_PY": -0.1875, "CA_ROTOR1_KM": 0.05,
    "CA_ROTOR2_PX": 0.1515, "CA_ROTOR2_PY": -0.245, "CA_ROTOR2_KM": -0.05,
    "CA_ROTOR3_PX": -0.1515, "CA_ROTOR3_PY": 0.1875, "CA_ROTOR3_KM": -0.05,
    # navigator, RTL, commander
    # NAV_ACC_RAD, RTL_RETURN_ALT, RTL_DESCEND_ALT: ROMFS init.d/rc.mc_defaults (every multicopter
    # airframe, 10016_none_iris included); the parameter defaults (10 m, 60 m, 30 m) are fixed-wing's
    "NAV_ACC_RAD": 2.0, "NAV_MC_ALT_RAD": 0.8, "MIS_TAKEOFF_ALT": 2.5,
    "RTL_RETURN_ALT": 30.0, "RTL_DESCEND_ALT": 10.0, "RTL_LAND_DELAY": 0.0, "RTL_MIN_DIST": 10.0,
    "RTL_CONE_ANG": 45.0,
    "COM_DISARM_LAND": 2.0, "COM_DISARM_PRFLT": 10.0, "COM_SPOOLUP_TIME": 1.0,
    "LNDMC_Z_VEL_MAX": 0.5, "LNDMC_XY_VEL_MAX": 1.5, "LNDMC_ROT_MAX": 20.0,
}

R = ParamRange
RANGES: Mapping[str, ParamRange] = MappingProxyType({
    "MPC_XY_CRUISE": R(3.0, 20.0, "m/s"), "MPC_XY_VEL_MAX": R(0.0, 20.0, "m/s"),
    "MPC_ACC_HOR": R(2.0, 15.0, "m/s^2"), "MPC_ACC_HOR_MAX": R(2.0, 15.0, "m/s^2"),
    "MPC_JERK_AUTO": R(1.0, 80.0, "m/s^3"), "MPC_XY_TRAJ_P": R(0.1, 1.0), "MPC_XY_ERR_MAX": R(0.1, 10.0),
    "MPC_Z_V_AUTO_UP": R(0.5, 8.0, "m/s"), "MPC_Z_V_AUTO_DN": R(0.5, 4.0, "m/s"),
    "MPC_Z_VEL_MAX_UP": R(0.5, 8.0, "m/s"), "MPC_Z_VEL_MAX_DN": R(0.5, 4.0, "m/s"),
    "MPC_ACC_UP_MAX": R(2.0, 15.0, "m/s^2"), "MPC_ACC_DOWN_MAX": R(2.0, 15.0, "m/s^2"),
    "MPC_TKO_SPEED": R(1.0, 5.0, "m/s"), "MPC_TKO_RAMP_T": R(0.0, 5.0, "s"), "MPC_LAND_SPEED": R(0.6, None, "m/s"),
    "MPC_LAND_ALT1": R(0.0, 122.0, "m"), "MPC_LAND_ALT2": R(0.0, 122.0, "m"),
    "MPC_YAWRAUTO_MAX": R(5.0, 360.0, "deg/s"), "MPC_YAW_MODE": R(0.0, 4.0, whole=True, values=(0, 1, 2, 3, 4, 5)),
    "MPC_XY_P": R(0.0, 2.0), "MPC_XY_VEL_P_ACC": R(1.2, 5.0), "MPC_XY_VEL_I_ACC": R(0.0, 60.0),
    "MPC_XY_VEL_D_ACC": R(0.1, 2.0), "MPC_Z_P": R(0.1, 1.5), "MPC_Z_VEL_P_ACC": R(2.0, 15.0),
    "MPC_Z_VEL_I_ACC": R(0.2, 3.0), "MPC_Z_VEL_D_ACC": R(0.0, 2.0),
    "MPC_THR_HOVER": R(0.1, 0.8, "norm"), "MPC_USE_HTE": R(0.0, 1.0, whole=True), "MPC_THR_MIN": R(0.05, 0.5, "norm"),
    "MPC_THR_MAX": R(0.0, 1.0, "norm"), "MPC_THR_XY_MARG": R(0.0, 0.5, "norm"),
    "MPC_TILTMAX_AIR": R(20.0, 89.0, "deg"), "MPC_TILTMAX_LND": R(5.0, 89.0, "deg"), "MPC_VELD_LP": R(0.0, 50.0, "Hz"),
    "MC_ROLL_P": R(0.0, 12.0), "MC_PITCH_P": R(0.0, 12.0), "MC_YAW_P": R(0.0, 5.0), "MC_YAW_WEIGHT": R(0.0, 1.0),
    "MC_ROLLRATE_MAX": R(0.0, 1800.0, "deg/s"), "MC_PITCHRATE_MAX": R(0.0, 1800.0, "deg/s"),
    "MC_YAWRATE_MAX": R(0.0, 1800.0, "deg/s"),
    "MC_ROLLRATE_P": R(0.01, 0.5), "MC_ROLLRATE_I": R(0.0, None), "MC_ROLLRATE_D": R(0.0, 0.01),
    "MC_ROLLRATE_FF": R(0.0, None), "MC_ROLLRATE_K": R(0.01, 5.0), "MC_RR_INT_LIM": R(0.0, None),
    "MC_PITCHRATE_P": R(0.01, 0.6), "MC_PITCHRATE_I": R(0.0, None), "MC_PITCHRATE_D": R(0.0, None),
    "MC_PITCHRATE_FF": R(0.0, None), "MC_PITCHRATE_K": R(0.01, 5.0), "MC_PR_INT_LIM": R(0.0, None),
    "MC_YAWRATE_P": R(0.0, 0.6), "MC_YAWRATE_I": R(0.0, None), "MC_YAWRATE_D": R(0.0, None),
    "MC_YAWRATE_FF": R(0.0, None), "MC_YAWRATE_K": R(0.01, 5.0), "MC_YR_INT_LIM": R(0.0, None),
    "IMU_GYRO_CUTOFF": R(0.0, 1000.0, "Hz"), "IMU_DGYRO_CUTOFF": R(0.0, 1000.0, "Hz"),
    **{f"CA_ROTOR{i}_{k}": R(-100.0, 100.0, "m") for i in range(4) for k in ("PX", "PY")},
    **{f"CA_ROTOR{i}_KM": R(-1.0, 1.0) for i in range(4)},
    "NAV_ACC_RAD": R(0.05, 200.0, "m"), "NAV_MC_ALT_RAD": R(0.05, 200.0, "m"), "MIS_TAKEOFF_ALT": R(0.0, None, "m"),
    "RTL_RETURN_ALT": R(0.0, None, "m"), "RTL_DESCEND_ALT": R(0.0, None, "m"), "RTL_LAND_DELAY": R(-1.0, None, "s"),
    "RTL_MIN_DIST": R(0.5, None, "m"), "RTL_CONE_ANG": R(0.0, 90.0, "deg", whole=True, values=(0, 25, 45, 65, 80, 90)),
    "COM_DISARM_LAND": R(None, None, "s"), "COM_DISARM_PRFLT": R(None, None, "s"), "COM_SPOOLUP_TIME": R(0.0, 30.0, "s"),
    "LNDMC_Z_VEL_MAX": R(0.0, None, "m/s"), "LNDMC_XY_VEL_MAX": R(None, None, "m/s"),
    "LNDMC_ROT_MAX": R(None, None, "deg/s"),
})

TABLE = ParamTable("px4", MappingProxyType(DEFAULTS), RANGES, MappingProxyType({}), MappingProxyType({}),
                   "PX4 main 02e73e3b's parameter metadata")
