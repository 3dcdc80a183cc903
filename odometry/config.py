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

    sources: list[SourceConfig] = Field(default_factory=lambda: [ExternalPosesConfig()], min_length=1)  # type: ignore[arg-type]
    keep_warm: bool = Field(
        default=False, description="also run the fallback sources every frame so they can take over at once"
    )
