"""Optional per-frame outputs of ``monohazard run``: MCAP messages and pictures.

:class:`FrameOutputs` is the runner's ``on_frame`` callback; use it as a context manager
so the MCAP file is closed (complete up to the last frame) however the run ends.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.costmap import layer_occupancies
from monohazard.cues.base import HAZARD_CLASSES
from monohazard.errors import InputError
from monohazard.fusion.pipeline import FrameResult, HazardPipeline
from monohazard.io.mcap_output import McapHazardWriter
from monohazard.pictures import map_picture, overlay_picture


def grid_occupancies(pipe: HazardPipeline) -> dict[str, NDArray[np.int8]]:
    """The pipeline grid's OccupancyGrid values: ``dropoff``, ``overhang``, ``costmap``."""
    g = pipe.grid
    layers = {h.value: (g.logodds[h], g.observed[h]) for h in HAZARD_CLASSES}
    return layer_occupancies(
        layers, pipe.config.grid.lethal_probability, g.params.free_probability, g.params.free_margin_cells
    )


class FrameOutputs:
    """Writes ``--mcap`` messages and ``--overlay`` pictures frame by frame.

    Parameters
    ----------
    out_dir : Path
        The run's output folder (pictures go to ``overlay/`` and ``maps/``).
    mcap_path : Path or None
        MCAP file to write (None: no MCAP); a path not ending in ``.mcap`` is a folder that
        becomes a ROS 2 bag (``<folder>/<name>_0.mcap`` + ``metadata.yaml``).
    overlay : bool
        Write ``overlay/NNNNNN.jpg`` (camera overlay beside the map) every ``overlay_every``
        frames and ``maps/hazards.png`` at the end.
    path_every, path_max_poses : int
        ``/hazards/path`` every this many frames, holding the last this many poses (MCAP).
    """

    def __init__(
        self,
        out_dir: str | Path,
        mcap_path: Path | None = None,
        overlay: bool = False,
        overlay_every: int = 1,
        path_every: int = 1,
        path_max_poses: int = 1000,
    ):
        self.out = Path(out_dir)
        self.overlay = overlay
        self.overlay_every = max(1, overlay_every)
        self.mcap: McapHazardWriter | None = None
        self._mcap_path = mcap_path
        inside_out = mcap_path is not None and mcap_path.resolve().parent == self.out.resolve()
        if mcap_path is not None and mcap_path.exists() and not inside_out:
            # inside --out the runner's --overwrite policy applies (it removes or refuses earlier outputs)
            raise InputError(mcap_path, "MCAP output exists already; not overwriting")
        self.frames = 0
        self.path_every, self.path_max_poses = path_every, path_max_poses
        self._path: list[tuple[float, float]] = []
        self._last: tuple[HazardPipeline, FrameResult] | None = None

    def _open(self) -> None:
        """Created at the first frame, after the runner prepared --out."""
        p = self._mcap_path
        if p is not None and self.mcap is None:
            every, keep = self.path_every, self.path_max_poses
            if p.suffix == ".mcap":
                self.mcap = McapHazardWriter(p, path_every=every, path_max_poses=keep)
            else:
                self.mcap = McapHazardWriter(
                    p / f"{p.name}_0.mcap", path_every=every, bag_metadata=True, path_max_poses=keep
                )
        if self.overlay:
            (self.out / "overlay").mkdir(parents=True, exist_ok=True)

    def _pictures(self, pipe: HazardPipeline, res: FrameResult, occ: dict[str, NDArray[np.int8]]) -> NDArray[np.uint8]:
        w = pipe.grid.window
        frame = pipe.last_frame
        assert frame is not None
        mr = pipe.config.hazard.max_range
        ov = overlay_picture(
            frame.image,
            occ,
            w.resolution,
            w.origin_xy,
            res.odom_T_base,
            pipe.mounting,
            pipe.camera,
            res.stamp,
            frame=res.index,
            max_range=mr,
        )
        return np.ascontiguousarray(np.hstack([ov, self._map_picture(pipe, res, occ, size=ov.shape[0])]))

    def _map_picture(
        self, pipe: HazardPipeline, res: FrameResult, occ: dict[str, NDArray[np.int8]], size: int
    ) -> NDArray[np.uint8]:
        """The map picture (size x size px) at frame ``res``, with the path so far."""
        w = pipe.grid.window
        return map_picture(
            occ,
            w.resolution,
            w.origin_xy,
            res.odom_T_base,
            pipe.mounting,
            pipe.camera,
            res.stamp,
            path_xy=self._path,
            frame=res.index,
            max_range=pipe.config.hazard.max_range,
            size=size,
        )

    def __call__(self, pipe: HazardPipeline, res: FrameResult) -> None:
        if self.frames == 0:
            self._open()
        occ = grid_occupancies(pipe)
        self._path.append((float(res.odom_T_base[0, 3]), float(res.odom_T_base[1, 3])))
        panel = None
        if self.overlay and self.frames % self.overlay_every == 0:
            panel = self._pictures(pipe, res, occ)
            cv2.imwrite(str(self.out / "overlay" / f"{res.index:06d}.jpg"), panel)
        if self.mcap is not None:
            w = pipe.grid.window
            self.mcap.write_frame(res.stamp, occ, w.resolution, w.origin_xy, res.odom_T_base, panel)
        self._last = (pipe, res)
        self.frames += 1

    def close(self) -> None:
        """Close the MCAP file and write the final map picture."""
        try:
            if self.overlay and self._last is not None:
                pipe, res = self._last
                pic = self._map_picture(pipe, res, grid_occupancies(pipe), size=800)
                (self.out / "maps").mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(self.out / "maps" / "hazards.png"), pic)
        finally:
            if self.mcap is not None:
                self.mcap.close()

    def __enter__(self) -> FrameOutputs:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
