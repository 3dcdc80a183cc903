"""EuRoC MAV dataset folders (``mav0/cam0/data.csv``, ``sensor.yaml``, ground truth).

- frames: ``mav0/<camera>/data.csv`` (``#timestamp [ns],filename``), images in ``data/``;
- intrinsics: ``sensor.yaml`` (``intrinsics: [fu, fv, cu, cv]``, ``resolution: [w, h]``,
  ``distortion_model: radial-tangential`` = plumb_bob, or ``equidistant``);
- poses: ``mav0/state_groundtruth_estimate0/data.csv`` (body = IMU in world, ns, p, q w x y z)
  composed with the camera's ``T_BS`` to ``world_T_cam``.

EuRoC is a hand-held / MAV set: there is no floor-referenced base frame, so no mounting is
read (give it in the config).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from monohazard.errors import ConfigError, GeometryError, InputError
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import from_tum
from monohazard.io.readers.base import read_colour_frame
from monohazard.io.trajectory import Trajectory
from monohazard.io.validate import check_stamp_list

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EurocEntry:
    index: int
    stamp: float
    rgb: Path


def euroc_camera_dir(root: Path) -> Path | None:
    """The ``cam0`` folder of a EuRoC root (``root/mav0/cam0`` or ``root/cam0``)."""
    for cand in (root / "mav0" / "cam0", root / "cam0"):
        if (cand / "data.csv").exists():
            return cand
    return None


class EurocSource:
    def __init__(self, path: str | Path) -> None:
        self.root = Path(path)
        cam_dir = euroc_camera_dir(self.root)
        if cam_dir is None:
            raise InputError(self.root, "not a EuRoC folder: no mav0/cam0/data.csv")
        self.cam_dir = cam_dir
        csv = cam_dir / "data.csv"
        rows: list[tuple[int, str]] = []
        for n, line in enumerate(csv.read_text().splitlines(), start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = [x.strip() for x in s.split(",")]
            try:
                rows.append((int(parts[0]), parts[1]))
            except (ValueError, IndexError) as exc:
                raise InputError(csv, f"line {n}: expected 'timestamp_ns,filename', got {s!r}") from exc
        present = [(t, name) for t, name in rows if (cam_dir / "data" / name).exists()]
        self.missing = len(rows) - len(present)
        self.entries = [EurocEntry(i, t * 1e-9, cam_dir / "data" / name) for i, (t, name) in enumerate(present)]
        if not self.entries:
            raise InputError(csv, "no frames listed (or none of the listed images exist)")
        for problem in check_stamp_list([e.stamp for e in self.entries], csv):
            log.warning("%s: %s (those frames will be skipped)", csv, problem)
        self._sensor = self._read_sensor()
        self.groundtruth = self._read_groundtruth()

    def __len__(self) -> int:
        return len(self.entries)

    def _read_sensor(self) -> dict[str, object]:
        p = self.cam_dir / "sensor.yaml"
        if not p.exists():
            return {}
        try:
            # EuRoC's sensor.yaml starts with a %YAML:1.0 directive PyYAML does not accept
            text = "\n".join(line for line in p.read_text().splitlines() if not line.startswith("%YAML"))
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(p, f"not valid YAML: {exc}") from exc
        if not isinstance(doc, dict):
            raise ConfigError(p, "expected a mapping")
        return doc

    def _T_BS(self) -> np.ndarray:
        T = self._sensor.get("T_BS")
        if isinstance(T, dict) and "data" in T:
            return np.asarray(T["data"], dtype=np.float64).reshape(4, 4)
        return np.eye(4)

    def camera(self) -> PinholeCamera | None:
        if not self._sensor:
            return None
        p = self.cam_dir / "sensor.yaml"
        try:
            fu, fv, cu, cv = (float(x) for x in self._sensor["intrinsics"])  # type: ignore[attr-defined]
            w, h = (int(x) for x in self._sensor["resolution"])  # type: ignore[attr-defined]
            model_name = str(self._sensor.get("distortion_model", "radial-tangential"))
            D = tuple(float(x) for x in self._sensor.get("distortion_coefficients", []))  # type: ignore[attr-defined]
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(p, f"expected intrinsics [fu, fv, cu, cv] and resolution [w, h] ({exc})") from exc
        models = {"radial-tangential": "plumb_bob", "equidistant": "equidistant", "plumb_bob": "plumb_bob"}
        if model_name not in models:
            raise ConfigError(p, f"distortion_model: {model_name!r} is not supported; expected {sorted(models)}")
        try:
            return PinholeCamera(fu, fv, cu, cv, w, h, D if any(D) else (), models[model_name])
        except GeometryError as exc:
            raise ConfigError(p, str(exc)) from exc

    def _read_groundtruth(self) -> Trajectory | None:
        p = self.root / "mav0" / "state_groundtruth_estimate0" / "data.csv"
        if not p.exists():
            return None
        data = np.loadtxt(p, delimiter=",", comments="#", ndmin=2)
        if data.shape[1] < 8:
            raise InputError(p, f"expected at least 8 columns (t, p xyz, q wxyz), got {data.shape[1]}")
        T_BS = self._T_BS()
        stamps = data[:, 0] * 1e-9
        poses = np.stack([from_tum(r[1], r[2], r[3], r[5], r[6], r[7], r[4]) @ T_BS for r in data])
        keep = np.concatenate([[True], np.diff(stamps) > 0])
        return Trajectory(stamps[keep], poses[keep])

    def mounting(self) -> Mounting | None:
        return None

    def read(self, entry: EurocEntry, with_depth: bool = False) -> Frame:
        return read_colour_frame(entry.rgb, entry.index, entry.stamp, self.groundtruth)

    def describe(self) -> list[str]:
        e = self.entries
        return [
            "format: EuRoC MAV folder",
            f"frames: {len(e)} ({self.cam_dir / 'data.csv'}), {e[0].stamp:.3f} .. {e[-1].stamp:.3f} s",
            f"camera: {self.cam_dir / 'sensor.yaml'}" if self._sensor else "camera: no sensor.yaml",
            f"external poses: {'state_groundtruth_estimate0' if self.groundtruth is not None else 'none'}",
        ]
