"""The one compiled module: aircraft/links/_json32.c (the ardupilot-json float32 reply, same bytes as Python).

Optional: without a C compiler or Python's headers `make setup` still succeeds and the bridge uses
the Python encoder (aircraft/links/ardupilot_json.py says which one it runs: `JsonServer.describe`).
Everything else is in pyproject.toml.
"""
from setuptools import Extension, setup

setup(ext_modules=[Extension("aircraft.links._json32", ["aircraft/links/_json32.c"], optional=True,
                             extra_compile_args=["-O2", "-ffp-contract=off"])])
