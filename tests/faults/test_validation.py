"""Validation at the input boundary: one-line errors naming the file and the field."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from monohazard.cli import main
from monohazard.config import parse_config
from monohazard.errors import ConfigError, OutputError
from monohazard.fusion.runner import prepare_output
from monohazard.geometry.camera import Mounting, PinholeCamera, camera_info_dict
from monohazard.io.sequence import Sequence
from monohazard.io.trajectory import load_tum_trajectory
from monohazard.io.validate import (
    FrameRejectedError,
    StampGate,
    check_camera,
    check_camera_matches_image,
    check_frame_image,
    check_mounting,
)

CAM = PinholeCamera(100.0, 100.0, 79.5, 59.5, 160, 120)


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        (
            {"cues": [{"name": "plane_sweep", "weight": {"dropoff": ".inf"}}]},
            r"cues\[0\]\.weight\.dropoff: expected a finite",
        ),
        ({"grid": {"prior": ".nan"}}, r"grid\.prior: expected a finite number, got nan"),
        (
            {"odometry": {"sources": [{"kind": "external", "sigma_translation": ".inf"}]}},
            r"odometry\.sources\[0\]\.sigma_translation: expected a finite",
        ),
        ({"mounting": {"pitch_deg": 90}}, r"mounting\.pitch_deg: Input should be less than or equal to 60"),
        ({"mounting": {"roll_deg": 180}}, r"mounting\.roll_deg: Input should be less than or equal to 30"),
        ({"cues": [{"name": "plane_sweep", "params": {"rel_cost": ".nan"}}]}, r"cues\[0\]\.params\.rel_cost"),
        ({"odometry": {"max_speed": -1}}, r"odometry\.max_speed"),
    ],
)
def test_config_refuses_non_finite_and_out_of_range(doc: dict[str, object], match: str) -> None:
    text = yaml.safe_dump({"version": 1, **doc}).replace("'.inf'", ".inf").replace("'.nan'", ".nan")
    with pytest.raises(ConfigError, match=r"^bad\.yaml: " + match):
        parse_config(yaml.safe_load(text), "bad.yaml")


@pytest.mark.parametrize(
    ("camera", "match"),
    [
        (
            PinholeCamera(100.0, 100.0, math.nan, 59.5, 160, 120),
            r"cam\.yaml: camera_info\.cx: expected a finite number, got nan",
        ),
        (PinholeCamera(100.0, math.inf, 79.5, 59.5, 160, 120), r"camera_info\.fy: expected a finite number, got inf"),
        (
            PinholeCamera(100.0, 100.0, 400.0, 59.5, 160, 120),
            r"camera_info\.cx: 400.0 is outside the image \(0\.\.159 px\)",
        ),
        (PinholeCamera(100.0, 100.0, 79.5, -3.0, 160, 120), r"camera_info\.cy: -3.0 is outside the image"),
        (PinholeCamera(100.0, 100.0, 79.5, 59.5, 160, 120, (0.1, math.nan)), r"distortion_coefficients"),
    ],
)
def test_camera_info_checks(camera: PinholeCamera, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        check_camera(camera, "cam.yaml")


def test_camera_info_must_match_images() -> None:
    check_camera_matches_image(CAM, (120, 160, 3), "cam.yaml")
    with pytest.raises(
        ConfigError, match=r"cam\.yaml: camera_info\.image_width/image_height: calibration is 160x120, "
    ):
        check_camera_matches_image(CAM, (480, 640), "cam.yaml")


@pytest.mark.parametrize(
    ("mounting", "match"),
    [
        (
            Mounting(height=1.0, pitch=math.pi / 2),
            r"m\.yaml: mounting\.pitch: 1\.5708 rad \(90\.0 deg\) is outside \+-60 deg",
        ),
        (Mounting(height=1.0, roll=math.pi), r"mounting\.roll: 3\.1416 rad \(180\.0 deg\) is outside \+-30 deg"),
        (Mounting(height=1.0, yaw=math.nan), r"mounting\.yaw: expected a finite number, got nan"),
        (Mounting(height=math.inf), r"mounting\.height: expected a finite number, got inf"),
    ],
)
def test_mounting_checks(mounting: Mounting, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        check_mounting(mounting, "m.yaml")
    check_mounting(Mounting(height=1.0, pitch=0.3, roll=0.1), "m.yaml")


def test_stamp_gate_rejects_bad_stamps_and_records_gaps() -> None:
    gate = StampGate(max_gap=0.5)
    gate.check(0, 0.0, "rgb.txt")
    gate.check(1, 0.1, "rgb.txt")
    with pytest.raises(FrameRejectedError, match=r"rgb\.txt: frame 2: time stamp 0\.100000 duplicates the previous"):
        gate.check(2, 0.1, "rgb.txt")
    with pytest.raises(FrameRejectedError, match=r"frame 3: time stamp 0\.050000 is 0\.050 s before the previous"):
        gate.check(3, 0.05, "rgb.txt")
    with pytest.raises(FrameRejectedError, match=r"frame 4: time stamp is nan"):
        gate.check(4, math.nan, "rgb.txt")
    with pytest.raises(FrameRejectedError, match=r"frame 5: time stamp is inf"):
        gate.check(5, math.inf, "rgb.txt")
    gate.check(6, 2.0, "rgb.txt")
    assert gate.gaps == [(6, pytest.approx(1.9))]


def test_frame_image_checks() -> None:
    with pytest.raises(FrameRejectedError, match=r"a\.png: frame 3: expected 8-bit pixels, got uint16 \(16-bit\)"):
        check_frame_image(np.zeros((4, 4, 3), np.uint16), "a.png", 3)
    with pytest.raises(FrameRejectedError, match=r"frame 3: grey image where the sequence is colour"):
        check_frame_image(np.zeros((4, 4), np.uint8), "a.png", 3)
    assert check_frame_image(np.zeros((4, 4), np.uint8), "a.png", 3, colour=False).shape == (4, 4, 3)
    assert check_frame_image(np.zeros((4, 4, 4), np.uint8), "a.png", 3).shape == (4, 4, 3)


def test_sequence_refuses_bad_mounting_and_camera_info(synthetic_sequence: Path, tmp_path: Path) -> None:
    seq = tmp_path / "s"
    shutil.copytree(synthetic_sequence, seq)
    (seq / "mounting.yaml").write_text(yaml.safe_dump({"height": 1.0, "pitch": math.pi / 2}))
    with pytest.raises(ConfigError, match=r"mounting\.yaml: mounting\.pitch: .* outside \+-60 deg"):
        Sequence(seq).mounting()
    info = camera_info_dict(CAM)
    info["camera_matrix"]["data"][2] = float("nan")  # type: ignore[index]
    (seq / "camera_info.yaml").write_text(yaml.safe_dump(info))
    with pytest.raises(ConfigError, match=r"camera_info\.yaml: camera_info\.cx: expected a finite number, got nan"):
        Sequence(seq).camera()
    assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--quiet"]) == 1


def test_trajectory_rows_with_bad_quaternions_are_refused_one_by_one(tmp_path: Path) -> None:
    p = tmp_path / "gt.txt"
    p.write_text("0.0 0 0 0 0 0 0 1\n0.1 0 0 0 nan 0 0 1\n0.2 0 0 0 0 0 0 0\n0.3 0 0 0 0 0 0 2\n0.4 0 0 0 0 0 0 1\n")
    t = load_tum_trajectory(p)
    assert list(t.stamps) == [0.0, 0.4]
    assert t.rejected == (
        "line 2: NaN or inf in pose",
        "line 3: quaternion norm 0 is not 1",
        "line 4: quaternion norm 2 is not 1",
    )


def test_output_folder_rules(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match=r"file: --out exists and is not a folder"):
        prepare_output(f, overwrite=True)
    old = tmp_path / "old"
    (old / "frames").mkdir(parents=True)
    (old / "run.json").write_text("{}")
    (old / "frames" / "000010.npz").write_bytes(b"")
    (old / "notes.txt").write_text("mine")
    with pytest.raises(
        OutputError, match=r"old: holds the outputs of an earlier run \(run\.json, frames\); use a fresh"
    ):
        prepare_output(old, overwrite=False)
    prepare_output(old, overwrite=True)
    assert sorted(p.name for p in old.iterdir()) == ["notes.txt"]  # stale outputs gone, the user's file kept


def test_unwritable_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str], synthetic_sequence: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        probe = ro / "probe"
        try:
            probe.write_text("")
        except OSError:
            pass
        else:  # running as root: permissions do not bind, use a path under a file instead
            probe.unlink()
            ro = tmp_path / "afile"
            ro.write_text("")
            ro = ro / "sub"
        assert main(["run", str(synthetic_sequence), "--out", str(ro / "o"), "--quiet"]) == 1
    finally:
        (tmp_path / "ro").chmod(0o700)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("monohazard: error: ") and "o: cannot create output folder" in err[0]


def test_cli_refuses_negative_max_frames(
    synthetic_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", str(synthetic_sequence), "--out", str(tmp_path / "o"), "--max-frames", "-1"])
    assert exc.value.code == 2
    assert "argument --max-frames: expected a whole number >= 0, got -1" in capsys.readouterr().err


def test_cli_refuses_existing_output_without_overwrite(
    synthetic_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["run", str(synthetic_sequence), "--out", str(out), "--quiet", "--max-frames", "2"]) == 0
    assert main(["run", str(synthetic_sequence), "--out", str(out), "--quiet", "--max-frames", "2"]) == 1
    assert "holds the outputs of an earlier run" in capsys.readouterr().err
    assert main(["run", str(synthetic_sequence), "--out", str(out), "--quiet", "--max-frames", "2", "--overwrite"]) == 0


def test_cli_does_not_hide_broken_subcommands(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "monohazard.sim.cli", None)  # import now raises ImportError
    with pytest.raises(ImportError, match=r"monohazard\.sim\.cli"):
        main(["cues"])


def test_a_run_without_any_usable_frame_is_an_error(
    synthetic_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    seq = tmp_path / "seq"
    shutil.copytree(synthetic_sequence, seq)
    for p in (seq / "rgb").iterdir():
        p.write_bytes(b"")
    assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    assert "no frame could be processed (12 skipped)" in capsys.readouterr().err
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["ended"].startswith("error: ") and len(run["skipped"]) == 12
