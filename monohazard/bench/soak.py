"""Memory soak: run the pipeline for many frames and report resident memory over time.

Frames of a rendered scene are replayed forward then backward (ping-pong) so that poses stay
continuous; stamps keep increasing. Prints a table of RSS (MiB) and Python-heap size sampled
every ``every`` frames, and the growth between the first and the last quarter.
"""

from __future__ import annotations

import dataclasses
import resource
import time
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

from monohazard.config import LoadedConfig
from monohazard.frame import Frame
from monohazard.fusion.pipeline import HazardPipeline
from monohazard.io.sequence import Sequence


def _rss_mib() -> float:
    """Current resident set size (MiB) from /proc, or the peak where /proc is absent."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def ping_pong(seq: Sequence, n: int, with_depth: bool) -> Iterator[Frame]:
    """``n`` frames: the sequence forward, backward, forward... with increasing stamps and indices."""
    frames = [seq.read(e, with_depth) for e in seq.entries]
    dt = (frames[-1].stamp - frames[0].stamp) / max(len(frames) - 1, 1)
    order = list(range(len(frames))) + list(range(len(frames) - 2, 0, -1))
    for k in range(n):
        f = frames[order[k % len(order)]]
        yield dataclasses.replace(f, index=k, stamp=frames[0].stamp + k * dt)


def soak(
    scene: Path, loaded: LoadedConfig, frames: int = 10_000, every: int = 500, trace_heap: bool = False
) -> list[tuple[int, float, float, float]]:
    """Rows (frame, seconds, RSS MiB, traced Python heap MiB or NaN); tracemalloc slows Python ~3x."""
    seq = Sequence(scene)
    camera = loaded.config.camera.resolve(loaded.source, seq.root)
    mounting = loaded.config.mounting.resolve(seq.mounting())
    pipe = HazardPipeline(loaded, camera, mounting)
    if trace_heap:
        tracemalloc.start()
    rows = []
    t0 = time.perf_counter()
    for k, frame in enumerate(ping_pong(seq, frames, pipe.needs_depth)):
        pipe.process(frame)
        if k % every == 0 or k == frames - 1:
            heap = tracemalloc.get_traced_memory()[0] / 2**20 if trace_heap else float("nan")
            rows.append((k, time.perf_counter() - t0, _rss_mib(), heap))
    if trace_heap:
        tracemalloc.stop()
    return rows


def format_rows(rows: list[tuple[int, float, float, float]]) -> str:
    lines = ["| frame | seconds | RSS MiB | Python heap MiB |", "|---|---|---|---|"]
    lines += [f"| {k} | {s:.0f} | {r:.1f} | {h:.1f} |" for k, s, r, h in rows]
    # after warm-up (the second sample): caches, allocator pools and the first grid are in place
    base = rows[1][2] if len(rows) > 1 else rows[0][2]
    lines.append(
        f"\nRSS after warm-up {base:.1f} MiB; largest later {max(r[2] for r in rows[1:]):.1f} MiB; "
        f"last {rows[-1][2]:.1f} MiB ({rows[-1][2] - base:+.1f} MiB)"
    )
    return "\n".join(lines)
