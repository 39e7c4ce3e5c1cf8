"""Solving scenes: IPOPT, the scene solver, the scan methods (drivers) and stability."""
from __future__ import annotations

import importlib

# scan.method -> (module, class): every method is a casmem.solvers.driver.Driver
DRIVERS = {"continuation": ("continuation", "Continuation"), "trace": ("trace", "Tracer")}


def driver_class(method: str):
    """The Driver class of a scan method (imported on first use)."""
    module, name = DRIVERS[method]
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def _check_registry():
    from ..model.config import SCHEMA
    assert set(DRIVERS) == set(SCHEMA["scan.method"].choices), "scan.method choices and DRIVERS differ"


_check_registry()
