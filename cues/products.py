"""Per-frame products the cues share, typed and built once per frame.

Two kinds (docs/PLUGINS.md, "Shared products"):

- **pipeline products**, built by :class:`ProductBuilder` before any cue runs, from the union of
  the requests of all enabled cues (:meth:`monohazard.cues.base.Cue.requests`): grey images
  downsized to a requested size (:class:`GrayImageRequest`; made on the frame's first read and
  shared, so a frame on which no cue reads a size does not pay for it) and KLT tracks
  (:class:`TrackRequest`, one :class:`~monohazard.cues.tracking.FeatureTracker` per distinct
  tracker configuration). Equal requests share one product, so no cue's settings win over
  another's and the order of cues in the configuration cannot change what a cue receives.
- **cue products**, published by the cue that declares them in ``produces`` (one producer per
  type) and read by the cues that declare them in ``consumes``; the pipeline runs producers
  before consumers.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.cues.errors import ProductError
from monohazard.cues.tracking import FeatureTracker, TrackerConfig, TrackSet
from monohazard.frame import Frame

T = TypeVar("T")


@dataclass(frozen=True)
class GrayImageRequest:
    """The frame's grey image downsized to ``width`` x ``height`` px (``cv2.INTER_AREA``)."""

    width: int
    height: int

    def __post_init__(self) -> None:
        if not (isinstance(self.width, int) and isinstance(self.height, int) and self.width > 0 and self.height > 0):
            raise ProductError(f"grey image {self.width}x{self.height}", "width and height must be positive integers")

    @classmethod
    def at_width(cls, width: int, image_width: int, image_height: int) -> GrayImageRequest:
        """The request for ``width`` px wide at the image's aspect ratio (height rounded)."""
        return cls(width, max(1, round(image_height * width / image_width)))


@dataclass(frozen=True)
class TrackRequest:
    """KLT tracks of the tracker configured by ``tracker``."""

    tracker: TrackerConfig = field(default_factory=TrackerConfig)


ProductRequest = GrayImageRequest | TrackRequest


def downsize(gray: NDArray[np.uint8], width: int, height: int) -> NDArray[np.uint8]:
    """``gray`` resized to ``width`` x ``height`` with ``cv2.INTER_AREA`` (the image itself at its own size)."""
    if (width, height) == (gray.shape[1], gray.shape[0]):
        return gray
    return np.asarray(cv2.resize(gray, (width, height), interpolation=cv2.INTER_AREA), np.uint8)


def tracker_image(tracker: TrackerConfig, image_width: int, image_height: int) -> GrayImageRequest:
    """The downsized image a tracker with ``tracker`` settings works on."""
    s = tracker.scale
    return GrayImageRequest(max(8, round(image_width * s)), max(8, round(image_height * s)))


class FrameProducts:
    """The products of one frame.

    Parameters
    ----------
    frame_index : int
        ``Frame.index`` they belong to (-1: not tied to a frame, e.g. an empty set in a test).
    images : dict of (width, height) to ndarray of uint8, optional
        Downsized grey images.
    tracks : dict of TrackerConfig to TrackSet, optional
        Tracks per tracker configuration.
    frame : Frame, optional
        The frame itself: grey images of sizes nobody requested are then made on first use
        (and kept for the other cues of the frame) instead of raising.
    """

    def __init__(
        self,
        frame_index: int = -1,
        images: dict[tuple[int, int], NDArray[np.uint8]] | None = None,
        tracks: dict[TrackerConfig, TrackSet] | None = None,
        frame: Frame | None = None,
    ) -> None:
        self.frame_index = frame_index if frame is None or frame_index >= 0 else frame.index
        self.frame = frame
        self._images = dict(images or {})
        self._tracks = dict(tracks or {})
        self._published: dict[type, object] = {}

    def gray(self, width: int, height: int) -> NDArray[np.uint8]:
        """The grey image at ``width`` x ``height`` px.

        Raises
        ------
        ProductError
            When no enabled cue requested that size (declare it in ``Cue.requests``).
        """
        img = self._images.get((width, height))
        if img is not None:
            return img
        if self.frame is not None:
            img = downsize(self.frame.gray, width, height)
            self._images[(width, height)] = img
            return img
        have = ", ".join(f"{w}x{h}" for w, h in self._images) or "none"
        raise ProductError(
            f"grey image {width}x{height}", f"not built for this frame (built: {have}); list it in Cue.requests()"
        )

    def tracks(self, tracker: TrackerConfig) -> TrackSet:
        """The tracks of the tracker configured by ``tracker``.

        Raises
        ------
        ProductError
            When no enabled cue requested a tracker with these settings.
        """
        try:
            return self._tracks[tracker]
        except KeyError:
            raise ProductError(
                "tracks",
                f"no tracker with these settings was requested this frame ({len(self._tracks)} built); "
                "list TrackRequest(config.tracker) in Cue.requests()",
            ) from None

    def publish(self, value: object) -> None:
        """Publish a cue product for the cues that consume ``type(value)`` (later cues of this frame)."""
        self._published[type(value)] = value

    def get(self, kind: type[T]) -> T | None:
        """The published product of type ``kind``, None when its producer published nothing this frame."""
        value = self._published.get(kind)
        return value if isinstance(value, kind) else None

    def published_types(self) -> set[type]:
        return set(self._published)


class ProductBuilder:
    """Builds the pipeline products requested by a set of cues, once per frame.

    Parameters
    ----------
    image_width, image_height : int
        Full-resolution image size (px).
    requests : iterable of ProductRequest
        The union of the cues' requests (duplicates are merged).
    """

    def __init__(self, image_width: int, image_height: int, requests: Iterable[ProductRequest]) -> None:
        self.image_size = (image_width, image_height)
        reqs = list(dict.fromkeys(requests))
        self.trackers: dict[TrackerConfig, FeatureTracker] = {
            r.tracker: FeatureTracker(r.tracker) for r in reqs if isinstance(r, TrackRequest)
        }
        sizes = {(r.width, r.height) for r in reqs if isinstance(r, GrayImageRequest)}
        for t in self.trackers:
            ti = tracker_image(t, image_width, image_height)
            sizes.add((ti.width, ti.height))
        self.sizes = sorted(sizes)

    @classmethod
    def for_cues(cls, cues: Iterable[object], image_width: int, image_height: int) -> ProductBuilder:
        """The builder for ``cues`` (anything with a ``requests()`` method, e.g. :class:`Cue`)."""
        reqs: list[ProductRequest] = []
        for cue in cues:
            reqs.extend(getattr(cue, "requests")())  # noqa: B009 - duck-typed on purpose
        return cls(image_width, image_height, reqs)

    def reset(self) -> None:
        """Forget per-sequence state (the trackers' tracks)."""
        for t in self.trackers.values():
            t.reset()

    def build(self, frame: Frame) -> FrameProducts:
        """Every requested product for ``frame`` (frames in order; a gap restarts the trackers).

        Tracks are built here; requested grey images are made from ``frame`` on first use and kept
        for the frame's other cues (the same ``downsize`` result, built at most once per frame).
        """
        gray = frame.gray
        if (gray.shape[1], gray.shape[0]) != self.image_size:
            w, h = self.image_size
            raise ProductError(
                f"frame {frame.index}", f"image is {gray.shape[1]}x{gray.shape[0]}, products are built for {w}x{h}"
            )
        # the trackers' images now; the other requested sizes on first use (FrameProducts.gray), so a
        # cue that reads its image only on some frames (the sweep, on keyframes) costs nothing on the others
        images: dict[tuple[int, int], NDArray[np.uint8]] = {}
        tracks: dict[TrackerConfig, TrackSet] = {}
        for cfg, tracker in self.trackers.items():
            ti = tracker_image(cfg, *self.image_size)
            key = (ti.width, ti.height)
            if key not in images:
                images[key] = downsize(gray, *key)
            tracks[cfg] = tracker.update(frame, small=images[key])
        return FrameProducts(frame.index, images, tracks, frame=frame)
