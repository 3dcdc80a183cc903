"""The memory soak command on the analytic scene (short)."""

from __future__ import annotations

from pathlib import Path

import pytest

from monohazard.cli import main


def test_soak_reports_memory_rows(synthetic_sequence: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["soak", str(synthetic_sequence), "--frames", "30", "--every", "10", "--trace-heap"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [int(r.split("|")[1]) for r in rows] == [0, 10, 20, 29]
    assert "RSS after warm-up" in out
