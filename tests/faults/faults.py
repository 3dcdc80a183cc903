"""The injected faults: each breaks a copy of the fault scene in one way.

``MID`` is the frame (of the 40) hit by single-frame faults; multi-frame faults hit ``SPAN``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from tests.faults.scene import frame_paths, rows, write_rows

MID = 20
SPAN = range(15, 26)


def _img(p: Path) -> np.ndarray:
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    assert img is not None
    return img


def _edit_frames(seq: Path, frames: range | list[int], edit: Callable[[np.ndarray, int], np.ndarray]) -> None:
    paths = frame_paths(seq)
    for k in frames:
        assert cv2.imwrite(str(paths[k]), edit(_img(paths[k]), k))


def truncated(seq: Path) -> None:
    p = frame_paths(seq)[MID]
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def zero_byte(seq: Path) -> None:
    frame_paths(seq)[MID].write_bytes(b"")


def resized(seq: Path) -> None:
    _edit_frames(seq, [MID], lambda im, _k: cv2.resize(im, (im.shape[1] // 2, im.shape[0] // 2)))


def grey(seq: Path) -> None:
    _edit_frames(seq, [MID], lambda im, _k: cv2.cvtColor(im, cv2.COLOR_BGR2GRAY))


def sixteen_bit(seq: Path) -> None:
    _edit_frames(seq, [MID], lambda im, _k: im.astype(np.uint16) * 257)


def black(seq: Path) -> None:
    _edit_frames(seq, [MID], lambda im, _k: np.zeros_like(im))


def white(seq: Path) -> None:
    _edit_frames(seq, [MID], lambda im, _k: np.full_like(im, 255))


def dark(seq: Path) -> None:
    _edit_frames(seq, SPAN, lambda im, _k: (im * 0.12).astype(np.uint8))


def blurred(seq: Path) -> None:
    _edit_frames(seq, SPAN, lambda im, _k: cv2.GaussianBlur(im, (0, 0), 3.0))


def noisy(seq: Path) -> None:
    rng = np.random.default_rng(14)
    _edit_frames(seq, SPAN, lambda im, _k: np.clip(im + rng.normal(0, 25, im.shape), 0, 255).astype(np.uint8))


def exposure_jumps(seq: Path) -> None:
    gains = [0.45, 1.0, 1.8]
    _edit_frames(seq, range(0, 40), lambda im, k: np.clip(im * gains[(k // 4) % 3], 0, 255).astype(np.uint8))


def featureless_wall(seq: Path) -> None:
    def wall(im: np.ndarray, _k: int) -> np.ndarray:
        ramp = np.linspace(150, 170, im.shape[0], dtype=np.float32)[:, None, None]
        return np.broadcast_to(ramp, im.shape).astype(np.uint8).copy()

    _edit_frames(seq, SPAN, wall)


def _set_stamp(seq: Path, k: int, stamp: str) -> None:
    data = rows(seq / "rgb.txt")
    data[k][0] = stamp
    write_rows(seq / "rgb.txt", data)


def duplicated_stamp(seq: Path) -> None:
    _set_stamp(seq, MID, rows(seq / "rgb.txt")[MID - 1][0])


def backward_stamp(seq: Path) -> None:
    _set_stamp(seq, MID, rows(seq / "rgb.txt")[MID - 15][0])  # 1 s back


def nan_stamp(seq: Path) -> None:
    _set_stamp(seq, MID, "nan")


def gapped_stamps(seq: Path) -> None:
    data = rows(seq / "rgb.txt")
    write_rows(seq / "rgb.txt", data[:12] + data[30:])  # 1.2 s without frames


def dropped_frames(seq: Path) -> None:
    data = rows(seq / "rgb.txt")
    write_rows(seq / "rgb.txt", [r for k, r in enumerate(data) if k % 4 != 3])


def _edit_pose(seq: Path, k: int, edit: Callable[[list[str]], list[str]]) -> None:
    stamp = rows(seq / "rgb.txt")[k][0]
    data = rows(seq / "groundtruth.txt")
    i = next(i for i, r in enumerate(data) if r[0] == stamp)
    data[i] = edit(data[i])
    write_rows(seq / "groundtruth.txt", data)


def nan_quaternion(seq: Path) -> None:
    _edit_pose(seq, MID, lambda r: [*r[:4], "nan", *r[5:]])


def zero_quaternion(seq: Path) -> None:
    _edit_pose(seq, MID, lambda r: [*r[:4], "0", "0", "0", "0"])


def non_unit_quaternion(seq: Path) -> None:
    _edit_pose(seq, MID, lambda r: r[:4] + [str(2 * float(v)) for v in r[4:]])


def pose_jump(seq: Path) -> None:
    """SLAM relocalises: every pose from frame MID on is 5 m off."""
    stamp = float(rows(seq / "rgb.txt")[MID][0])
    data = rows(seq / "groundtruth.txt")
    write_rows(
        seq / "groundtruth.txt",
        [[r[0], str(float(r[1]) + 5.0), *r[2:]] if float(r[0]) >= stamp - 1e-6 else r for r in data],
    )


def pose_spike(seq: Path) -> None:
    """One pose 5 m off (a corrupt row)."""
    _edit_pose(seq, MID, lambda r: [r[0], str(float(r[1]) + 5.0), *r[2:]])


def standing_robot(seq: Path) -> None:
    """The chair stops: 60 more frames of frame MID's image at its pose (stamps go on)."""
    data = rows(seq / "rgb.txt")[: MID + 1]
    gt = rows(seq / "groundtruth.txt")
    stamp = data[MID][0]
    pose = next(r for r in gt if r[0] == stamp)
    t0 = float(stamp)
    extra = [[f"{t0 + (k + 1) / 15.0:.6f}", data[MID][1]] for k in range(60)]
    write_rows(seq / "rgb.txt", data + extra)
    keep = [r for r in gt if float(r[0]) <= t0 + 1e-9]
    write_rows(seq / "groundtruth.txt", keep + [[e[0], *pose[1:]] for e in extra])


def bad_camera_info(seq: Path) -> None:
    info = yaml.safe_load((seq / "camera_info.yaml").read_text())
    info["camera_matrix"]["data"][2] = float("nan")
    (seq / "camera_info.yaml").write_text(yaml.safe_dump(info))


def camera_info_wrong_size(seq: Path) -> None:
    info = yaml.safe_load((seq / "camera_info.yaml").read_text())
    info["image_width"], info["image_height"] = 640, 480
    info["camera_matrix"]["data"][2], info["camera_matrix"]["data"][5] = 319.5, 239.5
    (seq / "camera_info.yaml").write_text(yaml.safe_dump(info))


def bad_mounting_pitch(seq: Path) -> None:
    (seq / "mounting.yaml").write_text(yaml.safe_dump({"height": 1.0, "pitch": float(np.pi / 2)}))


def bad_mounting_roll(seq: Path) -> None:
    (seq / "mounting.yaml").write_text(yaml.safe_dump({"height": 1.0, "roll": float(np.pi)}))


@dataclass(frozen=True)
class Fault:
    """One fault: how to inject it, what the summary must say, and whether it is in the fast run."""

    name: str
    inject: Callable[[Path], None]
    names: str  # a phrase the run's summary line must contain
    fast: bool = False


#: Faults after which the run must complete, with the clean run's hazards never freed.
COMPLETING = [
    Fault("truncated frame", truncated, "1 undecodable", fast=True),
    Fault("zero-byte frame", zero_byte, "1 undecodable"),
    Fault("resized frame", resized, "1 wrong size", fast=True),
    Fault("grey frame", grey, "1 grey"),
    Fault("16-bit frame", sixteen_bit, "1 wrong bit depth", fast=True),
    Fault("black frame", black, "DEGRADED", fast=True),
    Fault("white frame", white, "DEGRADED"),
    Fault("dark frames", dark, "DEGRADED"),
    Fault("blurred frames", blurred, "DEGRADED"),
    Fault("noisy frames", noisy, "DEGRADED"),
    Fault("exposure jumps", exposure_jumps, "DEGRADED"),
    Fault("featureless wall", featureless_wall, "DEGRADED"),
    Fault("duplicated stamp", duplicated_stamp, "1 duplicated stamp", fast=True),
    Fault("backward stamp", backward_stamp, "1 backward stamp"),
    Fault("NaN stamp", nan_stamp, "1 non-finite stamp"),
    Fault("gapped stamps", gapped_stamps, "1 time-stamp gap(s)"),
    Fault("dropped frames", dropped_frames, "DEGRADED"),
    Fault("NaN quaternion", nan_quaternion, "1 pose row(s) refused", fast=True),
    Fault("zero quaternion", zero_quaternion, "1 pose row(s) refused"),
    Fault("non-unit quaternion", non_unit_quaternion, "1 pose row(s) refused"),
    Fault("pose jump", pose_jump, "pose jumps rejected: external 1", fast=True),
    Fault("pose spike", pose_spike, "pose jumps rejected: external 2"),
]

#: Faults the run must refuse up front with a one-line error naming the file and field.
REFUSED = [
    Fault(
        "camera_info cx NaN",
        bad_camera_info,
        r"camera_info\.yaml: camera_info\.cx: expected a finite number, got nan",
        fast=True,
    ),
    Fault(
        "camera_info of another size",
        camera_info_wrong_size,
        r"camera_info\.yaml: camera_info\.image_width/image_height: calibration is 640x480",
    ),
    Fault(
        "mounting pitch 90 deg",
        bad_mounting_pitch,
        r"mounting\.yaml: mounting\.pitch: 1\.5708 rad \(90\.0 deg\) is outside",
    ),
    Fault(
        "mounting roll pi", bad_mounting_roll, r"mounting\.yaml: mounting\.roll: 3\.1416 rad \(180\.0 deg\) is outside"
    ),
]
