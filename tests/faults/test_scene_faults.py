"""Faults that need more than one run: a standing robot, image size, signals, kill -9."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from monohazard.io.maps import read_occupancy_map
from tests.faults.faults import standing_robot
from tests.faults.scene import RunResult, compare, copy_sequence, frame_paths, rows, run, write_rows

ROOT = Path(__file__).resolve().parents[2]


def _scale(seq: Path, factor: float) -> None:
    info = yaml.safe_load((seq / "camera_info.yaml").read_text())
    w, h = round(info["image_width"] * factor), round(info["image_height"] * factor)
    for p in frame_paths(seq):
        cv2.imwrite(str(p), cv2.resize(cv2.imread(str(p)), (w, h), interpolation=cv2.INTER_AREA))
    k = info["camera_matrix"]["data"]
    sx, sy = w / info["image_width"], h / info["image_height"]
    k[0], k[4] = k[0] * sx, k[4] * sy
    k[2], k[5] = (k[2] + 0.5) * sx - 0.5, (k[5] + 0.5) * sy - 0.5
    info["image_width"], info["image_height"] = w, h
    info.pop("projection_matrix", None)
    (seq / "camera_info.yaml").write_text(yaml.safe_dump(info))


def _first(seq: Path, n: int) -> None:
    write_rows(seq / "rgb.txt", rows(seq / "rgb.txt")[:n])


def test_standing_robot_identical_frames_add_no_evidence(
    fault_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    short = copy_sequence(fault_scene, tmp_path / "short")
    _first(short, 21)
    standing = copy_sequence(fault_scene, tmp_path / "standing")
    standing_robot(standing)
    a = run(short, tmp_path / "a")
    b = run(standing, tmp_path / "b", capsys=capsys)
    assert b.code == 0 and b.run["frames"] == 21
    assert "60 repeated image" in b.stdout
    assert b.run["lethal_cells"]["dropoff"] <= a.run["lethal_cells"]["dropoff"] * 1.01 + 5


@pytest.mark.slow
def test_standing_robot_with_sensor_noise_does_not_grow_the_hazard(
    fault_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """60 noisy frames at one pose are not independent evidence: the repeated-viewpoint guard adds none."""
    short = copy_sequence(fault_scene, tmp_path / "short")
    _first(short, 21)
    standing = copy_sequence(fault_scene, tmp_path / "standing")
    standing_robot(standing)
    rng = np.random.default_rng(3)
    src = frame_paths(standing)[20]
    img = cv2.imread(str(src)).astype(np.float32)
    data = rows(standing / "rgb.txt")
    for k, row in enumerate(data[21:]):
        name = f"rgb/standing_{k:03d}.png"
        cv2.imwrite(str(standing / name), np.clip(img + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8))
        row[1] = name
    write_rows(standing / "rgb.txt", data)
    a = run(short, tmp_path / "a")
    b = run(standing, tmp_path / "b", capsys=capsys)
    assert b.run["frames"] == 81
    assert b.run["repeated_viewpoint_frames"] == 60
    assert "60 frame(s) at a repeated viewpoint" in b.stdout
    assert b.run["lethal_cells"]["dropoff"] <= a.run["lethal_cells"]["dropoff"] * 1.01 + 5


def test_tiny_images_are_refused(fault_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = copy_sequence(fault_scene, tmp_path / "seq")
    _scale(seq, 0.2)  # 32x24
    assert run(seq, tmp_path / "out").code == 1
    err = capsys.readouterr().err
    assert "camera_info.image_width/image_height: 32x24 is below the 64x48 minimum" in err


@pytest.mark.slow
def test_huge_images_run_and_keep_the_hazard(fault_scene: Path, clean_run: RunResult, tmp_path: Path) -> None:
    seq = copy_sequence(fault_scene, tmp_path / "seq")
    _first(seq, 24)
    _scale(seq, 8.0)  # 1280x960
    short = copy_sequence(fault_scene, tmp_path / "short")
    _first(short, 24)
    ref = run(short, tmp_path / "ref")
    res = run(seq, tmp_path / "out")
    assert res.code == 0 and res.run["frames"] == 24 and res.run["camera"]["width"] == 1280
    cmp = compare(ref.out, res.out)
    assert cmp.free_interior == 0, str(cmp)


# --------------------------------------------------------------------------- signals and kills


def _start(seq: Path, out: Path, config: Path | None = None) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "monohazard", "run", str(seq), "--out", str(out), "--quiet"]
    if config is not None:
        cmd += ["--config", str(config)]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_frames(out: Path, n: int, proc: subprocess.Popen[bytes], timeout: float = 120.0) -> None:
    log = out / "frames.jsonl.partial"
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"run ended early: {proc.communicate()}")
        if log.exists() and log.read_text().count("\n") >= n:
            return
        time.sleep(0.02)
    raise AssertionError("run did not reach the frame")


def _assert_outputs_complete(out: Path) -> dict[str, object]:
    run_doc: dict[str, object] = json.loads((out / "run.json").read_text())
    with np.load(out / "final.npz") as f:
        assert f["dropoff_logodds"].shape == f["dropoff_observed"].shape
    for name in ("dropoff", "overhang", "costmap"):
        occ, _res, _origin = read_occupancy_map(out / "maps" / f"{name}.yaml")
        assert occ.size > 0
    assert np.load(out / "maps" / "costmap_nav2.npy").dtype == np.uint8
    traj = np.loadtxt(out / "trajectory.txt")
    assert traj.ndim == 2 and traj.shape[1] == 8
    return run_doc


@pytest.mark.parametrize(("sig", "code", "name"), [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "SIGINT")])
def test_signal_finishes_the_frame_and_writes_everything(
    fault_scene: Path, tmp_path: Path, sig: signal.Signals, code: int, name: str
) -> None:
    out = tmp_path / "out"
    proc = _start(fault_scene, out)
    _wait_for_frames(out, 5, proc)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr.decode()
    doc = _assert_outputs_complete(out)
    assert doc["ended"] == f"interrupted by {name}" and doc["exit_signal"] == int(sig)
    assert 5 <= int(doc["frames"]) < 40  # type: ignore[call-overload]
    assert f"run interrupted by {name}" in stdout.decode()
    assert len(np.loadtxt(out / "trajectory.txt")) == doc["frames"]
    assert (out / "frames.jsonl").read_text().count("\n") >= int(doc["frames"])  # type: ignore[call-overload]


def test_kill_9_while_writing_leaves_complete_outputs(fault_scene: Path, tmp_path: Path) -> None:
    """Checkpoints every frame; SIGKILL the moment a temporary output file exists (mid-write)."""
    cfg = tmp_path / "c.yaml"
    doc = yaml.safe_load((ROOT / "configs" / "default.yaml").read_text())
    doc.setdefault("output", {})["checkpoint_every"] = 1
    cfg.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    proc = _start(fault_scene, out, cfg)
    _wait_for_frames(out, 4, proc)
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < 60:
        if any(out.glob(".*.tmp-*")) or any((out / "maps").glob(".*.tmp-*")):
            os.kill(proc.pid, signal.SIGKILL)
            break
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, "the run ended before a write could be interrupted"
    doc = _assert_outputs_complete(out)
    assert doc["ended"] == "running"  # run.json tells that the run never finished
    assert int(doc["frames"]) >= 3  # type: ignore[call-overload]
