"""Pinhole camera, its mounting on the robot, and floor-plane geometry.

Frames
------
- ``base``: robot base on the floor, REP 103: x forward, y left, z up; z = 0 is the floor.
- ``cam``: OpenCV optical frame of the camera: x right, y down, z along the optical axis.

``base_T_cam`` maps camera coordinates into the base frame (see :mod:`monohazard.geometry.transforms`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from monohazard.errors import ConfigError, GeometryError
from monohazard.geometry.checks import check_points, check_transform
from monohazard.geometry.transforms import invert, make_transform, rot_x, rot_y, rot_z

FloatArray = NDArray[np.float64]

# ROS ``sensor_msgs/CameraInfo.distortion_model`` values this package undistorts (via OpenCV).
# plumb_bob / rational_polynomial: cv2.initUndistortRectifyMap with (k1, k2, p1, p2[, k3[, k4, k5, k6]]);
# equidistant: cv2.fisheye with (k1, k2, k3, k4).
DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")

# Rotation taking optical-frame axes into REP 103 base axes for a level, forward camera:
# cam z (optical axis) -> base x, cam x (right) -> base -y, cam y (down) -> base -z.
BASE_R_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class PinholeCamera:
    """Pinhole intrinsics in pixels; image size in pixels; optional OpenCV distortion.

    ``dist`` holds the coefficients of ``distortion_model`` (one of :data:`DISTORTION_MODELS`,
    ROS names): plumb_bob (k1, k2, p1, p2[, k3]), rational_polynomial (8 coefficients),
    equidistant (k1, k2, k3, k4). Geometry in this package works on undistorted pixels: the
    input layer undistorts each frame once (:class:`Undistorter`) and hands the pipeline
    :meth:`pinhole`, the same camera without distortion.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: tuple[float, ...] = field(default=())
    distortion_model: str = "plumb_bob"

    def __post_init__(self) -> None:
        if self.distortion_model not in DISTORTION_MODELS:
            raise GeometryError(
                f"camera: distortion_model {self.distortion_model!r} is not supported; "
                f"expected one of {', '.join(DISTORTION_MODELS)}"
            )
        if not (self.fx > 0 and self.fy > 0):
            raise GeometryError(f"camera: expected positive focal lengths, got fx={self.fx}, fy={self.fy}")
        if not (self.width > 0 and self.height > 0):
            raise GeometryError(f"camera: expected positive image size, got {self.width}x{self.height}")

    def check_distortion(self) -> None:
        """Raise GeometryError unless ``dist`` has a coefficient count OpenCV takes for the model."""
        if self.distortion_model == "equidistant" and self.dist and len(self.dist) != 4:
            raise GeometryError(f"camera: equidistant distortion needs 4 coefficients, got {len(self.dist)}")
        if self.distortion_model != "equidistant" and self.dist and len(self.dist) not in (4, 5, 8, 12, 14):
            raise GeometryError(
                f"camera: {self.distortion_model} distortion needs 4, 5, 8, 12 or 14 coefficients, got {len(self.dist)}"
            )

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> PinholeCamera:
        """Square-pixel camera with the principal point at the image centre."""
        f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2.0)
        return cls(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=width, height=height)

    @property
    def K(self) -> FloatArray:
        """Calibration matrix (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def vfov(self) -> float:
        """Vertical field of view in radians (for a centred principal point)."""
        return float(2.0 * np.arctan(0.5 * self.height / self.fy))

    @property
    def has_distortion(self) -> bool:
        return any(abs(d) > 0 for d in self.dist)

    def scaled(self, factor: float) -> PinholeCamera:
        """The same camera for an image resized by ``factor`` (pixel-centre convention)."""
        return PinholeCamera(
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
            width=round(self.width * factor),
            height=round(self.height * factor),
            dist=self.dist,
            distortion_model=self.distortion_model,
        )

    def pinhole(self) -> PinholeCamera:
        """The same intrinsics without distortion (what the pipeline sees after undistortion)."""
        return PinholeCamera(self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    def undistort_points(self, uv: ArrayLike) -> FloatArray:
        """Undistorted pixel coordinates (N, 2) of distorted ones (N, 2)."""
        P = check_points(uv, 2, "uv")
        if not self.has_distortion:
            return P
        D = np.asarray(self.dist, dtype=np.float64)
        if self.distortion_model == "equidistant":
            out = cv2.fisheye.undistortPoints(P.reshape(-1, 1, 2), self.K, D, P=self.K)
        else:
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
            if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
                out = cv2.undistortPointsIter(P.reshape(-1, 1, 2), self.K, D, None, self.K, crit)
            else:  # OpenCV 5: the iteration criteria moved into undistortPoints
                out = cv2.undistortPoints(P.reshape(-1, 1, 2), self.K, D, P=self.K, criteria=crit)
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)

    def distort_points(self, uv: ArrayLike) -> FloatArray:
        """Distorted pixel coordinates (N, 2) of undistorted ones (N, 2) (inverse of :meth:`undistort_points`)."""
        P = check_points(uv, 2, "uv")
        if not self.has_distortion:
            return P
        D = np.asarray(self.dist, dtype=np.float64)
        n = np.column_stack([(P[:, 0] - self.cx) / self.fx, (P[:, 1] - self.cy) / self.fy])
        if self.distortion_model == "equidistant":
            out = cv2.fisheye.distortPoints(n.reshape(-1, 1, 2), self.K, D)
        else:
            pts = np.column_stack([n, np.ones(len(n))]).reshape(-1, 1, 3)
            out, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, D)
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)

    def rays(self, uv: ArrayLike) -> FloatArray:
        """Viewing rays (N, 3) in the camera frame, with z = 1, for pixels (N, 2)."""
        P = check_points(uv, 2, "uv")
        return np.column_stack([(P[:, 0] - self.cx) / self.fx, (P[:, 1] - self.cy) / self.fy, np.ones(len(P))])

    def project(self, points_cam: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Pixels (N, 2) of camera-frame points (N, 3) and a mask of points in front (z > 0)."""
        P = check_points(points_cam)
        z = P[:, 2]
        front = z > 1e-9
        zs = np.where(front, z, 1.0)
        uv = np.column_stack([self.fx * P[:, 0] / zs + self.cx, self.fy * P[:, 1] / zs + self.cy])
        return uv, front

    def in_image(self, uv: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Mask of pixels (N, 2) inside the image, at least ``margin`` px from its border."""
        P = np.asarray(uv, dtype=np.float64)
        return (
            (P[:, 0] >= -0.5 + margin)
            & (P[:, 0] <= self.width - 0.5 - margin)
            & (P[:, 1] >= -0.5 + margin)
            & (P[:, 1] <= self.height - 0.5 - margin)
        )


class Undistorter:
    """Undistorts whole frames through maps computed once (``cv2.remap``).

    The output image has the same size and intrinsics as the input (``camera.pinhole()``):
    every cue then works on an ideal pinhole image. Pixels that map outside the source
    image are black (colour) and 0 (depth: unknown).

    Parameters
    ----------
    camera : PinholeCamera
        The calibrated camera, with its distortion.
    """

    def __init__(self, camera: PinholeCamera) -> None:
        self.source_camera = camera
        self.camera = camera.pinhole()
        self.active = camera.has_distortion
        if self.active:
            camera.check_distortion()
        self._map1: NDArray[Any] | None = None
        self._map2: NDArray[Any] | None = None
        if self.active:
            size = (camera.width, camera.height)
            D = np.asarray(camera.dist, dtype=np.float64)
            if camera.distortion_model == "equidistant":
                m1, m2 = cv2.fisheye.initUndistortRectifyMap(camera.K, D, np.eye(3), camera.K, size, cv2.CV_32FC1)
            else:
                m1, m2 = cv2.initUndistortRectifyMap(camera.K, D, np.eye(3), camera.K, size, cv2.CV_32FC1)
            # fixed-point maps: cv2.remap is about twice as fast with them, sub-pixel 1/32 px
            f1, f2 = cv2.convertMaps(np.asarray(m1, np.float32), np.asarray(m2, np.float32), cv2.CV_16SC2)
            self._map1, self._map2 = f1, f2

    def image(self, img: NDArray[Any], nearest: bool = False) -> NDArray[Any]:
        """Undistorted image (H, W[, C]) of the same dtype; ``nearest`` for depth or label images."""
        if not self.active or self._map1 is None or self._map2 is None:
            return img
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        out = cv2.remap(img, self._map1, self._map2, interp, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return np.asarray(out, dtype=img.dtype)


def distortion_from_ros(model: str, D: ArrayLike) -> tuple[str, tuple[float, ...]]:
    """(distortion_model, coefficients) from a CameraInfo / camera_calibration pair.

    An empty model with all-zero (or no) coefficients is no distortion; an empty model with
    coefficients is refused, as is any model outside :data:`DISTORTION_MODELS`.
    """
    coeffs = tuple(float(x) for x in np.asarray(D, dtype=np.float64).ravel())
    m = (model or "").strip()
    if not m or m == "none":
        if any(abs(c) > 0 for c in coeffs):
            raise GeometryError("distortion_model: empty but distortion coefficients are given")
        return "plumb_bob", ()
    if m not in DISTORTION_MODELS:
        raise GeometryError(f"distortion_model: {m!r} is not supported; expected one of {', '.join(DISTORTION_MODELS)}")
    if not any(abs(c) > 0 for c in coeffs):
        coeffs = ()
    PinholeCamera(1.0, 1.0, 0.0, 0.0, 1, 1, coeffs, m).check_distortion()
    return m, coeffs


@dataclass(frozen=True)
class Mounting:
    """Where the camera sits on the robot.

    Attributes
    ----------
    height : float
        Optical centre above the floor, metres.
    pitch : float
        Downward tilt of the optical axis, radians (positive looks at the floor).
    roll : float
        Rotation about the optical axis, radians (positive turns the image clockwise as seen
        by the camera, i.e. about base +x).
    yaw : float
        Heading of the optical axis relative to base x, radians (positive to the left).
    x : float
        Forward offset of the optical centre from the base origin, metres.
    y : float
        Leftward offset, metres.
    """

    height: float
    pitch: float = 0.0
    roll: float = 0.0
    yaw: float = 0.0
    x: float = 0.0
    y: float = 0.0

    def __post_init__(self) -> None:
        if not self.height > 0:
            raise GeometryError(f"mounting.height: expected > 0 m above the floor, got {self.height}")

    @property
    def base_T_cam(self) -> FloatArray:
        """(4, 4) transform from the optical frame to the base frame (a fresh copy: callers may modify it)."""
        return self._base_T_cam.copy()

    @functools.cached_property
    def _base_T_cam(self) -> FloatArray:
        """``base_T_cam``, made once (the mounting is frozen; the cues ask for it several times a frame)."""
        # base_R_cam = Rz(yaw) Ry(pitch) Rx(roll) base_R_optical; Ry(+pitch) turns base x toward -z.
        R = rot_z(self.yaw) @ rot_y(self.pitch) @ rot_x(self.roll) @ BASE_R_OPTICAL
        return make_transform(R, [self.x, self.y, self.height])

    @property
    def cam_T_base(self) -> FloatArray:
        return invert(self.base_T_cam)

    @classmethod
    def from_base_T_cam(cls, base_T_cam: ArrayLike, camera_frame: str = "optical") -> Mounting:
        """The mounting of a REP 103 transform: base_link -> camera frame (metres, rotation matrix).

        Parameters
        ----------
        base_T_cam : array-like, shape (4, 4)
            Pose of the camera frame in base_link (``tf2_echo base_link camera_optical_frame``).
        camera_frame : {"optical", "body"}
            ``optical``: the child is the optical frame (z forward, x right, y down);
            ``body``: a REP 103 camera body frame such as ``camera_link`` (x forward, y left, z up).

        Raises
        ------
        GeometryError
            If the optical centre is not above the floor (z <= 0) or the transform is not rigid.
        """
        T = check_transform(base_T_cam, "base_T_cam")
        if camera_frame == "body":
            T = T @ make_transform(BASE_R_OPTICAL, [0.0, 0.0, 0.0])
        elif camera_frame != "optical":
            raise GeometryError(f"camera_frame: expected 'optical' or 'body', got {camera_frame!r}")
        # base_R_cam = Rz(yaw) Ry(pitch) Rx(roll) base_R_optical  =>  R_zyx = base_R_cam base_R_optical^T
        R = T[:3, :3] @ BASE_R_OPTICAL.T
        pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        return cls(height=float(T[2, 3]), pitch=pitch, roll=roll, yaw=yaw, x=float(T[0, 3]), y=float(T[1, 3]))

    @classmethod
    def from_translation_quaternion(
        cls, translation: ArrayLike, rotation_xyzw: ArrayLike, camera_frame: str = "optical"
    ) -> Mounting:
        """The mounting of ``translation`` (m) + quaternion (x, y, z, w), as ``tf2_echo`` and
        ``static_transform_publisher`` print it (see :meth:`from_base_T_cam`)."""
        t = np.asarray(translation, dtype=np.float64).ravel()
        q = np.asarray(rotation_xyzw, dtype=np.float64).ravel()
        if t.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise GeometryError("mounting: expected translation [x, y, z] and rotation [qx, qy, qz, qw], finite")
        n = float(np.linalg.norm(q))
        if abs(n - 1.0) > 1e-3:
            raise GeometryError(f"mounting.rotation: quaternion norm is {n:.6f}, expected 1 (order x, y, z, w)")
        from scipy.spatial.transform import Rotation

        R = Rotation.from_quat(q / n).as_matrix()
        return cls.from_base_T_cam(make_transform(R, t), camera_frame)


def ground_points(
    camera: PinholeCamera, base_T_cam: ArrayLike, uv: ArrayLike, check: bool = True
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Intersect pixel rays with the floor plane z = 0 of the base frame.

    Parameters
    ----------
    camera : PinholeCamera
    base_T_cam : array-like, shape (4, 4)
    uv : array-like, shape (N, 2)
        Undistorted pixel coordinates.
    check : bool
        Check that ``base_T_cam`` is a rigid transform (``False``: for callers whose transform is rigid by
        construction, the VO's floor fits, where the check cost ~6 % of its CPU; session 6).

    Returns
    -------
    points_base : ndarray, shape (N, 3)
        Floor points in the base frame (z = 0); NaN where the ray does not hit the floor.
    valid : ndarray of bool, shape (N,)
        Rays that hit the floor in front of the camera (below the horizon).
    """
    T = check_transform(base_T_cam, "base_T_cam") if check else np.asarray(base_T_cam, dtype=np.float64)
    d = camera.rays(uv) @ T[:3, :3].T  # ray directions in base
    o = T[:3, 3]
    valid = d[:, 2] < -1e-12
    # o_z + s d_z = 0  =>  s = -o_z / d_z
    s = np.where(valid, -o[2] / np.where(valid, d[:, 2], -1.0), np.nan)
    P = o + s[:, None] * d
    P[:, 2] = np.where(valid, 0.0, np.nan)
    P[~valid] = np.nan
    return P, valid


def project_base_points(
    camera: PinholeCamera, base_T_cam: ArrayLike, points_base: ArrayLike
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Pixels (N, 2) of base-frame points (N, 3) and a mask of those in front of the camera."""
    cam_T_base = invert(check_transform(base_T_cam, "base_T_cam"))
    P = check_points(points_base)
    return camera.project(P @ cam_T_base[:3, :3].T + cam_T_base[:3, 3])


def floor_homography(camera: PinholeCamera, base_T_cam: ArrayLike, check: bool = True) -> FloatArray:
    """Homography (3, 3) mapping floor coordinates (x, y, 1) in base to pixels (u, v, 1).

    For floor points p = (x, y, 0): ``s [u v 1]^T = K [r1 r2 t] [x y 1]^T`` with r1, r2, t
    taken from ``cam_T_base``. Its inverse maps pixels to floor points. ``check=False`` skips the
    rigid-transform check of ``base_T_cam`` (4, 4): for callers whose transform is rigid by
    construction (the VO's inner loops, where the check cost ~5 % of its CPU, session 5).
    """
    cam_T_base = invert(check_transform(base_T_cam, "base_T_cam") if check else base_T_cam)
    H = camera.K @ np.column_stack([cam_T_base[:3, 0], cam_T_base[:3, 1], cam_T_base[:3, 3]])
    # Scaled to unit Frobenius norm, not by H[2, 2]: that entry is the floor origin's depth in
    # the camera frame, exactly 0 for a level camera above the base origin.
    return np.asarray(H / np.linalg.norm(H), dtype=np.float64)


def horizon_row(camera: PinholeCamera, base_T_cam: ArrayLike, u: float | None = None) -> float:
    """Image row of the horizon (the vanishing line of the floor) at column ``u``.

    Rows greater than this look at the floor.
    """
    cam_T_base = invert(check_transform(base_T_cam, "base_T_cam"))
    # The horizon is the image of directions parallel to the floor: l = K^-T (cam_R_base e_z).
    n_cam = cam_T_base[:3, :3] @ np.array([0.0, 0.0, 1.0])
    line = np.linalg.inv(camera.K).T @ n_cam
    uu = camera.cx if u is None else u
    if abs(line[1]) < 1e-12:
        raise GeometryError("horizon_row: horizon is vertical in the image (camera rolled 90 degrees)")
    return float(-(line[0] * uu + line[2]) / line[1])


def paper_level_depth(v: ArrayLike, image_height: int, vfov: float, camera_height: float) -> FloatArray:
    """The first paper's floor-depth formula for a level camera, corrected.

    The paper (000, section V-B) prints ``z = H / ((2v - V) tan(VFOV/2))`` with v the row from
    the top and V the image height. As printed it is dimensionally wrong (pixels in the
    denominator): it only holds when v and V are normalised so that V = 1. In pixels, with
    the principal point at the image centre and ``fy = (V/2) / tan(VFOV/2)``, the floor depth
    is ``z = H fy / (v - V/2) = H V / ((2v - V) tan(VFOV/2))``, which this function returns.

    Parameters
    ----------
    v : array-like
        Row coordinates measured from the top edge of the image (continuous, pixels).
    image_height : int
        V, pixels.
    vfov : float
        Vertical field of view, radians.
    camera_height : float
        H, metres.

    Returns
    -------
    ndarray
        Depth along the optical axis in metres; NaN at or above the horizon.
    """
    vv = np.asarray(v, dtype=np.float64)
    denom = (2.0 * vv - image_height) * np.tan(vfov / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = camera_height * image_height / denom
    return np.asarray(np.where(denom > 0, z, np.nan), dtype=np.float64)


def load_camera_info(path: str | Path) -> PinholeCamera:
    """Read a ROS ``camera_calibration`` YAML (``image_width``, ``camera_matrix``, ...).

    Raises
    ------
    ConfigError
        Naming the file and the missing or malformed field.
    """
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ConfigError(p, f"cannot read camera_info: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(p, f"not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise ConfigError(p, "expected a mapping with camera_calibration fields")
    try:
        width = int(doc["image_width"])
        height = int(doc["image_height"])
        data = [float(x) for x in doc["camera_matrix"]["data"]]
    except KeyError as exc:
        raise ConfigError(p, f"missing field {exc.args[0]!r} (camera_calibration format)") from exc
    except (TypeError, ValueError) as exc:
        raise ConfigError(p, f"camera_matrix.data: expected 9 numbers ({exc})") from exc
    if len(data) != 9:
        raise ConfigError(p, f"camera_matrix.data: expected 9 numbers, got {len(data)}")
    raw_dist: list[float] = []
    dc = doc.get("distortion_coefficients")
    if isinstance(dc, dict) and dc.get("data") is not None:
        try:
            raw_dist = [float(x) for x in dc["data"]]
        except (TypeError, ValueError) as exc:
            raise ConfigError(p, f"distortion_coefficients.data: expected numbers ({exc})") from exc
    model_field = doc.get("distortion_model", "plumb_bob" if raw_dist else "")
    try:
        model, dist = distortion_from_ros(str(model_field or ""), raw_dist)
        return PinholeCamera(
            fx=data[0],
            fy=data[4],
            cx=data[2],
            cy=data[5],
            width=width,
            height=height,
            dist=dist,
            distortion_model=model,
        )
    except GeometryError as exc:
        raise ConfigError(p, str(exc)) from exc


def camera_info_dict(camera: PinholeCamera, name: str = "camera") -> dict[str, object]:
    """The camera as a ROS ``camera_calibration`` YAML mapping (inverse of :func:`load_camera_info`)."""
    K = camera.K
    default = [0.0] * (4 if camera.distortion_model == "equidistant" else 5)
    dist = list(camera.dist) if camera.dist else default
    P = np.column_stack([K, np.zeros(3)])
    return {
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_name": name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(x) for x in K.ravel()]},
        "distortion_model": camera.distortion_model,
        "distortion_coefficients": {"rows": 1, "cols": len(dist), "data": [float(x) for x in dist]},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(x) for x in np.eye(3).ravel()]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": [float(x) for x in P.ravel()]},
    }


MOUNTING_ANGLE_FIELDS = {"height", "pitch", "roll", "yaw", "x", "y"}
MOUNTING_TRANSFORM_FIELDS = {"translation", "rotation", "camera_frame", "parent_frame", "child_frame"}


def parse_mounting(doc: object, source: str | Path) -> Mounting:
    """A mounting from a ``mounting.yaml`` mapping, in either of its two forms.

    - angles: ``height``, ``pitch``, ``roll``, ``yaw`` (radians), ``x``, ``y`` (metres);
    - REP 103 transform base_link -> camera: ``translation: [x, y, z]`` (m),
      ``rotation: [qx, qy, qz, qw]``, optional ``camera_frame: optical | body``
      (default optical) and informative ``parent_frame`` / ``child_frame`` names.

    Raises
    ------
    ConfigError
        Naming ``source`` and the field.
    """
    if not isinstance(doc, dict):
        raise ConfigError(source, "expected a mapping of height, pitch, roll, yaw, x, y or translation, rotation")
    keys = set(doc)
    try:
        if keys & {"translation", "rotation"}:
            extra = keys - MOUNTING_TRANSFORM_FIELDS
            if extra:
                raise ConfigError(
                    source,
                    f"unknown field(s) {sorted(extra)} next to translation/rotation; "
                    f"expected {sorted(MOUNTING_TRANSFORM_FIELDS)}",
                )
            for k in ("translation", "rotation"):
                if k not in doc:
                    raise ConfigError(source, f"{k}: field required with the transform form")
            return Mounting.from_translation_quaternion(
                doc["translation"], doc["rotation"], str(doc.get("camera_frame", "optical"))
            )
        extra = keys - MOUNTING_ANGLE_FIELDS
        if extra:
            raise ConfigError(source, f"unknown field(s) {sorted(extra)}; expected {sorted(MOUNTING_ANGLE_FIELDS)}")
        return Mounting(**{k: float(v) for k, v in doc.items()})
    except (TypeError, ValueError, GeometryError) as exc:
        raise ConfigError(source, str(exc)) from exc
