from __future__ import annotations

from pathlib import Path

import pytest

from tests.synthetic import write_sequence


@pytest.fixture(scope="session")
def synthetic_sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 12-frame analytic scene: floor, a 0.5 m drop at x = 3 m, a table top at 0.72 m."""
    return write_sequence(tmp_path_factory.mktemp("seq") / "drop_table")


@pytest.fixture(scope="session")
def tum_dir() -> Path:
    """The real TUM RGB-D excerpt in ../shared/data (skips when absent)."""
    here = Path(__file__).resolve().parents[1]
    for cand in (
        here.parent / "shared" / "data" / "tum_fr3_long_office_household",
        Path("/work/shared/data/tum_fr3_long_office_household"),
    ):
        if cand.exists():
            return cand
    pytest.skip("shared TUM data not available")
