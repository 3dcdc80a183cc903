from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

if importlib.util.find_spec("mujoco") is None:  # do not import it: the GL backend is chosen first
    pytest.skip("mujoco not installed", allow_module_level=True)

from monohazard.geometry.camera import PinholeCamera, ground_points, load_camera_info
from monohazard.geometry.transforms import from_tum, invert
from monohazard.sim.check import ResidualAccumulator, backproject
from monohazard.sim.groundtruth import DROPOFF, FREE, OUTSIDE, OVERHANG
from monohazard.sim.render import SceneRenderer, render_sequence
from monohazard.sim.scenes import make_scene

W, H = 160, 120
HEIGHT, PITCH = 1.1, 3.0


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory, texture_dir: Path) -> Path:
    out = tmp_path_factory.mktemp("seq") / "demo"
    return render_sequence(
        make_scene("demo", 0),
        out,
        n_frames=5,
        width=W,
        height=H,
        camera_height=HEIGHT,
        pitch_deg=PITCH,
        texture_dir=texture_dir,
    )


def _read_list(path: Path) -> list[list[str]]:
    return [
        ln.split() for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")
    ]


def _poses(seq: Path) -> dict[str, np.ndarray]:
    return {r[0]: from_tum(*map(float, r[1:])) for r in _read_list(seq / "groundtruth.txt")}


def test_folder_layout(seq: Path) -> None:
    top = {p.name for p in seq.iterdir()}
    assert top == {
        "rgb",
        "rgb.txt",
        "depth",
        "depth.txt",
        "groundtruth.txt",
        "camera_info.yaml",
        "mounting.yaml",
        "sequence.yaml",
        "ground_truth",
        "masks",
        "masks.txt",
    }
    assert {p.name for p in (seq / "ground_truth").iterdir()} == {
        "grid.npz",
        "hazards.json",
        "scene.json",
        "depth_residual.json",
    }
    rgb = _read_list(seq / "rgb.txt")
    depth = _read_list(seq / "depth.txt")
    assert len(rgb) == len(depth) == len(_read_list(seq / "groundtruth.txt")) == 5
    assert [r[0] for r in rgb] == [d[0] for d in depth]
    stamps = [float(r[0]) for r in rgb]
    np.testing.assert_allclose(np.diff(stamps), 1 / 15.0, atol=1e-6)
    for (_, f_rgb), (_, f_depth) in zip(rgb, depth, strict=True):
        im = cv2.imread(str(seq / f_rgb), cv2.IMREAD_UNCHANGED)
        d = cv2.imread(str(seq / f_depth), cv2.IMREAD_UNCHANGED)
        assert (
            im.shape == (H, W, 3) and im.dtype == np.uint8 and im.std() > 5
        )  # textured, not blank
        assert d.shape == (H, W) and d.dtype == np.uint16 and d.min() > 0
    assert sorted(p.name for p in (seq / "rgb").iterdir()) == sorted(Path(r[1]).name for r in rgb)
    assert yaml.safe_load((seq / "sequence.yaml").read_text())["depth_scale"] == 1000
    mount = yaml.safe_load((seq / "mounting.yaml").read_text())
    assert mount["height"] == HEIGHT and mount["pitch"] == pytest.approx(np.radians(PITCH))
    cam = load_camera_info(seq / "camera_info.yaml")
    ref = PinholeCamera.from_fov(W, H, 65.0)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (
        ref.fx,
        ref.fy,
        ref.cx,
        ref.cy,
        W,
        H,
    )
    assert not cam.has_distortion
    grid = np.load(seq / "ground_truth" / "grid.npz")
    assert (
        grid["codes"].dtype == np.uint8
        and float(grid["resolution"]) == 0.05
        and grid["origin_xy"].shape == (2,)
    )
    hz = json.loads((seq / "ground_truth" / "hazards.json").read_text())
    assert set(hz) == {"drop_edges", "overhangs", "band"} and hz["drop_edges"] and hz["overhangs"]
    scene = json.loads((seq / "ground_truth" / "scene.json").read_text())
    assert scene["kind"] == "demo" and scene["seed"] == 0
    assert json.loads((seq / "ground_truth" / "depth_residual.json").read_text())["ok"] is True


def test_poses_keep_camera_height(seq: Path) -> None:
    for T in _poses(seq).values():
        assert T[2, 3] == pytest.approx(HEIGHT, abs=1e-9)
        assert np.degrees(np.arcsin(-T[2, 2])) == pytest.approx(
            PITCH, abs=1e-6
        )  # optical axis down


def _backproject_files(seq: Path, camera: PinholeCamera) -> list[tuple[np.ndarray, np.ndarray]]:
    """World points (H, W, 3) and mask codes (H, W) per frame, from the written files only."""
    poses = _poses(seq)
    out = []
    for stamp, f in _read_list(seq / "depth.txt"):
        d = cv2.imread(str(seq / f), cv2.IMREAD_UNCHANGED).astype(np.float64) / 1000.0
        m = cv2.imread(str(seq / "masks" / f"{stamp}.png"), cv2.IMREAD_UNCHANGED)
        vv, uu = np.mgrid[0:H, 0:W]
        uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(np.int64)
        out.append((backproject(camera, d, poses[stamp], uv).reshape(H, W, 3), m))
    return out


def test_depth_lands_on_floor_and_ceiling(seq: Path) -> None:
    camera = load_camera_info(seq / "camera_info.yaml")
    scene = make_scene("demo", 0)
    n_floor = 0
    for P, m in _backproject_files(seq, camera):
        floor = P[m == FREE]
        n_floor += len(floor)
        assert np.abs(floor[:, 2]).max() < 0.01  # z = 0 within 1 cm
        other = P[m == OUTSIDE]  # the ceiling, or a shelf board above the band
        high = [b for b in scene.boxes if b.role == "shelf" and b.lo[2] >= 1.6]
        near_ceiling = np.abs(other[:, 2] - scene.ceiling_z) < 0.01
        in_high = np.zeros(len(other), dtype=bool)
        for b in high:
            in_high |= np.all(
                (other >= np.array(b.lo) - 0.01) & (other <= np.array(b.hi) + 0.01), axis=1
            )
        assert np.all(near_ceiling | in_high) and near_ceiling.sum() > 100
        over = P[m == OVERHANG]  # table top / shelf pixels lie inside the overhang boxes
        lo = np.min([o.lo for o in scene.overhangs], axis=0) - 0.01
        hi = np.max([o.hi for o in scene.overhangs], axis=0) + 0.01
        assert np.all((over >= lo) & (over <= hi))
    assert n_floor > 1000


def test_wrong_intrinsics_would_be_caught(seq: Path) -> None:
    """The floor test above can fail: a 3 % focal-length error moves floor points off z = 0."""
    good = load_camera_info(seq / "camera_info.yaml")
    bad = PinholeCamera(
        fx=good.fx * 1.03, fy=good.fy * 1.03, cx=good.cx, cy=good.cy, width=W, height=H
    )
    P, m = _backproject_files(seq, bad)[0]
    assert np.abs(P[m == FREE][:, 2]).max() > 0.01


def test_depth_is_along_optical_axis(texture_dir: Path) -> None:
    """Rendered depth equals the analytic floor depth (optical z, not ray length) pixel by pixel."""
    scene = make_scene("open", 0)
    camera = PinholeCamera.from_fov(W, H, 65.0)
    world_T_cam = np.array(
        [[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]
    )
    with SceneRenderer(scene, camera, texture_dir) as r:
        _, depth, geom = r.render(world_T_cam)
    vv, uu = np.mgrid[H // 2 + 20 : H, 0:W]
    uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(np.float64)
    P_world, valid = ground_points(camera, world_T_cam, uv)
    z_cam = (P_world @ invert(world_T_cam)[:3, :3].T + invert(world_T_cam)[:3, 3])[:, 2]
    rendered = depth[vv.ravel(), uu.ravel()]
    on_floor = valid & (
        np.array([scene.boxes[r.geom_boxes[g]].role for g in geom[vv.ravel(), uu.ravel()]])
        == "floor"
    )
    assert on_floor.sum() > 0.9 * len(uv)
    np.testing.assert_allclose(rendered[on_floor], z_cam[on_floor], atol=2e-3)
    ray_len = np.linalg.norm(camera.rays(uv) * z_cam[:, None], axis=1)
    corner = on_floor & (np.abs(uv[:, 0] - camera.cx) > 0.4 * W)
    assert np.all(
        np.abs(rendered[corner] - ray_len[corner]) > 0.02
    )  # and clearly not the ray length


def test_residual_check_flags_a_wrong_pose(texture_dir: Path) -> None:
    scene = make_scene("table", 0)
    camera = PinholeCamera.from_fov(W, H, 65.0)
    world_T_cam = np.array(
        [[0.0, 0.0, 1.0, 1.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]
    )
    with SceneRenderer(scene, camera, texture_dir) as r:
        _, depth, geom = r.render(world_T_cam)
        good, bad = (
            ResidualAccumulator(scene, r.geom_boxes),
            ResidualAccumulator(scene, r.geom_boxes),
        )
    good.add(camera, depth, geom, world_T_cam)
    shifted = world_T_cam.copy()
    shifted[2, 3] += 0.05
    bad.add(camera, depth, geom, shifted)
    assert good.summary()["ok"] and good.summary()["residual"]["p95"] < 0.002
    assert not bad.summary()["ok"]


def test_masks_show_the_drop(texture_dir: Path, tmp_path: Path) -> None:
    """Pitched down near the stairs, the masks show drop-off pixels; they lie below the floor."""
    scene = make_scene("stairs", 0)
    seq = render_sequence(
        scene,
        tmp_path / "s",
        n_frames=200,
        width=W,
        height=H,
        pitch_deg=15.0,
        texture_dir=texture_dir,
    )
    last = _read_list(seq / "masks.txt")[-1]
    m = cv2.imread(str(seq / last[1]), cv2.IMREAD_UNCHANGED)
    assert np.sum(m == DROPOFF) > 100
    camera = load_camera_info(seq / "camera_info.yaml")
    P, m2 = _backproject_files(seq, camera)[-1]
    assert np.all(P[m2 == DROPOFF][:, 2] < -0.04)


def test_rerender_leaves_no_stale_frames(tmp_path: Path, texture_dir: Path) -> None:
    scene = make_scene("open", 2)
    out = tmp_path / "o"
    render_sequence(scene, out, n_frames=4, width=64, height=48, texture_dir=texture_dir)
    render_sequence(
        scene, out, n_frames=2, width=64, height=48, texture_dir=texture_dir, masks=False
    )
    assert len(list((out / "rgb").iterdir())) == len(list((out / "depth").iterdir())) == 2
    assert not list((out / "masks").iterdir())
