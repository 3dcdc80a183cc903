"""Per-stage timing of the pipeline: wall clock and the calling thread's CPU time."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager


class StageTimer:
    """Accumulates seconds per named stage; :meth:`ms_per_frame` / :meth:`cpu_ms_per_frame` report means.

    ``total`` holds wall-clock seconds (``time.perf_counter``), ``cpu`` the calling thread's CPU
    seconds (``time.thread_time``). On a shared machine the CPU time is the figure to compare:
    it does not count the time the thread waited for a core (it does count cache and memory
    contention, so it still varies by a few per cent under load).
    """

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)
        self.cpu: dict[str, float] = defaultdict(float)
        self.frames = 0

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        c0 = time.thread_time()
        try:
            yield
        finally:
            self.cpu[name] += time.thread_time() - c0
            self.total[name] += time.perf_counter() - t0

    def ms_per_frame(self) -> dict[str, float]:
        """Mean wall-clock ms per frame of each stage."""
        n = max(self.frames, 1)
        return {k: 1000.0 * v / n for k, v in self.total.items()}

    def cpu_ms_per_frame(self) -> dict[str, float]:
        """Mean CPU ms per frame of each stage (the calling thread only)."""
        n = max(self.frames, 1)
        return {k: 1000.0 * v / n for k, v in self.cpu.items()}
