"""Configuration of the motion sources and their fallback order."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

from monohazard.odometry.external import ExternalPosesConfig
from monohazard.odometry.image_transform import ImageTransformConfig
from monohazard.odometry.visual import VisualOdometryConfig

# Each source's config model carries a ``kind`` literal; this union grows with the sources.
SourceConfig = Annotated[ExternalPosesConfig | ImageTransformConfig | VisualOdometryConfig, Field(discriminator="kind")]


class OdometryConfig(BaseModel):
    """Motion sources in fallback order: the first that succeeds on a frame is used."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # External poses when the input has them, else the GTSAM visual odometry: a run never silently stands still.
    sources: list[SourceConfig] = Field(
        default_factory=lambda: [ExternalPosesConfig(), VisualOdometryConfig()],  # type: ignore[arg-type]
        min_length=1,
    )
    keep_warm: bool = Field(
        default=False, description="also run the fallback sources every frame so they can take over at once"
    )
    max_speed: float = Field(
        default=3.0, gt=0, le=50, description="m/s; a larger step between frames is rejected as a pose jump"
    )
    max_turn_rate_deg: float = Field(
        default=200.0, gt=0, le=3600, description="deg/s; a larger rotation between frames is rejected as a jump"
    )
