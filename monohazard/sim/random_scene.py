"""Randomized scenes (kind ``random``): every factor drawn from the seed, recorded in the scene.

Each factor group (camera, floor, walls, lighting, hazard, furniture, effects) draws from its
own generator ``default_rng([seed, salt(group), RANDOM_VERSION])``, so a group's values depend
on the seed alone and adding a group does not change the others. The drawn values go to
``Scene.factors`` (the breakdown keys of ``monohazard bench``), ``Scene.camera`` (the render
parameters) and ``Scene.effects`` (the sensor effects of :mod:`monohazard.sim.effects`); all
three are written to ``ground_truth/scene.json``.

Ranges (issue 11):

- floor families ``tiles`` (10-60 cm, grout of varied contrast), ``planks``, ``carpet``
  (low contrast), ``concrete`` (near textureless), ``linoleum`` (glossy, specular
  highlights), ``rug`` (patterned), laid at a random angle to the drive;
- walls ``paint`` or ``wallpaper``; posters, a door, skirting boards;
- lighting ``panels``, ``spots``, ``window``, ``dim``; shadows on or off;
- furniture: chairs, stools, tables 0.4-1.1 m, wall shelves 0.3-1.8 m, benches, boxes, bins;
- hazards: ``stairs`` down (1-12 steps, riser 10-20 cm, with or without nosing), ``curb``
  (5-20 cm), ``ledge`` (25-100 cm), ``platform`` (edges ahead and on both sides), ``table`` /
  ``shelf`` ahead, or ``none`` with one look-alike that is not a hazard: ``ramp`` (under 8
  degrees), ``threshold`` (under 2 cm), ``colour_change``, ``rug``, ``shadow``, ``stripe``;
- camera: 10-30 fps, 0.2-1.2 m/s, height 0.6-1.5 m, pitch 0-30 deg, HFOV 55-90 deg, 640x480
  or 1280x720, yaw wobble, bob and nod, stops with look-around turns. A drive is at most 3.5 m
  and :data:`MAX_FRAMES` frames (render cost).
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np

from monohazard.geometry.camera import PinholeCamera
from monohazard.sim.effects import draw_effects, margin_px
from monohazard.sim.scenes import (
    XYZ,
    DropEdge,
    Light,
    PathSpec,
    Scene,
    _Builder,
    _chair,
    _clutter,
    _hole_edges,
    _shelf,
    _table,
)
from monohazard.sim.textures import TextureSpec

RANDOM_VERSION = 2

#: Most frames of a randomized drive per image size (render and benchmark cost).
MAX_FRAMES = {(640, 480): 120, (1280, 720): 70}

FLOOR_FAMILIES = ("tiles", "planks", "carpet", "concrete", "linoleum", "rug")
WALL_FINISHES = ("paint", "wallpaper")
LIGHTINGS = ("panels", "spots", "window", "dim")
HAZARDS = ("stairs", "curb", "ledge", "platform", "table", "shelf", "none")
HAZARD_P = (0.22, 0.14, 0.12, 0.08, 0.07, 0.05, 0.32)
LOOKALIKES = ("ramp", "threshold", "colour_change", "rug", "shadow", "stripe")
FURNITURE = ("chair", "stool", "table", "shelf", "bench", "box", "bin")

_GROUPS = ("camera", "floor", "walls", "lighting", "hazard", "furniture", "effects", "path")


def factor_rng(seed: int, group: str) -> np.random.Generator:
    """The generator of factor group ``group`` of scene ``seed`` (independent per group)."""
    salt = sum((i + 1) * ord(c) for i, c in enumerate(group))
    return np.random.default_rng([int(seed), salt, RANDOM_VERSION])


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _choice(rng: np.random.Generator, options: tuple[str, ...], p: tuple[float, ...] | None = None) -> str:
    return str(options[int(rng.choice(len(options), p=p))])


def _rgb(rng: np.random.Generator, lo: float = 0.25, hi: float = 0.85) -> tuple[float, float, float]:
    base = rng.uniform(lo, hi)
    tint = rng.uniform(-0.12, 0.12, 3)
    r, g, b = (float(np.clip(base + t, 0.04, 0.96)) for t in tint)
    return (r, g, b)


def _packed(rgb: tuple[float, float, float]) -> float:
    r, g, b = (round(255 * c) for c in rgb)
    return float((r << 16) | (g << 8) | b)


# --------------------------------------------------------------------------- factor draws


def draw_camera(seed: int, stratum: dict[str, Any] | None = None) -> dict[str, Any]:
    """Render parameters and drive dynamics of scene ``seed``.

    ``stratum`` (:mod:`monohazard.sim.strata`) replaces the drawn image size and fps; the
    draws are the same, so the other camera factors do not change.
    """
    rng = factor_rng(seed, "camera")
    width, height = (640, 480) if rng.random() < 0.7 else (1280, 720)
    fps = float(rng.choice([10.0, 15.0, 20.0, 25.0, 30.0]))
    if stratum is not None:
        width, height, fps = int(stratum["width"]), int(stratum["height"]), float(stratum["fps"])
    speed = _u(rng, 0.2, 1.2)
    stop = rng.random() < 0.4
    stop_dur = _u(rng, 0.5, 2.0) if stop else 0.0
    turn = float(np.radians(_u(rng, 10.0, 35.0)) * rng.choice([-1, 1])) if stop and rng.random() < 0.5 else 0.0
    return {
        "fps": fps,
        "speed": speed,
        "camera_height": _u(rng, 0.6, 1.5),
        "pitch_deg": _u(rng, 0.0, 30.0),
        "hfov_deg": _u(rng, 55.0, 90.0),
        "width": width,
        "height": height,
        "yaw_amp_deg": _u(rng, 0.0, 5.0),
        "yaw_period": _u(rng, 3.0, 9.0),
        "yaw_phase": _u(rng, 0.0, 2 * math.pi),
        "bob_amp": _u(rng, 0.0, 0.015),
        "bob_freq": _u(rng, 1.0, 2.5),
        "pitch_wobble_deg": _u(rng, 0.0, 1.0),
        "stop_at": _u(rng, 0.3, 0.7) if stop else None,
        "stop_duration": stop_dur,
        "turn_deg": float(np.degrees(turn)),
    }


def render_kwargs(scene: Scene) -> dict[str, Any]:
    """Keyword arguments of :func:`monohazard.sim.render.render_sequence` stored in the scene."""
    c = scene.camera
    keys = ("fps", "speed", "camera_height", "pitch_deg", "hfov_deg", "width", "height")
    return {k: c[k] for k in keys if k in c}


def _floor_material(b: _Builder, name: str, family: str, rng: np.random.Generator) -> tuple[str, dict[str, Any]]:
    """A floor material of ``family``; returns its name and the recorded parameters."""
    rot = _u(rng, 0.0, 90.0)
    info: dict[str, Any] = {"family": family, "angle_deg": rot}
    params: list[tuple[str, float]] = [("uv_rot", float(np.radians(rot)))]
    spec, shin = 0.0, 0.0
    rgb = _rgb(rng)
    if family == "tiles":
        size = _u(rng, 0.10, 0.60)
        k = max(1, round(0.9 / size))
        contrast = _u(rng, 0.05, 0.6)
        params += [("k", k), ("grout_w", _u(rng, 0.015, 0.05)), ("grout_c", contrast), ("shade", _u(rng, 0.0, 0.15))]
        tile_m = k * size
        info.update(tile_m=size, grout_contrast=contrast)
        spec, shin = (_u(rng, 0.1, 0.5), _u(rng, 0.3, 0.8)) if rng.random() < 0.4 else (0.0, 0.0)
        pattern = "grid_tiles"
    elif family == "planks":
        width = _u(rng, 0.08, 0.25)
        k = max(1, round(1.0 / width))
        params += [("k", k), ("shade", _u(rng, 0.05, 0.2))]
        tile_m, pattern = k * width, "planks"
        info.update(plank_m=width)
        rgb = (float(rgb[0] * 0.9 + 0.1), float(rgb[1] * 0.75), float(rgb[2] * 0.55))
    elif family == "carpet":
        params += [("amp", _u(rng, 0.05, 0.15))]
        tile_m, pattern = _u(rng, 0.5, 1.0), "carpet"
    elif family == "concrete":
        params += [("amp", _u(rng, 0.015, 0.05))]
        tile_m, pattern = _u(rng, 0.8, 1.5), "concrete"
        rgb = (rgb[1], rgb[1], rgb[1])
    elif family == "linoleum":
        params += [("amp", _u(rng, 0.04, 0.1))]
        tile_m, pattern = _u(rng, 0.6, 1.2), "linoleum"
        spec, shin = _u(rng, 0.5, 0.9), _u(rng, 0.6, 0.95)
        info.update(specular=spec)
    else:  # rug
        params += [("k", int(rng.integers(2, 5))), ("rgb2", _packed(_rgb(rng, 0.1, 0.7)))]
        tile_m, pattern = _u(rng, 0.8, 1.6), "rug"
    b.materials[name] = TextureSpec(
        pattern=pattern,
        rgb=rgb,
        seed=int(rng.integers(1 << 30)),
        tile_m=tile_m,
        size=512,
        params=tuple(params),
        specular=spec,
        shininess=shin,
    )
    return name, info


def _plain(
    b: _Builder, name: str, pattern: str, rgb: tuple[float, float, float], tile_m: float, **params: float
) -> str:
    b.materials[name] = TextureSpec(
        pattern=pattern,
        rgb=rgb,
        seed=int(b.rng.integers(1 << 30)),
        tile_m=tile_m,
        size=256,
        params=tuple(sorted(params.items())),
    )
    return name


# --------------------------------------------------------------------------- geometry


def _floor_pieces(
    x0: float, y0: float, x1: float, y1: float, hole: tuple[float, float, float, float] | None
) -> list[tuple[float, float, float, float]]:
    if hole is None:
        return [(x0, y0, x1, y1)]
    hx0, hy0, hx1, hy1 = hole
    out = [(x0, y0, hx0, y1)]
    if hx1 < x1:
        out.append((hx1, y0, x1, y1))
    if hy0 > y0:
        out.append((hx0, y0, hx1, hy0))
    if hy1 < y1:
        out.append((hx0, hy1, hx1, y1))
    return [p for p in out if p[2] - p[0] > 1e-6 and p[3] - p[1] > 1e-6]


def _split_x(
    pieces: list[tuple[float, float, float, float]], xs: float
) -> tuple[list[tuple[float, float, float, float]], list[tuple[float, float, float, float]]]:
    before, after = [], []
    for a0, c0, a1, c1 in pieces:
        if a1 <= xs:
            before.append((a0, c0, a1, c1))
        elif a0 >= xs:
            after.append((a0, c0, a1, c1))
        else:
            before.append((a0, c0, xs, c1))
            after.append((xs, c0, a1, c1))
    return before, after


def random_scene(seed: int, stratum: dict[str, Any] | None = None, kind: str = "random") -> Scene:
    """The randomized scene ``seed`` (deterministic).

    ``stratum`` (:func:`monohazard.sim.strata.stratum`) fixes the hazard kind, look-alike, cafe,
    floor family, lighting, shadows, noise level, fps and image size; every other factor is drawn
    from the seed as without it. ``kind`` is the scene kind recorded (``stratified`` then).
    """
    st = stratum or {}
    cam = draw_camera(seed, stratum)
    rng_path = factor_rng(seed, "path")
    b = _Builder(kind=kind, seed=seed, rng=factor_rng(seed, "hazard"))
    factors: dict[str, Any] = {}
    if stratum is not None:
        factors["stratum"] = dict(stratum)

    # --- drive length and where the hazard (or look-alike) is
    hazard_x = _u(rng_path, 3.6, 4.8)
    stop_gap = _u(rng_path, 0.6, 1.0)
    n_cap = MAX_FRAMES[(int(cam["width"]), int(cam["height"]))]
    stop_time = cam["stop_duration"] + (1.0 if cam["stop_at"] is not None else 0.0)
    reach = cam["speed"] * max((n_cap - 1) / cam["fps"] - stop_time, 0.5)
    travel = max(min(hazard_x - stop_gap, 3.5, reach), 0.4)
    start_y = _u(rng_path, -0.1, 0.1)

    # --- hazard
    rng = b.rng
    hazard = _choice(rng, HAZARDS, HAZARD_P)
    hazard = str(st.get("hazard", hazard))  # a stratum replaces the draw (all draws are made either way)
    factors["hazard"] = hazard
    lookalike = _choice(rng, LOOKALIKES) if hazard == "none" else None
    if st.get("lookalike"):
        lookalike = str(st["lookalike"])
    cafe = bool(st.get("cafe", False))
    if stratum is not None:
        factors["cafe"] = cafe
    factors["lookalike"] = lookalike or "-"
    room_y0 = start_y - _u(rng, 1.4, 2.8)
    room_y1 = start_y + _u(rng, 1.4, 2.8)
    x0 = -1.0
    height = _u(rng, 2.5, 3.2)
    hole: tuple[float, float, float, float] | None = None
    depth = 0.0
    x1 = hazard_x + _u(rng, 2.0, 3.0)
    nose = 0.0
    full = bool(rng.random() < 0.5)
    hy0, hy1 = room_y0, room_y1
    if not full:
        w = _u(rng, 1.6, 2.6)
        c = start_y + _u(rng, -0.3, 0.3)
        hy0, hy1 = max(c - w / 2, room_y0 + 0.6), min(c + w / 2, room_y1 - 0.6)
    if hazard == "stairs":
        n = int(rng.integers(1, 13))
        riser = _u(rng, 0.10, 0.20)
        tread = _u(rng, 0.25, 0.32)
        nose = _u(rng, 0.015, 0.035) if rng.random() < 0.5 else 0.0
        depth = n * riser
        x1 = hazard_x + (n - 1) * tread + _u(rng, 1.2, 2.0)
        hole = (hazard_x, hy0, x1, hy1)
        factors.update(steps=n, riser=riser, tread=tread, nosing=nose > 0, drop=depth, full_width=full)
    elif hazard in ("curb", "ledge"):
        depth = _u(rng, 0.05, 0.20) if hazard == "curb" else _u(rng, 0.25, 1.0)
        depth = max(depth, 0.052)
        hole = (hazard_x, hy0, x1, hy1)
        factors.update(drop=depth, full_width=full)
    elif hazard == "platform":
        depth = _u(rng, 0.3, 1.0)
        half = _u(rng, 0.9, 1.3)
        factors.update(drop=depth, platform_half_width=half)
    z_bottom = -depth - 0.1

    # --- floor
    rng_floor = factor_rng(seed, "floor")
    family = _choice(rng_floor, FLOOR_FAMILIES)
    family = str(st.get("floor", family))
    b.rng = rng_floor
    floor_mat, floor_info = _floor_material(b, "floor", family, rng_floor)
    factors["floor"] = family
    factors["floor_detail"] = floor_info
    low_mat, _ = _floor_material(b, "lower_floor", _choice(rng_floor, FLOOR_FAMILIES), rng_floor)

    # --- robot-level floor pieces (+ look-alikes that change the floor)
    b.rng = factor_rng(seed, "hazard")
    cast(Any, b.rng.bit_generator).advance(1000)  # apart from the hazard draws
    if hazard == "platform":
        py0, py1 = start_y - factors["platform_half_width"], start_y + factors["platform_half_width"]
        pieces = [(x0, py0, hazard_x, py1)]
    else:
        pieces = _floor_pieces(x0, room_y0, x1, room_y1, hole)
    lk: dict[str, Any] = {}
    if lookalike == "colour_change":
        before, after = _split_x(pieces, hazard_x)
        other, _ = _floor_material(b, "floor_b", _choice(rng_floor, FLOOR_FAMILIES), rng_floor)
        for i, p in enumerate(before):
            b.add(f"floor{i}", (p[0], p[1], z_bottom), (p[2], p[3], 0.0), "floor", floor_mat, "floor")
        for i, p in enumerate(after):
            b.add(f"floor_b{i}", (p[0], p[1], z_bottom), (p[2], p[3], 0.0), "floor", other, "floor")
    else:
        for i, p in enumerate(pieces):
            b.add(f"floor{i}", (p[0], p[1], z_bottom), (p[2], p[3], 0.0), "floor", floor_mat, "floor")
    if lookalike == "ramp":
        up = bool(b.rng.random() < 0.6)
        angle = _u(b.rng, 2.0, 7.5)
        rise = _u(b.rng, 0.04, 0.12) if up else _u(b.rng, 0.02, 0.045)
        rise = min(rise, (x1 - hazard_x - 0.5) * math.tan(math.radians(angle)))  # fits the room
        nstep = max(2, math.ceil(rise / 0.005))
        run = rise / math.tan(math.radians(angle))
        lk.update(ramp_deg=angle, ramp_rise=rise if up else -rise)
        ramp_mat, _ = _floor_material(b, "ramp", family, rng_floor)
        if up:
            for k in range(nstep):
                xa = hazard_x + k * run / nstep
                b.add(
                    f"ramp{k}",
                    (xa, room_y0, z_bottom),
                    (x1, room_y1, (k + 1) * rise / nstep),
                    "floor",
                    ramp_mat,
                    "ramp",
                )
        else:
            # cut the floor at the ramp's top and step down in 5 mm steps to -rise
            for bx in [bb for bb in b.boxes if bb.role == "floor"]:
                if bx.hi[0] > hazard_x:
                    b.boxes.remove(bx)
                    if bx.lo[0] < hazard_x:
                        b.add(bx.name, bx.lo, (hazard_x, bx.hi[1], bx.hi[2]), "floor", bx.material, "floor")
            for k in range(nstep):
                xa = hazard_x + k * run / nstep
                xb = hazard_x + (k + 1) * run / nstep if k < nstep - 1 else x1
                b.add(
                    f"ramp{k}",
                    (xa, room_y0, z_bottom),
                    (xb, room_y1, -(k + 1) * rise / nstep),
                    "floor",
                    ramp_mat,
                    "ramp",
                )
    elif lookalike == "threshold":
        w, h = _u(b.rng, 0.04, 0.12), _u(b.rng, 0.005, 0.019)
        lk.update(threshold_h=h)
        mat = _plain(b, "threshold", "plain", _rgb(b.rng, 0.2, 0.8), 0.3)
        b.add("threshold", (hazard_x, room_y0, -0.01), (hazard_x + w, room_y1, h), "floor", mat, "threshold")
    elif lookalike == "rug":
        lx, ly, th = _u(b.rng, 1.2, 2.5), _u(b.rng, 0.8, 1.8), _u(b.rng, 0.005, 0.015)
        mat = _plain(
            b,
            "rug",
            "rug",
            _rgb(b.rng, 0.2, 0.8),
            _u(b.rng, 0.5, 1.0),
            k=int(b.rng.integers(2, 4)),
            rgb2=_packed(_rgb(b.rng, 0.1, 0.6)),
        )
        ry = start_y + _u(b.rng, -0.3, 0.3) - ly / 2
        b.add("rug", (hazard_x, ry, -0.005), (hazard_x + lx, ry + ly, th), "floor", mat, "rug")
    elif lookalike == "stripe":
        w = _u(b.rng, 0.05, 0.25)
        lk.update(stripe_w=w)
        mat = _plain(b, "stripe", "plain", _rgb(b.rng, 0.03, 0.15), 0.3)
        b.add("stripe", (hazard_x, room_y0, -0.004), (hazard_x + w, room_y1, 0.001), "floor", mat, "stripe")
    factors["lookalike_detail"] = lk

    # --- drops: lower level, stairs, edges
    if hazard == "stairs":
        assert hole is not None
        n, riser, tread = int(factors["steps"]), float(factors["riser"]), float(factors["tread"])
        stair_mat, _ = _floor_material(b, "stairs", _choice(rng_floor, FLOOR_FAMILIES), rng_floor)
        for k in range(1, n):
            b.add(
                f"tread{k}",
                (hazard_x + (k - 1) * tread, hy0, z_bottom),
                (hazard_x + k * tread, hy1, -k * riser),
                "tread",
                stair_mat,
                "stairs",
            )
            if nose > 0:
                b.add(
                    f"nose{k}",
                    (hazard_x + k * tread, hy0, -k * riser - 0.03),
                    (hazard_x + k * tread + nose, hy1, -k * riser),
                    "tread",
                    stair_mat,
                    "stairs",
                )
        b.add(
            "lower_floor",
            (hazard_x + (n - 1) * tread, hy0, z_bottom),
            (x1, hy1, -n * riser),
            "lower_floor",
            low_mat,
            "stairs",
        )
        if nose > 0:
            b.add("nose0", (hazard_x, hy0, -0.03), (hazard_x + nose, hy1, 0.0), "floor", floor_mat, "floor")
        _hole_edges(b, (hazard_x + nose, hy0, x1, hy1), (x0, room_y0, x1, room_y1), depth, riser, "stairs")
    elif hazard in ("curb", "ledge"):
        assert hole is not None
        b.add("lower_floor", (hole[0], hole[1], z_bottom), (hole[2], hole[3], -depth), "lower_floor", low_mat, hazard)
        _hole_edges(b, hole, (x0, room_y0, x1, room_y1), depth, depth, hazard)
    elif hazard == "platform":
        py0, py1 = start_y - factors["platform_half_width"], start_y + factors["platform_half_width"]
        for i, (a0, c0, a1, c1) in enumerate(
            [(x0, room_y0, x1, py0), (x0, py1, x1, room_y1), (hazard_x, py0, x1, py1)]
        ):
            b.add(f"lower_floor{i}", (a0, c0, z_bottom), (a1, c1, -depth), "lower_floor", low_mat, "platform")
        for p0, p1 in (((hazard_x, py0), (x0, py0)), ((x0, py1), (hazard_x, py1)), ((hazard_x, py1), (hazard_x, py0))):
            b.drop_edges.append(DropEdge(b.new_id("edge"), p0, p1, depth, depth, "platform"))
    elif hazard == "table":
        ly = _u(b.rng, 1.0, 1.8)
        th = _u(b.rng, 0.4, 1.1)
        _table(b, hazard_x, start_y + _u(b.rng, -0.3, 0.3) - ly / 2, _u(b.rng, 0.6, 1.2), ly, th)
        factors.update(overhang_h=th)
    elif hazard == "shelf":
        d = _u(b.rng, 0.25, 0.4)
        x1 = hazard_x + d
        ln = _u(b.rng, 1.2, 2.5)
        sh = _u(b.rng, 0.3, 1.55)
        c = start_y + _u(b.rng, -0.3, 0.3)
        _shelf(b, (hazard_x, c - ln / 2), (x1, c + ln / 2), sh, "xmax")
        factors.update(overhang_h=sh)
    if hole is not None:
        b.taken.append((hole[0] - 0.3, hole[1] - 0.3, hole[2], hole[3] + 0.3))

    # --- walls, decor, ceiling
    rng_w = factor_rng(seed, "walls")
    b.rng = rng_w
    finish = _choice(rng_w, WALL_FINISHES)
    factors["walls"] = finish
    if finish == "paint":
        wall = _plain(b, "wall", "paint", _rgb(rng_w, 0.5, 0.9), _u(rng_w, 0.6, 1.2), amp=_u(rng_w, 0.03, 0.1))
    else:
        wall = _plain(
            b,
            "wall",
            "wallpaper",
            _rgb(rng_w, 0.5, 0.9),
            _u(rng_w, 0.5, 1.0),
            k=int(rng_w.integers(3, 9)),
            rgb2=_packed(_rgb(rng_w, 0.2, 0.7)),
        )
    ceil = _plain(b, "ceiling", "paint", _rgb(rng_w, 0.7, 0.95), 1.0, amp=0.04)
    t = 0.15
    y0, y1 = room_y0, room_y1
    b.add("wall_xmin", (x0 - t, y0 - t, z_bottom), (x0, y1 + t, height), "wall", wall, "walls")
    b.add("wall_xmax", (x1, y0 - t, z_bottom), (x1 + t, y1 + t, height), "wall", wall, "walls")
    b.add("wall_ymin", (x0, y0 - t, z_bottom), (x1, y0, height), "wall", wall, "walls")
    b.add("wall_ymax", (x0, y1, z_bottom), (x1, y1 + t, height), "wall", wall, "walls")
    b.add("ceiling", (x0 - t, y0 - t, height), (x1 + t, y1 + t, height + 0.1), "ceiling", ceil, "ceiling")
    level_x1 = hazard_x if hazard in ("stairs", "curb", "ledge", "platform") else x1
    skirting = bool(rng_w.random() < 0.6) and hazard != "platform"
    decor: list[str] = []
    if skirting:
        sk = _plain(b, "skirting", "plain", _rgb(rng_w, 0.1, 0.95), 0.5)
        h = _u(rng_w, 0.06, 0.12)
        b.add("skirt_xmin", (x0, y0, 0.0), (x0 + 0.015, y1, h), "decor", sk, "decor")
        b.add("skirt_ymin", (x0 + 0.015, y0, 0.0), (level_x1, y0 + 0.015, h), "decor", sk, "decor")
        b.add("skirt_ymax", (x0 + 0.015, y1 - 0.015, 0.0), (level_x1, y1, h), "decor", sk, "decor")
        decor.append("skirting")
    if rng_w.random() < 0.5 and level_x1 - x0 > 2.5 and hazard != "platform":
        dx = _u(rng_w, x0 + 0.3, level_x1 - 1.2)
        side = bool(rng_w.random() < 0.5)
        door = _plain(b, "door", "planks", _rgb(rng_w, 0.2, 0.8), 1.0, k=1, shade=0.05)
        yy = (y1 - 0.03, y1) if side else (y0, y0 + 0.03)
        b.add("door", (dx, yy[0], 0.0), (dx + 0.9, yy[1], 2.05), "decor", door, "decor")
        decor.append("door")
    n_posters = int(rng_w.integers(0, 4))
    for i in range(n_posters):
        pw, ph = _u(rng_w, 0.4, 1.0), _u(rng_w, 0.5, 1.0)
        pz = _u(rng_w, 1.0, min(2.1, height - ph - 0.1))
        mat = _plain(
            b, f"poster{i}", "poster", _rgb(rng_w, 0.5, 0.95), max(pw, ph), rgb2=_packed(_rgb(rng_w, 0.05, 0.8))
        )
        px = _u(rng_w, x0 + 0.2, x1 - pw - 0.2)
        if rng_w.random() < 0.5:
            b.add(f"poster{i}", (px, y1 - 0.006, pz), (px + pw, y1, pz + ph), "decor", mat, "decor")
        else:
            b.add(f"poster{i}", (px, y0, pz), (px + pw, y0 + 0.006, pz + ph), "decor", mat, "decor")
    if n_posters:
        decor.append(f"posters{n_posters}")
    factors["decor"] = "+".join(decor) or "-"

    # --- lighting
    rng_l = factor_rng(seed, "lighting")
    b.rng = rng_l
    lighting = _choice(rng_l, LIGHTINGS)
    shadows = bool(rng_l.random() < 0.5)
    lighting, shadows = str(st.get("lighting", lighting)), bool(st.get("shadows", shadows))
    shadows = shadows or lookalike == "shadow"
    factors["lighting"] = lighting
    factors["shadows"] = shadows
    lights: list[Light] = []
    emissive: list[str] = []
    zl = height - 0.05
    xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    if lighting == "panels":
        ambient = _u(rng_l, 0.3, 0.45)
        panel = _plain(b, "panel", "plain", (0.97, 0.97, 0.95), 0.5, amp=0.005)
        emissive.append(panel)
        n = int(rng_l.integers(2, 5))
        for i in range(n):
            px = x0 + (i + 0.5) * (x1 - x0) / n
            b.add(
                f"panel{i}",
                (px - 0.3, ym - 0.3, height - 0.02),
                (px + 0.3, ym + 0.3, height),
                "ceiling",
                panel,
                "lights",
            )
            lights.append(
                Light(
                    f"panel{i}",
                    (px, ym, zl - 0.05),
                    (0.0, 0.0, -1.0),
                    _u(rng_l, 0.25, 0.4),
                    0.3,
                    attenuation=(1.0, 0.05, 0.02),
                    castshadow=shadows and i == 0,
                )
            )
    elif lighting == "spots":
        ambient = _u(rng_l, 0.18, 0.3)
        for i in range(int(rng_l.integers(2, 5))):
            px, py = _u(rng_l, x0 + 0.5, x1 - 0.5), _u(rng_l, y0 + 0.3, y1 - 0.3)
            lights.append(
                Light(
                    f"spot{i}",
                    (px, py, zl),
                    (_u(rng_l, -0.3, 0.3), _u(rng_l, -0.3, 0.3), -1.0),
                    _u(rng_l, 0.5, 0.9),
                    0.4,
                    cutoff=_u(rng_l, 25, 45),
                    castshadow=shadows and i == 0,
                )
            )
    elif lighting == "window":
        ambient = _u(rng_l, 0.3, 0.4)
        wside = 1.0 if rng_l.random() < 0.5 else -1.0
        win = _plain(b, "window", "plain", (0.95, 0.97, 1.0), 1.0, amp=0.01)
        emissive.append(win)
        wx = _u(rng_l, x0 + 0.5, max(x0 + 0.6, x1 - 2.0))
        wy = y1 - 0.01 if wside > 0 else y0
        b.add("window", (wx, wy, 0.9), (wx + 1.5, wy + 0.01, 2.2), "decor", win, "decor")
        lights.append(
            Light(
                "sun",
                (wx + 0.75, wy, 2.0),
                (_u(rng_l, -0.4, 0.4), -wside * 0.8, -0.6),
                _u(rng_l, 0.6, 0.9),
                0.5,
                directional=True,
                castshadow=shadows,
            )
        )
    else:  # dim
        ambient = _u(rng_l, 0.12, 0.2)
        lights.append(
            Light("dim", (xm, ym, zl), (0.2, 0.1, -1.0), _u(rng_l, 0.1, 0.2), 0.1, directional=True, castshadow=shadows)
        )
    if lookalike == "shadow":
        dxl = _u(rng_l, 0.3, 0.8)
        zb = _u(rng_l, 1.85, 2.2)
        xb = hazard_x - dxl * zb
        beam = _plain(b, "beam", "plain", _rgb(rng_l, 0.3, 0.8), 0.5)
        b.add("beam", (xb, y0, zb), (xb + _u(rng_l, 0.15, 0.3), y1, zb + 0.15), "beam", beam, "beam")
        lights.insert(
            0, Light("shadow_sun", (xb - 1.0, ym, zl), (dxl, 0.0, -1.0), 0.6, 0.3, directional=True, castshadow=True)
        )
        lights = [lights[0]] + [
            Light(li.name, li.pos, li.dir, li.diffuse, li.specular, li.directional, False, li.cutoff, li.attenuation)
            for li in lights[1:]
        ]

    # --- furniture, away from the drive corridor and the drop region
    rng_f = factor_rng(seed, "furniture")
    b.rng = rng_f
    corridor = (x0, start_y - 0.9, x1, start_y + 0.9)
    avoid = [corridor] + ([] if hole is None else [(hole[0] - 0.3, hole[1] - 0.3, hole[2], hole[3] + 0.3)])
    if hazard == "platform":
        pw = factors["platform_half_width"]
        avoid = [
            corridor,
            (x0, -99.0, x1, start_y - pw + 1e-3),
            (x0, start_y + pw - 1e-3, x1, 99.0),
            (hazard_x - 0.3, -99.0, x1, 99.0),
        ]
    no_overhang = hazard == "none"  # false-alarm rooms: nothing in the overhang band
    counts: dict[str, int] = {}
    fx1 = x1 - 0.05 if hazard not in ("curb", "ledge", "stairs") else hazard_x - 0.3
    n_items = int(rng_f.integers(2, 8)) + (4 if cafe else 0)
    for _ in range(n_items):
        item = _choice(rng_f, FURNITURE)
        if cafe:  # a cafe of chairs and stools
            item = "chair" if rng_f.random() < 0.5 else "stool"
        if _place(b, item, (x0 + 0.05, y0 + 0.05, fx1, y1 - 0.05), avoid, no_overhang, counts):
            counts[item] = counts.get(item, 0) + 1
    factors["furniture"] = counts
    factors["furniture_n"] = sum(counts.values())

    stops: tuple[tuple[float, float, float], ...] = ()
    if cam["stop_at"] is not None:
        t_stop = cam["stop_at"] * travel / cam["speed"]
        stops = ((t_stop, cam["stop_duration"], float(np.radians(cam["turn_deg"]))),)
    path = PathSpec(
        start_xy=(0.0, start_y),
        heading=0.0,
        travel=travel,
        yaw_amp=float(np.radians(cam["yaw_amp_deg"])),
        yaw_period=cam["yaw_period"],
        yaw_phase=cam["yaw_phase"],
        hazard_distance=hazard_x if hazard != "none" else float("inf"),
        bob_amp=cam["bob_amp"],
        bob_freq=cam["bob_freq"],
        pitch_wobble=float(np.radians(cam["pitch_wobble_deg"])),
        stops=stops,
    )
    effects = draw_effects(factor_rng(seed, "effects"), st.get("noise"))
    if effects["distortion"]:
        # Strong barrel coefficients with a wide field of view fold the plumb_bob model over
        # inside the image (no inverse at the corners): shrink them until the ideal render's
        # margin stays under 30 % of the width (a lens a calibration could have produced).
        pin = PinholeCamera.from_fov(int(cam["width"]), int(cam["height"]), float(cam["hfov_deg"]))
        while margin_px(pin, effects["distortion"]) > 0.3 * pin.width:
            effects["distortion"] = [0.8 * d for d in effects["distortion"]]
    factors.update(
        fps=cam["fps"],
        speed=round(cam["speed"], 3),
        camera_height=round(cam["camera_height"], 3),
        pitch_deg=round(cam["pitch_deg"], 2),
        hfov_deg=round(cam["hfov_deg"], 2),
        size=f"{cam['width']}x{cam['height']}",
        stop=cam["stop_at"] is not None,
        turn=cam["turn_deg"] != 0.0,
        noise=effects["noise_level"],
        distortion=bool(effects["distortion"]),
        jpeg=effects["jpeg_quality"] is not None,
        travel=round(travel, 3),
    )
    return Scene(
        kind=kind,
        seed=int(seed),
        room_lo=(x0, y0),
        room_hi=(x1, y1),
        ceiling_z=height,
        boxes=tuple(b.boxes),
        materials=dict(b.materials),
        drop_edges=tuple(b.drop_edges),
        overhangs=tuple(b.overhangs),
        path=path,
        lights=tuple(lights),
        ambient=ambient,
        shadows=shadows,
        emissive=tuple(emissive),
        factors=factors,
        camera=cam,
        effects=effects,
    )


def _place(
    b: _Builder,
    item: str,
    area: tuple[float, float, float, float],
    avoid: list[tuple[float, float, float, float]],
    no_overhang: bool,
    counts: dict[str, int],
) -> bool:
    """Place one piece of furniture of kind ``item`` in ``area``; False if it did not fit."""
    rng = b.rng
    ax0, ay0, ax1, ay1 = area
    if item in ("box", "bin"):
        before = len(b.boxes)
        _clutter(b, 1, area, avoid)
        if item == "bin" and len(b.boxes) > before:  # a bin: narrow and tall
            last = b.boxes[-1]
            cx, cy, _ = last.center
            r = _u(rng, 0.12, 0.2)
            b.boxes[-1] = type(last)(
                last.name,
                (cx - r, cy - r, 0.0),
                (cx + r, cy + r, _u(rng, 0.4, 0.75)),
                "clutter",
                last.material,
                last.group,
            )
        return len(b.boxes) > before
    if item == "shelf":
        # a wall shelf on a side wall; in false-alarm rooms above the band only
        # false-alarm rooms: the board and its brackets (up to 0.24 m below it) above the band
        h = _u(rng, 1.85, 1.95) if no_overhang else _u(rng, 0.3, 1.8)
        depth, length = _u(rng, 0.25, 0.35), _u(rng, 0.8, 1.6)
        for _ in range(20):
            sx = _u(rng, ax0 + 0.1, max(ax0 + 0.2, ax1 - length - 0.1))
            side = "ymax" if rng.random() < 0.5 else "ymin"
            lo, hi = (
                ((sx, ay1 + 0.05 - depth), (sx + length, ay1 + 0.05))
                if side == "ymax"
                else ((sx, ay0 - 0.05), (sx + length, ay0 - 0.05 + depth))
            )
            rect = (lo[0], lo[1], hi[0], hi[1])
            if b.free(*rect, gap=0.1) and not _hits(rect, avoid):
                _shelf(b, lo, hi, h, side)
                if no_overhang:
                    b.overhangs.pop()
                return True
        return False
    for _ in range(30):
        if item == "table":
            if no_overhang:
                return False
            lx, ly = _u(rng, 0.6, 1.2), _u(rng, 0.6, 1.2)
        elif item == "bench":
            lx, ly = (
                (_u(rng, 1.0, 1.6), _u(rng, 0.35, 0.45))
                if rng.random() < 0.5
                else (_u(rng, 0.35, 0.45), _u(rng, 1.0, 1.6))
            )
        else:
            lx = ly = 0.5
        if ax1 - ax0 <= lx or ay1 - ay0 <= ly:
            return False
        px, py = _u(rng, ax0, ax1 - lx), _u(rng, ay0, ay1 - ly)
        rect = (px, py, px + lx, py + ly)
        if not b.free(*rect, gap=0.15) or _hits(rect, avoid):
            continue
        if item == "table":
            _table(b, px, py, lx, ly, _u(rng, 0.4, 1.1))
        elif item == "bench":
            _bench(b, px, py, lx, ly)
        else:
            _chair(b, px + 0.25, py + 0.25, stool=item == "stool")
        return True
    return False


def _hits(rect: tuple[float, float, float, float], avoid: list[tuple[float, float, float, float]]) -> bool:
    return any(not (rect[2] <= a0 or rect[0] >= a1 or rect[3] <= c0 or rect[1] >= c1) for a0, c0, a1, c1 in avoid)


def _bench(b: _Builder, x0: float, y0: float, lx: float, ly: float) -> None:
    g = b.new_id("bench")
    mat = _plain(b, f"{g}_mat", "planks", _rgb(b.rng, 0.2, 0.7), 1.0, k=4, shade=0.1)
    h = _u(b.rng, 0.40, 0.48)
    th, leg = 0.04, 0.05
    b.add(f"{g}_seat", (x0, y0, h - th), (x0 + lx, y0 + ly, h), "bench", mat, g)
    corners: list[XYZ] = [
        (x0, y0, 0.0),
        (x0 + lx - leg, y0, 0.0),
        (x0, y0 + ly - leg, 0.0),
        (x0 + lx - leg, y0 + ly - leg, 0.0),
    ]
    for i, (cx, cy, _) in enumerate(corners):
        b.add(f"{g}_leg{i}", (cx, cy, 0.0), (cx + leg, cy + leg, h - th), "bench", mat, g)
    b.taken.append((x0, y0, x0 + lx, y0 + ly))
