"""Seeded procedural textures (numpy only) written as PNG files for MuJoCo.

Every surface of a rendered scene needs texture at a real-world scale so that optical flow
and feature matching have something to track. A texture here is one square tile that the
mesh UVs repeat every ``tile_m`` metres (see :mod:`monohazard.sim.mjcf`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

#: Legacy patterns (standard suite) and the randomized-scene families (:mod:`.randomize`).
PATTERNS = (
    "noise",
    "tiles",
    "wood",
    "speckle",
    "grid_tiles",
    "planks",
    "carpet",
    "concrete",
    "linoleum",
    "rug",
    "paint",
    "wallpaper",
    "poster",
    "plain",
)

TEXTURE_VERSION = 2


@dataclass(frozen=True)
class TextureSpec:
    """A procedural texture.

    Attributes
    ----------
    pattern : str
        One of :data:`PATTERNS`.
    rgb : tuple of float
        Base colour, each channel in [0, 1].
    seed : int
        Noise seed.
    tile_m : float
        Side of one texture tile on the surface, metres.
    size : int
        Side of the PNG, pixels.
    """

    pattern: str
    rgb: tuple[float, float, float]
    seed: int
    tile_m: float = 0.75
    size: int = 512
    params: tuple[tuple[str, float], ...] = ()
    specular: float = 0.0
    shininess: float = 0.0

    def param(self, name: str, default: float) -> float:
        """Pattern parameter ``name`` (see :func:`make_texture`), ``default`` if not given."""
        return next((v for k, v in self.params if k == name), default)

    @property
    def key(self) -> str:
        """File-name-safe identity of the texture image (changes with every image parameter).

        ``specular`` and ``shininess`` are material properties, not part of the image.
        """
        r, g, b = (round(c * 255) for c in self.rgb)
        extra = ""
        if self.params:
            import hashlib

            text = ",".join(f"{k}={v:.6g}" for k, v in self.params)
            extra = "_" + hashlib.sha1(text.encode()).hexdigest()[:8]
        return (
            f"{self.pattern}_{r:02x}{g:02x}{b:02x}_{self.seed}_{self.size}{extra}"
            f"_v{TEXTURE_VERSION}"
        )


def value_noise(
    size: int, rng: np.random.Generator, octaves: int = 5, base_cells: int = 4
) -> NDArray[np.float64]:
    """Tileable multi-octave value noise.

    Parameters
    ----------
    size : int
        Output side, pixels.
    rng : numpy.random.Generator
    octaves : int
        Number of octaves; octave k has ``base_cells * 2**k`` lattice cells per side.
    base_cells : int

    Returns
    -------
    ndarray, shape (size, size)
        Values in [0, 1]; the image wraps seamlessly at its borders.
    """
    out = np.zeros((size, size))
    amp, total = 1.0, 0.0
    for k in range(octaves):
        cells = min(base_cells * 2**k, size)
        lattice = rng.random((cells, cells))
        # Periodic bicubic upsampling: pad by wrapping, resize, crop.
        pad = np.pad(lattice, 2, mode="wrap")
        scale = size / cells
        big = cv2.resize(
            pad,
            (round(pad.shape[1] * scale), round(pad.shape[0] * scale)),
            interpolation=cv2.INTER_CUBIC,
        )
        off = round(2 * scale)
        out += amp * big[off : off + size, off : off + size]
        total += amp
        amp *= 0.55
    out /= total
    lo, hi = np.percentile(out, [1, 99])
    return np.asarray(np.clip((out - lo) / max(hi - lo, 1e-9), 0.0, 1.0), dtype=np.float64)


def make_texture(spec: TextureSpec) -> NDArray[np.uint8]:
    """Render a texture tile.

    Every pattern mixes coarse structure with fine random detail (features of 1-3 cm at the
    default tile size) so that flow and features can be tracked from near and far.

    Returns
    -------
    ndarray of uint8, shape (size, size, 3)
        RGB image.
    """
    rng = np.random.default_rng(spec.seed)
    n = spec.size
    base = np.asarray(spec.rgb, dtype=np.float64)
    coarse = value_noise(n, rng, octaves=4, base_cells=3)
    fine = value_noise(n, rng, octaves=3, base_cells=24)
    grain = value_noise(n, rng, octaves=2, base_cells=96)
    detail = 0.6 * (fine - 0.5) + 0.4 * (grain - 0.5)
    yy, xx = np.mgrid[0:n, 0:n] / n
    lum: NDArray[np.float64]
    if spec.pattern == "tiles":
        k = int(rng.integers(2, 5))
        gu = np.abs(((xx * k) % 1.0) - 0.5)
        gv = np.abs(((yy * k) % 1.0) - 0.5)
        grout = (np.maximum(gu, gv) > 0.475).astype(np.float64)
        tile_id = np.floor(xx * k) + k * np.floor(yy * k)
        tile_shade = 0.9 + 0.2 * (np.sin(tile_id * 12.9898 + spec.seed) * 0.5 + 0.5)
        lum = (tile_shade + 0.25 * (coarse - 0.5) + 0.45 * detail) * (1 - 0.5 * grout)
    elif spec.pattern == "wood":
        freq = float(rng.uniform(5, 10))
        rings = np.sin(2 * np.pi * (yy * freq + 1.2 * coarse + 0.15 * fine)) * 0.5 + 0.5
        lum = 0.75 + 0.25 * (rings - 0.5) + 0.45 * detail
    elif spec.pattern == "speckle":
        dots = (rng.random((n, n)) < 0.02).astype(np.float64)
        dots = np.asarray(cv2.GaussianBlur(dots, (0, 0), 1.2), dtype=np.float64) * 6.0
        lum = 0.75 + 0.2 * (coarse - 0.5) + 0.4 * detail - 0.35 * np.clip(dots, 0, 1)
    elif spec.pattern in _FAMILY_PATTERNS:
        return _family_texture(spec, rng, coarse, fine, grain, xx, yy)
    else:  # "noise"
        lum = 0.75 + 0.35 * (coarse - 0.5) + 0.55 * detail
    # Mild colour variation: a second coarse field shifts the hue.
    tint = value_noise(n, rng, octaves=2, base_cells=2)[..., None]
    shift = np.array([0.06, -0.02, -0.05]) * (tint - 0.5) * 2
    rgb = np.clip(lum[..., None] * (base + shift) * 1.1, 0.0, 1.0)
    return np.asarray(np.round(rgb * 255), dtype=np.uint8)


_FAMILY_PATTERNS = frozenset(
    {"grid_tiles", "planks", "carpet", "concrete", "linoleum", "rug", "paint", "wallpaper", "poster", "plain"}
)


def _family_texture(
    spec: TextureSpec,
    rng: np.random.Generator,
    coarse: NDArray[np.float64],
    fine: NDArray[np.float64],
    grain: NDArray[np.float64],
    xx: NDArray[np.float64],
    yy: NDArray[np.float64],
) -> NDArray[np.uint8]:
    """Textures of the randomized scenes; every parameter comes from ``spec.params``.

    Parameters used (defaults in brackets): ``grid_tiles``: ``k`` tiles per texture side [2],
    ``grout_w`` grout width as a fraction of a tile [0.04], ``grout_c`` grout darkening 0..1
    [0.4], ``shade`` tile-to-tile variation [0.1]; ``planks``: ``k`` planks across [4],
    ``shade`` [0.15]; ``carpet``/``concrete``/``linoleum``/``paint``/``plain``: ``amp``
    contrast of the mottling and grain [family default]; ``rug``: ``k`` motif repeats [3];
    ``wallpaper``: ``k`` motif repeats [6]; ``poster``: none. ``rgb2`` (packed 0xRRGGBB) is
    the second colour of rugs, wallpaper and posters.
    """
    n = spec.size
    base = np.asarray(spec.rgb, dtype=np.float64)
    packed = int(spec.param("rgb2", 0x404040))
    second = np.array([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], np.float64) / 255
    detail = 0.6 * (fine - 0.5) + 0.4 * (grain - 0.5)
    mix = np.zeros((n, n))  # 0 = base colour, 1 = second colour
    pat = spec.pattern
    if pat == "grid_tiles":
        k = max(1, round(spec.param("k", 2)))
        gw = spec.param("grout_w", 0.04)
        gu = np.abs(((xx * k) % 1.0) - 0.5)
        gv = np.abs(((yy * k) % 1.0) - 0.5)
        grout = (np.maximum(gu, gv) > 0.5 - gw).astype(np.float64)
        tid = np.floor(xx * k) + k * np.floor(yy * k)
        shade = 1.0 + spec.param("shade", 0.1) * (np.sin(tid * 12.9898 + spec.seed) * 0.5)
        lum = (shade + 0.12 * (coarse - 0.5) + 0.25 * detail) * (1 - spec.param("grout_c", 0.4) * grout)
    elif pat == "planks":
        k = max(1, round(spec.param("k", 4)))
        row = np.floor(yy * k)
        # staggered butt joints: each plank row is offset and has one joint per texture tile
        off = (np.sin(row * 7.31 + spec.seed) * 0.5 + 0.5)
        joint = (np.abs(((xx + off) % 1.0) - 0.5) > 0.496) | (np.abs(((yy * k) % 1.0) - 0.5) > 0.48)
        shade = 1.0 + spec.param("shade", 0.15) * np.sin(row * 3.7 + spec.seed)
        rings = np.sin(2 * np.pi * (yy * k * 3 + 0.8 * coarse + 0.2 * fine)) * 0.5 + 0.5
        lum = (shade * (0.85 + 0.15 * (rings - 0.5)) + 0.3 * detail) * (1 - 0.35 * joint)
    elif pat in ("carpet", "concrete", "linoleum", "paint", "plain"):
        amp = spec.param(
            "amp", {"carpet": 0.12, "concrete": 0.04, "linoleum": 0.08, "paint": 0.06, "plain": 0.05}[pat]
        )
        g = grain if pat == "carpet" else fine
        lum = 0.85 + amp * (1.2 * (coarse - 0.5) + 1.5 * (g - 0.5))
    elif pat == "rug":
        k = max(1, round(spec.param("k", 3)))
        u, v = (xx * k) % 1.0, (yy * k) % 1.0
        diamond = (np.abs(u - 0.5) + np.abs(v - 0.5)) < 0.3
        stripes = (np.floor(yy * k * 8) % 2) == 0
        mix = np.where(diamond, 1.0, np.where(stripes, 0.35, 0.0))
        lum = 0.9 + 0.25 * detail
    elif pat == "wallpaper":
        k = max(1, round(spec.param("k", 6)))
        u, v = (xx * k) % 1.0, (yy * k) % 1.0
        dots = np.hypot(u - 0.5, v - 0.5) < 0.18
        stripe = np.abs(u - 0.5) > 0.45
        mix = np.where(dots, 0.8, np.where(stripe, 0.5, 0.0))
        lum = 0.92 + 0.15 * detail
    else:  # poster: a few coloured blocks and bands
        mix = np.zeros((n, n))
        for _ in range(int(rng.integers(3, 7))):
            x0, y0 = rng.uniform(0, 0.8, 2)
            w, h = rng.uniform(0.1, 0.5, 2)
            mix[(xx >= x0) & (xx < x0 + w) & (yy >= y0) & (yy < y0 + h)] = rng.uniform(0.4, 1.0)
        lum = 0.95 + 0.2 * detail
    colour = base[None, None, :] * (1 - mix[..., None]) + second[None, None, :] * mix[..., None]
    rgb = np.clip(lum[..., None] * colour * 1.1, 0.0, 1.0)
    return np.asarray(np.round(rgb * 255), dtype=np.uint8)


def texture_file(spec: TextureSpec, cache_dir: str | Path) -> Path:
    """Write the texture PNG into ``cache_dir`` (once) and return its path."""
    d = Path(cache_dir)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{spec.key}.png"
    if not path.exists():
        img = make_texture(spec)
        tmp = path.with_suffix(".tmp.png")
        cv2.imwrite(str(tmp), img[..., ::-1])
        tmp.replace(path)
    return path


def default_cache_dir() -> Path:
    """Cache root for textures and rendered scenes.

    ``$MONOHAZARD_CACHE`` if set, else ``$XDG_CACHE_HOME/monohazard`` (``~/.cache/monohazard``).
    """
    import os

    env = os.environ.get("MONOHAZARD_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "monohazard"
