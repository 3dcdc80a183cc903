"""Re-render a train scene with camera effects or look factors switched off and score a configuration on it
(diagnostics, not a test).

Each ``--variant`` is a ``+``-joined list of changes to the scene as the train suite renders it:
``asis`` (none: reproduces the cached render), ``nojpeg`` (no JPEG compression), ``nonoise`` (no read or shot
noise), ``novig`` (no vignetting), ``noblur`` (no motion blur or defocus), ``noae`` (no auto-exposure drift or
jumps), ``nospec`` (every material's specular 0), ``nolightspec`` (every light's specular 0), ``noshadow`` (no
light casts shadows), ``jpegshift`` (the JPEG block grid moved by a random 0-7 px offset every frame, so that
its blocks are not fixed to the image). The render goes to ``--out/scenes/random_<seed>_<variant>`` (reused
when complete), the run to ``--out/runs``; prints the drop-off score and the lethal drop-off cells of the
evaluated set (all false in a hazard-free room). Run (from the repository root)::

    MUJOCO_GL=egl PYTHONPATH=. python3 tests/cues/diag_effects_rerender.py --seed 1019 --variant nojpeg+nonoise
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import cv2
import numpy as np

import monohazard.sim.effects as sim_effects
from monohazard.bench.run import _config_path, score_run
from monohazard.config import load_config
from monohazard.sim.render import render_sequence
from monohazard.sim.scenes import Scene, make_scene
from monohazard.sim.suites import resolved_render

CHANGES = ("asis", "nojpeg", "nonoise", "novig", "noblur", "noae", "nospec", "nolightspec", "noshadow", "jpegshift")


class _ShiftedJpeg:
    """``cv2`` for :mod:`monohazard.sim.effects` whose JPEG round trip pads the image by a random offset first."""

    def __init__(self, real: Any, seed: int) -> None:
        self.real, self.rng, self.off = real, np.random.default_rng(seed), (0, 0)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.real, name)

    def imencode(self, ext: str, img: Any, params: Any) -> Any:
        dy, dx = (int(v) for v in self.rng.integers(0, 8, 2))
        self.off = (dy, dx)
        padded = np.pad(img, ((dy, 8), (dx, 8), (0, 0)), mode="edge")
        return self.real.imencode(ext, np.ascontiguousarray(padded), params)

    def imdecode(self, buf: Any, flag: int) -> Any:
        dec = self.real.imdecode(buf, flag)
        dy, dx = self.off
        return None if dec is None else dec[dy : dec.shape[0] - 8, dx : dec.shape[1] - 8]


def changed_scene(seed: int, variant: str) -> Scene:
    """Train scene ``random_<seed>`` with the changes of ``variant`` (SystemExit naming an unknown change)."""
    scene = make_scene("random", seed)
    eff = dict(scene.effects)
    for m in variant.split("+"):
        if m not in CHANGES:
            raise SystemExit(f"diag_effects_rerender: unknown change {m!r} (expected one of {CHANGES})")
        if m == "nojpeg":
            eff["jpeg_quality"] = None
        elif m == "nonoise":
            eff["read_sigma"], eff["shot_gain"] = 0.0, 0.0
        elif m == "novig":
            eff["vignetting"] = 0.0
        elif m == "noblur":
            eff["exposure_ms"], eff["defocus_sigma"] = 0.0, 0.0
        elif m == "noae":
            eff["ae_drift"], eff["ae_jumps_per_s"] = 0.0, 0.0
        elif m == "nospec":
            mats = {k: dataclasses.replace(v, specular=0.0, shininess=0.0) for k, v in scene.materials.items()}
            scene = dataclasses.replace(scene, materials=mats)
        elif m == "nolightspec":
            lights = tuple(dataclasses.replace(li, specular=0.0) for li in scene.lights)
            scene = dataclasses.replace(scene, lights=lights)
        elif m == "noshadow":
            scene = dataclasses.replace(
                scene, lights=tuple(dataclasses.replace(li, castshadow=False) for li in scene.lights)
            )
        elif m == "jpegshift":
            sim_effects.cv2 = _ShiftedJpeg(cv2, 7)  # type: ignore[attr-defined,assignment]
    return dataclasses.replace(scene, effects=eff)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--variant", default="asis")
    ap.add_argument("--config", default="fused_multibaseline")
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_effects_rerender"))
    ap.add_argument("--lethal-probability", type=float, default=0.8)
    a = ap.parse_args()
    cv2.setNumThreads(1)
    scene = changed_scene(a.seed, a.variant)
    folder = a.out / "scenes" / f"random_{a.seed}_{a.variant}"
    if not (folder / ".complete").exists():
        render_sequence(scene, folder, **resolved_render(scene, {}), check=False)
        (folder / ".complete").write_text("")
    run = a.out / "runs" / f"{a.seed}_{a.variant}_{Path(a.config).stem}"
    s, info = score_run(folder, load_config(_config_path(a.config)), run)
    cells = info.get("cells", {})
    thr = float(np.log(a.lethal_probability / (1 - a.lethal_probability)))
    n_drop = int((cells["dropoff"][1] >= thr).sum()) if "dropoff" in cells else 0
    d = s.dropoff
    print(
        f"{a.seed} {a.variant} {Path(a.config).stem}: drop R {d.recall} P {d.precision} "
        f"false alarms {s.false_alarm_rate} of {s.free_observed} free cells, lethal drop-off cells {n_drop}"
    )


if __name__ == "__main__":
    main()
