"""Autopilot families, found by name (like the search algorithms in harness/campaigns/search/).

    family("arducopter").dialect            # how the ground station speaks to it
    by_kind("px4").launch(run)              # start a real PX4 build for a SPEC `px4:PATH`
    dialect_for(heartbeat.autopilot)        # the dialect of what answered

A family is one module with a subclass of `base.Family` (see docs/architecture.md for the
interface and a worked example). The built-in ones are listed in FAMILIES and imported on first
use; another one is added with `register(MyFamily())`, from any module (tests/test_families.py
registers a toy one). Lookups go through this registry only, so harness/flying/launch.py,
harness/station/gcs.py and harness/families/dialect.py hold nothing of any one family.
"""
from __future__ import annotations

from harness.families.base import ControllerSpec, Family, Starter
from harness.families.registry import (FAMILIES, builtin_names, by_builtin, by_kind, dialect_for, families, family, kinds,
                                       register, unregister)

__all__ = ["FAMILIES", "ControllerSpec", "Family", "Starter", "register", "unregister", "family", "families",
           "by_kind", "by_builtin", "kinds", "builtin_names", "dialect_for"]
