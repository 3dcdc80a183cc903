"""``monohazard demo``: the built-in scene end to end, with a video a person can look at."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.config import default_config_path, load_config
from monohazard.cues.base import HazardClass
from monohazard.fusion.pipeline import FrameResult, HazardPipeline
from monohazard.geometry.camera import project_base_points
from monohazard.geometry.transforms import invert

DROP_BGR = np.array([0, 0, 255], np.uint8)  # red
OVER_BGR = np.array([255, 128, 0], np.uint8)  # blue-ish


def top_down(
    pipe: HazardPipeline, path_xy: list[tuple[float, float]], thr: float, size: int = 480
) -> NDArray[np.uint8]:
    """Top-down picture of the grid: grey unknown, white observed, red drop-off, blue overhang, green path."""
    g = pipe.grid
    obs = g.observed[HazardClass.DROPOFF] | g.observed[HazardClass.OVERHANG]
    img = np.full((*g.window.shape, 3), 96, np.uint8)
    img[obs] = 235
    img[g.logodds[HazardClass.OVERHANG] >= thr] = OVER_BGR
    img[g.logodds[HazardClass.DROPOFF] >= thr] = DROP_BGR
    ox, oy = g.window.origin_xy
    r = g.window.resolution
    for x, y in path_xy:
        c, rr = int((x - ox) / r), int((y - oy) / r)
        if 0 <= rr < img.shape[0] and 0 <= c < img.shape[1]:
            img[rr, c] = (0, 160, 0)
    img = np.flipud(img)  # +y up on screen
    return np.asarray(cv2.resize(img, (size, size), interpolation=cv2.INTER_NEAREST), dtype=np.uint8)


def overlay(pipe: HazardPipeline, image: NDArray[np.uint8], thr: float) -> NDArray[np.uint8]:
    """Camera image with lethal cells (at floor height) projected and tinted."""
    out = image.copy()
    g = pipe.grid
    X, Y = g.window.centers()
    base_T_odom = invert(pipe.odom_T_base)
    for h, colour in ((HazardClass.OVERHANG, OVER_BGR), (HazardClass.DROPOFF, DROP_BGR)):
        m = g.logodds[h] >= thr
        if not m.any():
            continue
        pts = np.column_stack([X[m], Y[m], np.zeros(m.sum())])
        pb = pts @ base_T_odom[:3, :3].T + base_T_odom[:3, 3]
        uv, front = project_base_points(pipe.camera, pipe.mounting.base_T_cam, pb)
        ok = front & pipe.camera.in_image(uv)
        for u, v in uv[ok].astype(int):
            cv2.circle(out, (int(u), int(v)), 3, tuple(int(c) for c in colour), -1)
    return np.asarray(cv2.addWeighted(out, 0.6, image, 0.4, 0), dtype=np.uint8)


def _pct(v: float | None) -> str:
    return "n/a (nothing to score)" if v is None else f"{100 * v:.0f} %"


def run_demo(out: Path, config: Path | None = None, frames: int | None = None) -> str:
    """Render the demo scene (cached), run the pipeline, write maps, video, PNG and summary."""
    from monohazard.bench.run import default_cache, score_run
    from monohazard.sim.suites import ensure_scene

    out.mkdir(parents=True, exist_ok=True)
    render_kw: dict[str, Any] = {} if frames is None else {"n_frames": frames}
    scene = ensure_scene("demo", 0, default_cache(), **render_kw)
    loaded = load_config(config or default_config_path())
    lp = loaded.config.grid.lethal_probability
    thr = float(np.log(lp / (1 - lp)))
    writer: list[cv2.VideoWriter] = []
    path_xy: list[tuple[float, float]] = []

    state: dict[str, Any] = {}

    def draw(pipe: HazardPipeline, res: FrameResult) -> None:
        path_xy.append((float(res.odom_T_base[0, 3]), float(res.odom_T_base[1, 3])))
        frame = pipe.last_frame
        if frame is None:
            return
        left = overlay(pipe, frame.image, thr)
        right = top_down(pipe, path_xy, thr, size=left.shape[0])
        panel = np.hstack([left, right])
        if not writer:
            fourcc = cv2.VideoWriter.fourcc(*"mp4v")
            writer.append(cv2.VideoWriter(str(out / "overlay.mp4"), fourcc, 15.0, (panel.shape[1], panel.shape[0])))
        writer[0].write(panel)
        state["last"] = panel

    try:
        score, info = score_run(scene, loaded, out / "run", on_frame=draw)
    finally:
        for w in writer:
            w.release()
    if "last" in state:
        cv2.imwrite(str(out / "final_map.png"), state["last"])
    det = (
        ", ".join(
            f"{k}: {f'{v:.1f} m ahead' if v is not None else 'not detected'}"
            for k, v in score.detection_distance.items()
        )
        or "no drop edges"
    )
    lines = [
        f"demo scene: {scene}",
        f"frames: {info['frames']} at {info['fps']:.1f} fps",
        f"drop-off edge recall {_pct(score.dropoff.recall)}, precision {_pct(score.dropoff.precision)}",
        f"overhang recall {_pct(score.overhang.recall)}, precision {_pct(score.overhang.precision)}",
        f"drop edges first detected: {det}",
        f"outputs: {out / 'run'} (maps, final.npz), {out / 'overlay.mp4'}, {out / 'final_map.png'}",
    ]
    (out / "summary.json").write_text(json.dumps({"score": score.as_dict(), **info}, indent=1, default=str))
    return "\n".join(lines)
