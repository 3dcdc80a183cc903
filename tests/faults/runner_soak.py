"""Memory over a long run through the runner: ``python3 -m tests.faults.runner_soak N [WORKDIR] [--trace]``.

Renders the ledge (seed 0, 160x120), cycles its 109 frames into an N-frame sequence (stamps
go on; the poses jump back at each wrap and are rejected as jumps), runs ``run_sequence``
with the default config and prints the process RSS every 100 frames as a Markdown table.
With ``--trace`` it also traces the Python heap (tracemalloc, which sees numpy's arrays too):
the traced MiB per row, and the allocation sites that grew most from frame 300 to the last.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

from monohazard.config import default_config_path, load_config
from monohazard.fusion.runner import run_sequence
from tests.faults.scene import render_ledge, rows, write_rows


def _rss_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main(argv: list[str]) -> int:
    trace = "--trace" in argv
    argv = [a for a in argv if a != "--trace"]
    n = int(argv[0]) if argv else 1000
    work = Path(argv[1]) if len(argv) > 1 else Path(tempfile.mkdtemp(prefix="monohazard_soak_"))
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    with contextlib.redirect_stdout(io.StringIO()):
        src = render_ledge(work / "ledge", work / "textures")
    seq = work / "long"
    seq.mkdir()
    for name in ("camera_info.yaml", "mounting.yaml", "sequence.yaml"):
        shutil.copy(src / name, seq / name)
    (seq / "rgb").symlink_to(src / "rgb")
    rgb, gt = rows(src / "rgb.txt"), rows(src / "groundtruth.txt")
    write_rows(seq / "rgb.txt", [[f"{k / 15.0:.6f}", rgb[k % len(rgb)][1]] for k in range(n)])
    write_rows(seq / "groundtruth.txt", [[f"{k / 15.0:.6f}", *gt[k % len(gt)][1:]] for k in range(n)])
    marks: list[tuple[int, float, float]] = []
    snaps: dict[int, tracemalloc.Snapshot] = {}

    def on_frame(_pipe: Any, res: Any) -> None:
        if res.index % 100 == 0 or res.index == n - 1:
            marks.append((res.index, _rss_mib(), tracemalloc.get_traced_memory()[0] / 2**20))
        if trace and res.index in (min(300, n - 1), n - 1):
            snaps[res.index] = tracemalloc.take_snapshot()

    if trace:
        tracemalloc.start(2)

    t0 = time.perf_counter()
    summary = run_sequence(seq, load_config(default_config_path()), work / "out", on_frame=on_frame)
    print(f"{summary.frames} frames in {time.perf_counter() - t0:.0f} s; faults: {'; '.join(summary.faults)}\n")
    print("| frame | RSS MiB | traced MiB |\n|---|---|---|")
    for index, rss, traced in marks:
        print(f"| {index} | {rss:.1f} | {traced:.2f} |" if trace else f"| {index} | {rss:.1f} | - |")
    if len(snaps) == 2:
        first, last = (snaps[k] for k in sorted(snaps))
        stats = last.compare_to(first, "traceback")
        print(
            f"\ntraced heap from frame {min(snaps)} to {max(snaps)}: {sum(x.size_diff for x in stats) / 1024:+.0f} KiB"
        )
        for st in stats[:5]:
            where = st.traceback.format()[-2:]
            at = " / ".join(w.strip() for w in where)
            print(f"  {st.size_diff / 1024:+.1f} KiB in {st.count_diff:+d} blocks at {at}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
