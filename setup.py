"""The compiled modules, each the same results as the Python it stands in for:

* aircraft/links/_json32.c: the ardupilot-json float32 reply (the same bytes as Python's encoder);
* aircraft/_vehicle.c: Vehicle.step's JSBSim step and state read (the same VehicleState, bit for bit);
* sitl/_estimator.c: the built-ins' Estimator.update (the same Estimate, bit for bit);
* sitl/_px4rate.c: the PX4-like stack's attitude and rate controllers and allocation (the same motor commands);
* sitl/_acatt.c: the ArduCopter-like stack's attitude controller (the same rate targets);
* sitl/control/_pid.c: the PID building block (the same outputs and state);
* aircraft/_sensors.c: the sensor model's per-step readings (the same draws and values).

Optional: without a C compiler or Python's headers `make setup` still succeeds and the Python code
runs (the bridge says which encoder it runs: `JsonServer.describe`; `Vehicle.compiled`,
`Estimator.compiled`).
Everything else is in pyproject.toml.
"""
from setuptools import Extension, setup

# no fused multiply-add; cos and sin are glibc's own calls, as math.cos / math.sin make them (not
# folded, not merged into sincos)
_FLAGS = ["-O2", "-ffp-contract=off"]
_LIBM = ["-fno-builtin-cos", "-fno-builtin-sin", "-fno-builtin-sincos", "-fno-builtin-pow"]

setup(ext_modules=[Extension("aircraft.links._json32", ["aircraft/links/_json32.c"], optional=True,
                             extra_compile_args=_FLAGS),
                   Extension("aircraft._vehicle", ["aircraft/_vehicle.c"], optional=True,
                             extra_compile_args=_FLAGS + _LIBM),
                   Extension("sitl._estimator", ["sitl/_estimator.c"], optional=True,
                             extra_compile_args=_FLAGS),
                   Extension("sitl._px4rate", ["sitl/_px4rate.c"], optional=True,
                             extra_compile_args=_FLAGS + _LIBM),
                   Extension("sitl._acatt", ["sitl/_acatt.c"], optional=True,
                             extra_compile_args=_FLAGS + _LIBM),
                   Extension("sitl.control._pid", ["sitl/control/_pid.c"], optional=True,
                             extra_compile_args=_FLAGS),
                   Extension("aircraft._sensors", ["aircraft/_sensors.c"], optional=True,
                             extra_compile_args=_FLAGS + _LIBM)])
