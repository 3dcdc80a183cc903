"""`monohazard run` end to end on an analytic scene with exact geometry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from monohazard.cli import main
from tests.synthetic import DROP_X, TABLE

LETHAL_L = float(np.log(0.8 / 0.2))


def _cells(f: np.lib.npyio.NpzFile, key: str) -> tuple[np.ndarray, np.ndarray]:
    res = float(f["resolution"])
    ox, oy = f["origin_xy"]
    r, c = np.nonzero(f[key] >= LETHAL_L)
    return ox + (c + 0.5) * res, oy + (r + 0.5) * res


@pytest.fixture(scope="module")
def run_dir(synthetic_sequence: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    cfg = out / "c.yaml"
    cfg.write_text("version: 1\noutput: {frame_every: 4}\ncues:\n  - cue: depth_oracle\n    params: {stride: 2}\n")
    assert main(["run", str(synthetic_sequence), "--out", str(out / "o"), "--config", str(cfg), "--quiet"]) == 0
    return out / "o"


def test_maps_have_grid_metadata(run_dir: Path) -> None:
    f = np.load(run_dir / "final.npz")
    assert str(f["frame_id"]) == "odom"
    assert float(f["resolution"]) == pytest.approx(0.05)
    assert f["dropoff_logodds"].shape == (240, 240)  # 12 m window at 5 cm
    meta = yaml.safe_load((run_dir / "maps" / "costmap.yaml").read_text())
    assert meta["mode"] == "raw" and meta["resolution"] == pytest.approx(0.05)
    assert meta["origin"][:2] == pytest.approx(list(f["origin_xy"]))
    # the robot drove 0.55 m along +x: the window is centred on its last cell
    assert f["origin_xy"][0] == pytest.approx(0.55 - 6.0, abs=0.05)
    assert len(list((run_dir / "frames").glob("*.npz"))) == 3
    run = json.loads((run_dir / "run.json").read_text())
    assert run["frames"] == 12 and "cue:depth_oracle" in run["ms_per_frame"]


def test_dropoff_found_beyond_the_edge_only(run_dir: Path) -> None:
    f = np.load(run_dir / "final.npz")
    x, _y = _cells(f, "dropoff_logodds")
    assert len(x) > 100
    assert x.min() >= DROP_X - 0.05  # nothing on the floor before the edge (one cell tolerance)
    # the edge band right behind the edge, where it was in view (|y| < 1.5 m), is lethal
    res = float(f["resolution"])
    ox, oy = f["origin_xy"]
    L = f["dropoff_logodds"]
    obs = f["dropoff_observed"]
    xs = ox + (np.arange(L.shape[1]) + 0.5) * res
    ys = oy + (np.arange(L.shape[0]) + 0.5) * res
    band = (xs[None, :] > DROP_X + 0.05) & (xs[None, :] < DROP_X + 0.3) & (np.abs(ys[:, None]) < 1.5) & obs
    assert band.sum() > 50
    assert (L[band] >= LETHAL_L).mean() > 0.9


def test_overhang_found_on_table_footprint_only(run_dir: Path) -> None:
    f = np.load(run_dir / "final.npz")
    x, y = _cells(f, "overhang_logodds")
    (x0, y0, _), (x1, y1, _) = TABLE
    assert len(x) > 20
    inside = (x >= x0 - 0.1) & (x <= x1 + 0.1) & (y >= y0 - 0.1) & (y <= y1 + 0.1)
    assert inside.all()


def test_unobserved_cells_are_unknown_in_costmap(run_dir: Path) -> None:
    f = np.load(run_dir / "final.npz")
    nav2 = np.load(run_dir / "maps" / "costmap_nav2.npy")
    never = ~f["dropoff_observed"] & ~f["overhang_observed"]
    assert never.any() and np.all(nav2[never] == 255)
    # behind the robot (x < -0.5) nothing was ever in view
    res = float(f["resolution"])
    ox = float(f["origin_xy"][0])
    behind = ox + (np.arange(nav2.shape[1]) + 0.5) * res < -0.5
    assert np.all(nav2[:, behind] == 255)


def test_cli_reports_bad_input_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(tmp_path / "nope"), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope: input does not exist" in err[0]


def _oracle_config(tmp_path: Path) -> str:
    """The analytic scene's images are all the same texture (only the depth changes): with the image cues
    every frame would be refused as a repeat of the first, so the runner tests use the depth oracle."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text("version: 1\ncues:\n  - name: depth_oracle\n    params: {stride: 2}\n")
    return str(cfg)


def test_corrupt_frame_is_skipped_and_named(synthetic_sequence: Path, tmp_path: Path) -> None:
    import shutil

    seq = tmp_path / "seq"
    shutil.copytree(synthetic_sequence, seq)
    victim = sorted((seq / "rgb").iterdir())[5]
    victim.write_bytes(b"not a png")
    assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--config", _oracle_config(tmp_path), "--quiet"]) == 0
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["skipped_frames"] == [5] and run["frames"] == 11


def test_frame_of_another_size_is_skipped_and_named(synthetic_sequence: Path, tmp_path: Path) -> None:
    import shutil

    import cv2

    seq = tmp_path / "seq"
    shutil.copytree(synthetic_sequence, seq)
    victim = sorted((seq / "rgb").iterdir())[7]
    cv2.imwrite(str(victim), np.zeros((10, 10, 3), np.uint8))
    assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--config", _oracle_config(tmp_path), "--quiet"]) == 0
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["frames"] == 11 and run["skipped_frames"] == [7]
    assert "image is 10x10, camera calibration says 160x120" in run["skipped"][0]["reason"]
    assert run["ended"] == "completed" and "1 wrong size" in run["faults"][0]


def test_error_mid_run_keeps_what_was_computed(synthetic_sequence: Path, tmp_path: Path) -> None:
    from monohazard.config import load_config
    from monohazard.fusion.runner import run_sequence

    def explode(_pipe: object, res: object) -> None:
        if getattr(res, "index", 0) == 7:
            raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        run_sequence(synthetic_sequence, load_config(_oracle_config(tmp_path)), tmp_path / "o", on_frame=explode)
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["frames"] == 8 and run["ended"] == "error: RuntimeError: disk on fire"
    assert run["error"] == "RuntimeError: disk on fire"
    assert (tmp_path / "o" / "maps" / "dropoff.yaml").exists()
    assert len(np.loadtxt(tmp_path / "o" / "trajectory.txt")) == 8
