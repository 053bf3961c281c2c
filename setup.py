"""The compiled modules, each giving the results of the Python it stands in for, bit for bit:

* aircraft/links/_json32.c: the ardupilot-json float32 reply and servo packets;
* aircraft/_vehicle.c: Vehicle.step's JSBSim step and state read;
* aircraft/_sensors.c: the sensor model's per-step readings;
* sitl/_estimator.c: the built-ins' Estimator.update;
* sitl/px4/_px4rate.c: the PX4-like's attitude and rate controllers and allocation;
* sitl/arducopter/_acatt.c: the ArduCopter-like's attitude controller and motor output;
* sitl/control/_pid.c: the PID building block;
* aircraft/native.h: the helpers they share (aircraft/native.py loads the modules).

Optional: without a C compiler or Python's headers `make setup` still succeeds and the Python code
runs; CPSDIFF_PURE_PYTHON=1 runs it where they were built. Everything else is in pyproject.toml.
"""
from setuptools import Extension, setup

# no fused multiply-add; cos and sin are glibc's own calls, as math.cos / math.sin make them (not
# folded, not merged into sincos)
_FLAGS = ["-O2", "-ffp-contract=off"]
_LIBM = ["-fno-builtin-cos", "-fno-builtin-sin", "-fno-builtin-sincos", "-fno-builtin-pow"]



def _ext(name: str, libm: bool = False) -> Extension:
    """An optional extension module `name` from its .c file next to the module path, with the flags."""
    return Extension(name, [name.replace(".", "/") + ".c"], optional=True, include_dirs=["aircraft"],
                     extra_compile_args=_FLAGS + (_LIBM if libm else []))


setup(ext_modules=[_ext("aircraft.links._json32"), _ext("aircraft._vehicle", libm=True),
                   _ext("aircraft._sensors", libm=True), _ext("sitl._estimator"), _ext("sitl.px4._px4rate", libm=True),
                   _ext("sitl.arducopter._acatt", libm=True), _ext("sitl.control._pid")])
