"""Which reader an input path needs, and opening it."""

from __future__ import annotations

from pathlib import Path

from monohazard.errors import InputError
from monohazard.io.readers.base import FrameSource, ReaderOptions

FORMATS = ("folder", "ros1", "ros2", "video", "euroc", "kitti")
_VIDEO = (".mp4", ".avi", ".mkv", ".mov", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv")


def detect_format(path: str | Path) -> str:
    """The input's format (one of :data:`FORMATS`) from its name and layout.

    - ``.bag`` file: ros1; ``.db3`` / ``.mcap`` file or a folder with ``metadata.yaml``: ros2;
    - a video suffix (.mp4, .avi, .mkv, .mov, ...): video;
    - a folder with ``mav0/cam0/data.csv`` (or ``cam0/data.csv``): euroc;
    - a folder with ``times.txt`` and ``image_0/`` or ``image_2/``: kitti;
    - any other folder: folder (TUM RGB-D ``rgb.txt`` or a plain image folder).

    Raises
    ------
    InputError
        The path does not exist or its kind is not recognised.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(p, "input does not exist")
    if p.is_file():
        suffix = p.suffix.lower()
        if suffix == ".bag":
            return "ros1"
        if suffix in (".db3", ".mcap"):
            return "ros2"
        if suffix in _VIDEO:
            return "video"
        raise InputError(
            p,
            f"unrecognised input file type {suffix!r}: expected .bag, .db3, .mcap, "
            f"a video ({', '.join(_VIDEO)}) or a folder",
        )
    if (p / "metadata.yaml").exists():
        return "ros2"
    if dataset_root(p) != p:
        return detect_format(dataset_root(p))
    if (p / "mav0" / "cam0" / "data.csv").exists() or (p / "cam0" / "data.csv").exists():
        return "euroc"
    if (p / "times.txt").exists() and ((p / "image_0").is_dir() or (p / "image_2").is_dir()):
        return "kitti"
    return "folder"


def dataset_root(path: Path) -> Path:
    """The dataset folder an image folder given by hand belongs to, so its stamps and calibration
    are not lost: ``.../mav0/cam0/data`` -> the EuRoC root, ``.../sequences/07/image_0`` -> ``07``."""
    if path.name == "data" and (path.parent / "data.csv").exists():
        cam = path.parent
        return cam.parent.parent if cam.parent.name == "mav0" else cam.parent
    if path.name in ("image_0", "image_1", "image_2", "image_3") and (path.parent / "times.txt").exists():
        return path.parent
    return path


def open_source(path: str | Path, input_format: str | None = None, options: ReaderOptions | None = None) -> FrameSource:
    """Open ``path`` with the reader for ``input_format`` (detected when None)."""
    fmt = input_format or detect_format(path)
    if fmt in ("euroc", "kitti"):
        path = dataset_root(Path(path))
    if fmt not in FORMATS:
        raise InputError(path, f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if fmt in ("ros1", "ros2"):
        try:
            from monohazard.io.readers.rosbag import RosbagSource
        except ImportError as exc:  # pragma: no cover - rosbags is a dependency of the 'ros' extra
            raise InputError(path, f"reading bags needs rosbags (pip install 'monohazard[ros]'): {exc}") from exc
        return RosbagSource(path, options)
    if fmt == "video":
        from monohazard.io.readers.video import VideoSource

        return VideoSource(path)
    if fmt == "euroc":
        from monohazard.io.readers.euroc import EurocSource

        return EurocSource(path)
    if fmt == "kitti":
        from monohazard.io.readers.kitti import KittiSource

        return KittiSource(path)
    from monohazard.io.sequence import Sequence

    return Sequence(path)
