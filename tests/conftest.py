"""Shared test setup: one Taichi initialisation for the whole session.

Taichi can be initialised only once per process (re-initialising invalidates every
field and compiled kernel), so the session starts it once, on the CPU in double
precision, before any test runs.
"""

import pytest

from taichi_mr import backend


@pytest.fixture(scope="session", autouse=True)
def taichi_backend():
    """Initialise Taichi (cpu, f64) once for the session; yields the settings."""
    yield backend.init("cpu", "f64")
