"""The VO refusal trace (tests/cues/diag_vo_refusals.py): each refusal reason the VO writes maps to its check."""

from __future__ import annotations

import pytest

from tests.cues.diag_vo_refusals import classify


@pytest.mark.parametrize(
    ("reason", "check"),
    [
        ("", "vouched"),
        (
            "floor tracking failed (5 matches in the floor band, need 8): the increment is ...",
            "too few matches in band",
        ),
        ("floor tracking failed (6 matches on the floor within 3.5 m, need 8)", "too few floor points"),
        ("floor tracking failed (no floor hypothesis inside the motion prior's gate)", "no hypothesis in gate"),
        (
            "floor tracking failed (6 floor inliers within 1.1 px, need 8); floor features moved 7.1 px",
            "too few inliers",
        ),
        (
            "floor tracking failed (3 floor inliers within 0.5 px, need 8 inside the motion prior's gate (more outside "
            "it))",
            "too few inliers (gated)",
        ),
        (
            "floor tracking failed (25 of 117 floor matches agree (21%; 22% of the nearest 50%), need 60% (another "
            "plane or an obstacle fills the floor band?))",
            "agreement < ratio",
        ),
        (
            "floor tracking failed (25 of 117 floor matches agree (21%), need 60% inside the motion prior's gate "
            "(more outside it))",
            "agreement < ratio (gated)",
        ),
        ("the floor fit needs the camera pitched +3.10 deg off the mounting (limit 2.00 deg)", "pitch_max"),
        ("the floor fit needs the camera +60 mm off the mounting height (limit 50 mm)", "lift_max"),
        ("too little floor parallax: the floor inliers moved 0.90 px (median), need 1.5 px", "min parallax"),
        ("the smoothed motion disagrees with the floor fit (inliers off by 2.1 px, ...)", "smoother disagreement"),
        ("the anchor fit disagrees with the frame-to-frame chain by 21 mm / +0.10 deg", "anchor disagreement"),
    ],
)
def test_classify_names_the_refusing_check(reason: str, check: str) -> None:
    assert classify(reason) == check
