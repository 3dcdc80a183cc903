"""The written maps as Nav2 / costmap_2d read them: map_server's loader + StaticLayer.

Both functions below re-implement the C++ value interpretation (nav2_map_server
``map_io.cpp`` loadMapFromFile and ROS 1 ``map_server`` image_loader; costmap_2d /
nav2_costmap_2d ``StaticLayer::interpretValue``) so the test checks the files as a planner
sees them, with the planners' *default* parameters.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from numpy.typing import NDArray

from monohazard.costmap import LETHAL, NO_INFORMATION, layer_occupancies
from monohazard.io.maps import read_pgm, write_occupancy_map

FREE_SPACE = 0


def map_server_load(yaml_path: Path) -> NDArray[np.int8]:
    """OccupancyGrid data (rows from the bottom) as nav2_map_server builds it from a map YAML."""
    meta = yaml.safe_load(yaml_path.read_text())
    pix = read_pgm(yaml_path.parent / meta["image"]).astype(np.float64)
    mode = meta.get("mode", "trinary")
    negate = bool(meta.get("negate", 0))
    occ_t, free_t = float(meta["occupied_thresh"]), float(meta["free_thresh"])
    shade = pix / 255.0
    occ = shade if negate else 1.0 - shade
    if mode == "trinary":
        cell = np.where(occ_t < occ, 100, np.where(occ < free_t, 0, -1))
    elif mode == "scale":  # a PGM has no alpha channel: every pixel is opaque
        graded = np.rint((occ - free_t) / (occ_t - free_t) * 100.0)
        cell = np.where(occ_t < occ, 100, np.where(occ < free_t, 0, graded))
    elif mode == "raw":  # the pixel value itself (negate does not apply), 0..100 else unknown
        pct = np.round(shade * 255)
        cell = np.where((pct >= 0) & (pct <= 100), pct, -1)
    else:
        raise ValueError(mode)
    return np.flipud(cell).astype(np.int8)  # image row 0 is the map's top row


def static_layer_interpret(
    data: NDArray[np.int8],
    *,
    track_unknown_space: bool,
    lethal_cost_threshold: int = 100,
    unknown_cost_value: int = 255,
    trinary_costmap: bool = True,
) -> NDArray[np.uint8]:
    """StaticLayer::interpretValue applied to every cell (the int8 is read as unsigned char)."""
    value = data.astype(np.uint8).astype(np.int32)  # -1 -> 255
    lethal = max(min(lethal_cost_threshold, 100), 0)
    scaled = (value / lethal * LETHAL).astype(np.int32)  # C++ truncation to unsigned char
    out = np.where(trinary_costmap, FREE_SPACE, scaled)
    out = np.where(value >= lethal, LETHAL, out)
    out = np.where(value == unknown_cost_value, NO_INFORMATION if track_unknown_space else FREE_SPACE, out)
    return out.astype(np.uint8)


@pytest.fixture
def hazard_maps(tmp_path: Path) -> tuple[dict[str, NDArray[np.int8]], dict[str, Path], NDArray[np.bool_]]:
    rng = np.random.default_rng(13)
    shape = (30, 40)
    layers = {}
    for name in ("dropoff", "overhang"):
        l = rng.normal(0.0, 2.5, shape)
        obs = rng.random(shape) > 0.3
        layers[name] = (l, obs)
    occ = layer_occupancies(layers, 0.8)
    paths = {name: write_occupancy_map(tmp_path / name, o, 0.05, (-3.0, -1.0)) for name, o in occ.items()}
    lethal_any = np.zeros(shape, bool)
    for l, obs in layers.values():
        lethal_any |= obs & (1 / (1 + np.exp(-l)) >= 0.8)
    return occ, paths, lethal_any


def test_map_server_reproduces_the_grid(hazard_maps) -> None:  # type: ignore[no-untyped-def]
    occ, paths, _ = hazard_maps
    for name in occ:
        np.testing.assert_array_equal(map_server_load(paths[name]), occ[name])


@pytest.mark.parametrize("flavour", ["nav2", "costmap_2d"])
def test_default_static_layer_keeps_lethal_lethal(hazard_maps, flavour: str) -> None:  # type: ignore[no-untyped-def]
    """Default parameters: Nav2 (track_unknown_space false), costmap_2d ROS 1 (its StaticLayer: true)."""
    occ, paths, lethal_any = hazard_maps
    track_unknown = flavour == "costmap_2d"
    cost = static_layer_interpret(map_server_load(paths["costmap"]), track_unknown_space=track_unknown)
    np.testing.assert_array_equal(cost == LETHAL, lethal_any)
    assert np.count_nonzero(lethal_any) > 50
    unknown = occ["costmap"] == -1
    assert unknown.any()
    if track_unknown:
        np.testing.assert_array_equal(cost == NO_INFORMATION, unknown)
    else:
        # Nav2's default turns unknown into free: the reason docs/COSTMAP.md asks for track_unknown_space: true
        assert np.all(cost[unknown] == FREE_SPACE)
    for name in ("dropoff", "overhang"):
        c = static_layer_interpret(map_server_load(paths[name]), track_unknown_space=True)
        np.testing.assert_array_equal(c == LETHAL, occ[name] == 100)


def test_documented_parameters_keep_unknown_and_grades(hazard_maps) -> None:  # type: ignore[no-untyped-def]
    """docs/COSTMAP.md's parameters: track_unknown_space true, trinary_costmap false."""
    occ, paths, lethal_any = hazard_maps
    cost = static_layer_interpret(
        map_server_load(paths["costmap"]), track_unknown_space=True, trinary_costmap=False
    )
    np.testing.assert_array_equal(cost == LETHAL, lethal_any)
    np.testing.assert_array_equal(cost == NO_INFORMATION, occ["costmap"] == -1)
    graded = (occ["costmap"] > 0) & (occ["costmap"] < 100)
    assert graded.any()
    assert np.all((cost[graded] >= 1) & (cost[graded] <= 252))
    assert np.all(cost[occ["costmap"] == 0] == FREE_SPACE)


def test_yaml_names_the_frame_parameter(hazard_maps) -> None:  # type: ignore[no-untyped-def]
    _, paths, _ = hazard_maps
    text = paths["costmap"].read_text()
    assert "frame_id:=odom" in text
    assert "frame_id" not in yaml.safe_load(text)  # map_server would ignore it: not pretended
