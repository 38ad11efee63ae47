"""Wall-clock timers per stage of a step (velocity solve, push, remesh, ...)."""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager

import taichi as ti


class StageTimers:
    """Accumulated seconds and call counts per named stage.

    Each timed section ends with ``ti.sync()`` so that asynchronous (GPU) kernels are
    charged to the stage that launched them.
    """

    def __init__(self):
        self.seconds = defaultdict(float)
        self.calls = defaultdict(int)

    @contextmanager
    def __call__(self, stage: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            ti.sync()
            self.seconds[stage] += time.perf_counter() - start
            self.calls[stage] += 1

    def reset(self) -> None:
        self.seconds.clear()
        self.calls.clear()

    def as_dict(self) -> dict:
        return dict(self.seconds)
