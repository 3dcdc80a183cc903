"""Print the fault table of docs/SAFETY.md: ``python3 -m tests.faults.table [WORKDIR]``.

Renders the fault scene (ledge seed 0, frames 60-99, 160x120), runs the clean sequence and
every fault of tests/faults/faults.py with the default config, and prints one Markdown row
per fault: exit code, frames processed, what became of the clean run's lethal drop-off cells,
and the run's fault summary.
"""

from __future__ import annotations

import contextlib
import io
import re
import shutil
import sys
import tempfile
from pathlib import Path

from tests.faults.faults import COMPLETING, REFUSED
from tests.faults.scene import compare, copy_sequence, render_ledge, run, trim


def main(argv: list[str]) -> int:
    work = Path(argv[0]) if argv else Path(tempfile.mkdtemp(prefix="monohazard_faults_"))
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    with contextlib.redirect_stdout(io.StringIO()):
        scene = trim(render_ledge(work / "full", work / "textures"), work / "scene")
    clean = run(scene, work / "clean")
    print(f"clean run: {clean.run['frames']} frames, {clean.run['lethal_cells']['dropoff']} lethal drop-off cells\n")
    print("| fault | exit | frames | clean lethal cells: lethal / graded / unknown / free (interior free) | summary |")
    print("|---|---|---|---|---|")
    for f in COMPLETING + REFUSED:
        seq = copy_sequence(scene, work / f.name.replace(" ", "_"))
        f.inject(seq)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            res = run(seq, work / (f.name.replace(" ", "_") + "_out"))
        if res.code == 0:
            c = compare(clean.out, res.out)
            cells = f"{c.lethal} / {c.graded} / {c.unknown} / {c.free} ({c.free_interior})"
            said = "; ".join(res.run["faults"])
        else:
            cells = "refused"
            said = re.sub(r"^\S*/", "", buf.getvalue().strip().splitlines()[-1].split(": error: ", 1)[-1])
        print(f"| {f.name} | {res.code} | {res.run.get('frames', 0)} | {cells} | {said} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
