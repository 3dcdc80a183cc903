"""How many clean rendered frames the image-quality gate refuses:
``python3 -m tests.faults.gate_check KIND [KIND ...]`` (seed 1, 320x240; a false refusal loses evidence).
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from pathlib import Path

import cv2

from monohazard.io.validate import FrameRejectedError, ImageQualityGate
from tests.faults.scene import rows


def main(kinds: list[str]) -> int:
    from monohazard.sim.render import render_sequence
    from monohazard.sim.scenes import make_scene

    work = Path(tempfile.mkdtemp(prefix="monohazard_gate_"))
    for kind in kinds:
        out = work / kind
        with contextlib.redirect_stdout(io.StringIO()):
            render_sequence(make_scene(kind, 1), out, width=320, height=240, masks=False, texture_dir=work / "tex")
        gate = ImageQualityGate()
        refused: list[tuple[int, str]] = []
        listing = rows(out / "rgb.txt")
        for k, (_stamp, rel) in enumerate(listing):
            gray = cv2.imread(str(out / rel), cv2.IMREAD_GRAYSCALE)
            try:
                gate.check(k, gray, rel)
            except FrameRejectedError as exc:
                refused.append((k, exc.reason))
        jumps = gate.exposure_jump_count
        print(f"{kind}: {len(listing)} frames, refused {len(refused)} {refused[:3]}, exposure jumps {jumps}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
