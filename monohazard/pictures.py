"""Pictures a person reads: the camera overlay and the top-down map, each with a legend,
a metric scale, the robot's pose, heading and field of view, and the time.

Pure drawing (OpenCV, BGR uint8); no state. ``monohazard run --overlay`` writes them per
frame (``overlay/NNNNNN.jpg``) and at the end (``maps/*.png``); the MCAP output carries the
overlay as a CompressedImage.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from monohazard.geometry.camera import Mounting, PinholeCamera, horizon_row, project_base_points
from monohazard.geometry.transforms import invert

BGR = tuple[int, int, int]
UNKNOWN: BGR = (128, 128, 128)
FREE: BGR = (235, 235, 235)
DROPOFF: BGR = (0, 0, 230)
OVERHANG: BGR = (230, 120, 0)
GRADED: BGR = (0, 170, 255)
PATH: BGR = (0, 150, 0)
ROBOT: BGR = (20, 20, 20)
FOV: BGR = (0, 200, 200)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(
    img: NDArray[np.uint8], text: str, org: tuple[int, int], scale: float = 0.45, colour: BGR = (0, 0, 0)
) -> None:
    """Text on a white box, readable on any background (``org``: baseline start, px)."""
    (w, h), base = cv2.getTextSize(text, FONT, scale, 1)
    x, y = org
    cv2.rectangle(img, (x - 2, y - h - 3), (x + w + 2, y + base), (255, 255, 255), -1)
    cv2.putText(img, text, org, FONT, scale, colour, 1, cv2.LINE_AA)


def _legend(img: NDArray[np.uint8], items: Sequence[tuple[BGR, str]], corner: tuple[int, int] = (8, 8)) -> None:
    x0, y0 = corner
    h = 18 * len(items) + 8
    w = 12 + max(len(t) for _, t in items) * 8 + 24
    sub = img[y0 : y0 + h, x0 : x0 + w]
    sub[:] = (0.35 * sub + 0.65 * 255).astype(np.uint8)
    for i, (colour, label) in enumerate(items):
        y = y0 + 8 + 18 * i
        cv2.rectangle(img, (x0 + 6, y), (x0 + 18, y + 12), colour, -1)
        cv2.rectangle(img, (x0 + 6, y), (x0 + 18, y + 12), (0, 0, 0), 1)
        _text(img, label, (x0 + 24, y + 11), 0.4)


def _nice_length(max_m: float) -> float:
    """The largest of 0.1, 0.2, 0.5, 1, 2, 5, ... metres not above ``max_m``."""
    best = 0.1
    for e in range(-1, 4):
        for m in (1.0, 2.0, 5.0):
            if m * 10.0**e <= max_m:
                best = m * 10.0**e
    return best


def _time_label(stamp: float, frame: int | None) -> str:
    return f"t = {stamp:.2f} s" + (f"  frame {frame}" if frame is not None else "")


def map_picture(
    occupancies: Mapping[str, NDArray[np.int8]],
    resolution: float,
    origin_xy: tuple[float, float],
    odom_T_base: ArrayLike,
    mounting: Mounting,
    camera: PinholeCamera,
    stamp: float,
    *,
    path_xy: Sequence[tuple[float, float]] = (),
    frame: int | None = None,
    max_range: float = 4.0,
    size: int = 640,
) -> NDArray[np.uint8]:
    """Top-down map in the odom frame, +x right, +y up.

    Parameters
    ----------
    occupancies : mapping
        ``dropoff``, ``overhang`` OccupancyGrid values (rows, cols), int8, row 0 at the lowest y.
    resolution, origin_xy : float, (float, float)
        Cell side (m) and the odom x, y of cell [0, 0]'s lower-left corner.
    odom_T_base : array-like (4, 4)
        The robot's pose now.
    """
    drop = np.asarray(occupancies["dropoff"])
    over = np.asarray(occupancies.get("overhang", np.full_like(drop, -1)))
    rows, cols = drop.shape
    img = np.full((rows, cols, 3), UNKNOWN, np.uint8)
    known = (drop >= 0) | (over >= 0)
    img[known] = FREE
    graded = np.maximum(np.where(drop > 0, drop, 0), np.where(over > 0, over, 0))
    g = (graded > 0) & (graded < 100)
    a = (graded[g] / 100.0)[:, None]
    img[g] = ((1 - a) * np.array(FREE) + a * np.array(GRADED)).astype(np.uint8)
    img[over >= 100] = OVERHANG
    img[drop >= 100] = DROPOFF
    scale = size / max(rows, cols)
    W, H = round(cols * scale), round(rows * scale)
    pic = np.ascontiguousarray(np.flipud(img))
    pic = np.asarray(cv2.resize(pic, (W, H), interpolation=cv2.INTER_NEAREST), dtype=np.uint8)
    ox, oy = origin_xy

    def px(x: float, y: float) -> tuple[int, int]:
        return round((x - ox) / resolution * scale), round(H - (y - oy) / resolution * scale)

    if len(path_xy) >= 2:
        cv2.polylines(pic, [np.array([px(x, y) for x, y in path_xy], np.int32)], False, PATH, 2, cv2.LINE_AA)
    T = np.asarray(odom_T_base, dtype=np.float64)
    odom_T_cam = T @ mounting.base_T_cam
    cx, cy = float(odom_T_cam[0, 3]), float(odom_T_cam[1, 3])
    axis = odom_T_cam[:3, 2]  # optical axis in odom
    yaw_cam = math.atan2(axis[1], axis[0])
    half = 0.5 * 2.0 * math.atan(0.5 * camera.width / camera.fx)
    wedge = [px(cx, cy)] + [
        px(cx + max_range * math.cos(yaw_cam + a), cy + max_range * math.sin(yaw_cam + a))
        for a in np.linspace(-half, half, 12)
    ]
    layer = pic.copy()
    cv2.fillPoly(layer, [np.array(wedge, np.int32)], FOV)
    pic = np.asarray(cv2.addWeighted(layer, 0.25, pic, 0.75, 0), dtype=np.uint8)
    cv2.polylines(pic, [np.array(wedge, np.int32)], True, FOV, 1, cv2.LINE_AA)
    bx, by = float(T[0, 3]), float(T[1, 3])
    yaw = math.atan2(T[1, 0], T[0, 0])
    r = max(4, round(0.3 / resolution * scale))
    tip = px(bx + 0.6 * math.cos(yaw), by + 0.6 * math.sin(yaw))
    cv2.circle(pic, px(bx, by), r, ROBOT, 2, cv2.LINE_AA)
    cv2.arrowedLine(pic, px(bx, by), tip, ROBOT, 2, cv2.LINE_AA, tipLength=0.3)
    # metric scale bar, bottom left
    length = _nice_length(0.25 * cols * resolution)
    x0, y0 = 12, H - 16
    x1 = x0 + round(length / resolution * scale)
    cv2.rectangle(pic, (x0 - 4, y0 - 20), (x1 + 40, y0 + 8), (255, 255, 255), -1)
    cv2.line(pic, (x0, y0), (x1, y0), (0, 0, 0), 3)
    for x in (x0, x1):
        cv2.line(pic, (x, y0 - 6), (x, y0 + 4), (0, 0, 0), 2)
    _text(pic, f"{length:g} m", (x0 + 2, y0 - 8), 0.4)
    _legend(
        pic,
        [
            (DROPOFF, "drop-off (lethal)"),
            (OVERHANG, "overhang (lethal)"),
            (GRADED, "graded cost"),
            (FREE, "observed free"),
            (UNKNOWN, "unknown"),
            (PATH, "path"),
            (FOV, f"camera view ({max_range:g} m)"),
        ],
    )
    _text(pic, _time_label(stamp, frame), (W - 190, 20))
    _text(pic, f"odom frame; robot x={bx:.2f} y={by:.2f} m, heading {math.degrees(yaw):.0f} deg", (8, H - 40), 0.4)
    return pic


def overlay_picture(
    image: NDArray[np.uint8],
    occupancies: Mapping[str, NDArray[np.int8]],
    resolution: float,
    origin_xy: tuple[float, float],
    odom_T_base: ArrayLike,
    mounting: Mounting,
    camera: PinholeCamera,
    stamp: float,
    *,
    frame: int | None = None,
    max_range: float = 4.0,
    min_height: int = 480,
) -> NDArray[np.uint8]:
    """The camera image with hazard cells drawn on the floor, range rings and the horizon.

    Images smaller than ``min_height`` rows are enlarged first so the labels stay legible.
    """
    factor = max(1.0, min_height / camera.height)
    if factor > 1.0:
        camera = camera.scaled(factor)
        image = np.asarray(
            cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_LINEAR), dtype=np.uint8
        )
    out = np.ascontiguousarray(image.copy())
    base_T_odom = invert(np.asarray(odom_T_base, dtype=np.float64))
    base_T_cam = mounting.base_T_cam
    layer = out.copy()
    drop = np.asarray(occupancies["dropoff"])
    over = np.asarray(occupancies.get("overhang", np.full_like(drop, -1)))
    ox, oy = origin_xy
    for grid, colour, label_thr in ((over, OVERHANG, 100), (drop, DROPOFF, 100), (drop, GRADED, 50)):
        m = (grid >= label_thr) & (grid < 100) if colour is GRADED else grid >= label_thr
        r, c = np.nonzero(m)
        if r.size == 0:
            continue
        corners = []
        for dr, dc in ((0, 0), (0, 1), (1, 1), (1, 0)):
            corners.append(np.column_stack([ox + (c + dc) * resolution, oy + (r + dr) * resolution, np.zeros(r.size)]))
        P = np.stack(corners, 1).reshape(-1, 3)  # odom
        pb = P @ base_T_odom[:3, :3].T + base_T_odom[:3, 3]
        near = np.linalg.norm(pb[:, :2], axis=1).reshape(-1, 4).max(1) <= max_range + 1.0
        uv, front = project_base_points(camera, base_T_cam, pb)
        ok = front.reshape(-1, 4).all(1) & near
        quads = uv.reshape(-1, 4, 2)[ok]
        quads = quads[np.all(np.abs(quads) < 4 * max(camera.width, camera.height), axis=(1, 2))]
        if len(quads):
            cv2.fillPoly(layer, list(np.rint(quads).astype(np.int32)), colour)
    out = np.asarray(cv2.addWeighted(layer, 0.45, out, 0.55, 0), dtype=np.uint8)
    # range rings on the floor every metre: the metric scale of a perspective image
    for rng in range(1, int(max_range) + 1):
        a = np.linspace(-math.pi, math.pi, 181)
        ring = np.column_stack([rng * np.cos(a), rng * np.sin(a), np.zeros(a.size)])
        uv, front = project_base_points(camera, base_T_cam, ring)
        ok = front & camera.in_image(uv)
        pts = np.rint(uv[ok]).astype(np.int32)
        if len(pts) >= 2:
            cv2.polylines(out, [pts], False, (255, 255, 255), 1, cv2.LINE_AA)
            u, v = pts[len(pts) // 2]
            _text(out, f"{rng} m", (int(u) + 3, int(v) - 3), 0.4)
    try:
        hv = horizon_row(camera, base_T_cam)
        if 0 <= hv < camera.height:
            cv2.line(out, (0, round(hv)), (camera.width - 1, round(hv)), (200, 200, 200), 1, cv2.LINE_AA)
    except ValueError:
        pass
    _legend(out, [(DROPOFF, "drop-off"), (OVERHANG, "overhang (footprint)"), (GRADED, "likely drop-off")])
    T = np.asarray(odom_T_base, dtype=np.float64)
    yaw = math.degrees(math.atan2(T[1, 0], T[0, 0]))
    _text(out, _time_label(stamp, frame), (8, camera.height - 26))
    _text(out, f"pose x={T[0, 3]:.2f} y={T[1, 3]:.2f} m, heading {yaw:.0f} deg (odom)", (8, camera.height - 8), 0.4)
    return out
