"""MuJoCo model (MJCF XML) of a scene: boxes as UV-mapped meshes with metric textures.

MuJoCo's built-in box texturing does not keep a fixed texture scale on every face, so each
box is a 24-vertex mesh whose UVs are world coordinates divided by the material's tile
size: textures are continuous across neighbouring boxes and have the same real-world
scale everywhere.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from monohazard.sim.scenes import Box, Light, Scene
from monohazard.sim.textures import texture_file

#: Distances to the near and far clipping planes, metres.
Z_NEAR = 0.05
Z_FAR = 60.0


def box_mesh(
    box: Box, tile_m: float, uv_rot: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Vertices (24, 3) relative to the box centre, UVs (24, 2) and outward triangles (12, 3).

    ``uv_rot`` (radians) turns the texture on horizontal faces (floors laid at an angle).
    """
    cr, sr = np.cos(uv_rot), np.sin(uv_rot)
    c = np.asarray(box.center)
    h = np.asarray(box.half)
    verts: list[NDArray[np.float64]] = []
    uvs: list[tuple[float, float]] = []
    faces: list[tuple[int, int, int]] = []
    for ax in range(3):
        u_ax, v_ax = (a for a in range(3) if a != ax)
        for sgn in (-1.0, 1.0):
            corners = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[ax], p[u_ax], p[v_ax] = sgn * h[ax], a * h[u_ax], b * h[v_ax]
                corners.append(p)
            base = len(verts)
            for p in corners:
                w = p + c
                verts.append(p)
                a_, b_ = float(w[u_ax] / tile_m), float(w[v_ax] / tile_m)
                if ax == 2 and uv_rot:
                    a_, b_ = cr * a_ - sr * b_, sr * a_ + cr * b_
                uvs.append((a_, b_))
            n = np.cross(corners[1] - corners[0], corners[2] - corners[0])
            if n[ax] * sgn > 0:
                faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
            else:
                faces += [(base, base + 2, base + 1), (base, base + 3, base + 2)]
    return np.array(verts), np.array(uvs), np.array(faces, dtype=np.int64)


def _fmt(a: NDArray[np.float64] | NDArray[np.int64]) -> str:
    return " ".join(f"{x:.7g}" for x in np.asarray(a).ravel())


def scene_xml(
    scene: Scene, texture_dir: str | Path, width: int, height: int, fovy_deg: float
) -> str:
    """MJCF of ``scene`` with one fixed camera ``cam`` (posed per frame by the renderer).

    Parameters
    ----------
    scene : Scene
    texture_dir : str or Path
        Where the texture PNGs are cached.
    width, height : int
        Offscreen buffer size, pixels.
    fovy_deg : float
        MuJoCo's vertical field of view, degrees.
    """
    extent = 10.0
    assets: list[str] = []
    for name, spec in scene.materials.items():
        png = texture_file(spec, texture_dir)
        assets.append(f'<texture name="tex_{name}" type="2d" file="{png.resolve()}"/>')
        emission = 0.8 if name in scene.emissive else 0.0
        assets.append(
            f'<material name="mat_{name}" texture="tex_{name}" rgba="1 1 1 1" '
            f'specular="{spec.specular:.4g}" shininess="{spec.shininess:.4g}" reflectance="0" '
            f'emission="{emission:.3g}"/>'
        )
    geoms: list[str] = []
    for b in scene.boxes:
        mat = scene.materials[b.material]
        v, uv, f = box_mesh(b, mat.tile_m, mat.param("uv_rot", 0.0))
        assets.append(
            f'<mesh name="mesh_{b.name}" vertex="{_fmt(v)}" texcoord="{_fmt(uv)}" '
            f'face="{_fmt(f)}"/>'
        )
        cx, cy, cz = b.center
        geoms.append(
            f'<geom name="{b.name}" type="mesh" mesh="mesh_{b.name}" material="mat_{b.material}" '
            f'pos="{cx:.7g} {cy:.7g} {cz:.7g}" contype="0" conaffinity="0"/>'
        )
    (x0, y0), (x1, y1) = scene.room_lo, scene.room_hi
    xm, ym, zt = 0.5 * (x0 + x1), 0.5 * (y0 + y1), scene.ceiling_z - 0.05
    nl = "\n    "
    if scene.lights:
        lights = nl.join(_light_xml(light) for light in scene.lights)
        shadowsize = 2048 if scene.shadows else 0
        amb = f"{scene.ambient:.4g}"
    else:  # the legacy look (standard suite): two fixed directional lights, no shadows
        lights = (
            f'<light name="sun" directional="true" pos="{xm:.4g} {ym:.4g} {zt:.4g}" '
            'dir="0.3 0.2 -1"\n           diffuse="0.35 0.35 0.35" specular="0 0 0" '
            f'castshadow="false"/>{nl}'
            f'<light name="fill" directional="true" pos="{xm:.4g} {ym:.4g} {zt:.4g}" '
            'dir="-0.4 -0.3 -0.6"\n           diffuse="0.2 0.2 0.2" specular="0 0 0" '
            'castshadow="false"/>'
        )
        shadowsize = 0
        amb = "0.55"
    return f"""<mujoco model="monohazard_{scene.kind}_{scene.seed}">
  <compiler angle="radian"/>
  <statistic extent="{extent}" center="{xm:.4g} {ym:.4g} 1"/>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="{shadowsize}"/>
    <map znear="{Z_NEAR / extent:.6g}" zfar="{Z_FAR / extent:.6g}"/>
    <headlight active="1" ambient="{amb} {amb} {amb}" diffuse="0 0 0" specular="0 0 0"/>
  </visual>
  <asset>
    {nl.join(assets)}
  </asset>
  <worldbody>
    {lights}
    {nl.join(geoms)}
    <camera name="cam" mode="fixed" pos="0 0 1" quat="1 0 0 0" fovy="{fovy_deg:.9g}"/>
  </worldbody>
</mujoco>
"""


def _light_xml(light: Light) -> str:
    p, d = light.pos, light.dir
    a = light.attenuation
    return (
        f'<light name="{light.name}" directional="{str(light.directional).lower()}" '
        f'pos="{p[0]:.4g} {p[1]:.4g} {p[2]:.4g}" dir="{d[0]:.4g} {d[1]:.4g} {d[2]:.4g}" '
        f'diffuse="{light.diffuse:.4g} {light.diffuse:.4g} {light.diffuse:.4g}" '
        f'specular="{light.specular:.4g} {light.specular:.4g} {light.specular:.4g}" '
        f'castshadow="{str(light.castshadow).lower()}" cutoff="{light.cutoff:.4g}" '
        f'attenuation="{a[0]:.4g} {a[1]:.4g} {a[2]:.4g}"/>'
    )
