"""Fault injection over the rendered ledge: per fault, the run completes (or refuses the input
with a one-line error), the clean run's drop-off hazards are never turned free, and the summary
names the fault. The figures per fault are in docs/SAFETY.md (``python3 -m tests.faults.table``).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.faults.faults import COMPLETING, REFUSED, Fault
from tests.faults.scene import RunResult, compare, copy_sequence, run


def _param(f: Fault) -> object:
    return pytest.param(f, id=f.name.replace(" ", "_"), marks=() if f.fast else pytest.mark.slow)


def _inject(f: Fault, scene: Path, tmp_path: Path) -> Path:
    seq = copy_sequence(scene, tmp_path / "seq")
    f.inject(seq)
    return seq


@pytest.mark.parametrize("fault", [_param(f) for f in COMPLETING])
def test_fault_run_completes_hazards_not_freed_summary_names_it(
    fault: Fault, fault_scene: Path, clean_run: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    res = run(_inject(fault, fault_scene, tmp_path), tmp_path / "out", capsys=capsys)
    assert res.code == 0 and res.run["ended"] == "completed"
    assert fault.names in res.stdout, res.stdout
    cmp = compare(clean_run.out, res.out)
    # no interior cell of the clean hazard (all 8 neighbours lethal too) becomes free
    assert cmp.free_interior == 0, str(cmp)
    # and most of the hazard is still lethal (not merely "not free")
    assert cmp.lethal >= 0.85 * cmp.clean_lethal, str(cmp)


@pytest.mark.parametrize(
    "fault",
    [pytest.param(f, id=f.name.replace(" ", "_"), marks=[] if f.fast else [pytest.mark.slow]) for f in COMPLETING],
)
def test_fault_frees_no_clean_hazard_cell_at_all(
    fault: Fault, fault_scene: Path, clean_run: RunResult, tmp_path: Path
) -> None:
    """The strict form: not one clean lethal cell at or past the true edge (rim included) becomes free.

    A freed cell more than one cell before the ledge's true drop edge was a false alarm of the
    clean run that the faulty run did not make: that is not a hazard lost, and it is reported, not
    failed (session 5: exposure_jumps frees one, 0.52 m before the edge, made by the fattened-floor
    fill in the clean run). Rim cells next to the edge are covered by the grid's free margin
    (``grid.free_margin``: free is withheld within 0.1 m of a lethal cell of the same layer); before
    it, dark_frames freed a real lip cell (-0.01 m) that its own lethal neighbours two cells away
    now keep unknown.
    """
    res = run(_inject(fault, fault_scene, tmp_path), tmp_path / "out")
    cmp = compare(clean_run.out, res.out, scene=fault_scene)
    assert cmp.free - cmp.free_false_alarm == 0, str(cmp)
    assert cmp.free_false_alarm <= 2, str(cmp)  # a fault that removes many clean marks says something else


@pytest.mark.parametrize("fault", [_param(f) for f in REFUSED])
def test_bad_calibration_is_refused_in_one_line(
    fault: Fault, fault_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    res = run(_inject(fault, fault_scene, tmp_path), tmp_path / "out")
    err = capsys.readouterr().err.strip().splitlines()
    assert res.code == 1
    assert len(err) == 1 and err[0].startswith("monohazard: error: "), err
    assert re.search(fault.names, err[0]), err[0]


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (
            {"cues": [{"name": "plane_sweep", "weight": {"dropoff": float("inf")}}]},
            r"bad\.yaml: cues\[0\]\.weight\.dropoff: expected a finite number, got inf",
        ),
        ({"grid": {"prior": float("nan")}}, r"bad\.yaml: grid\.prior: expected a finite number, got nan"),
        (
            {"odometry": {"sources": [{"kind": "vo", "prior": {"sigma_accel": float("inf")}}]}},
            r"bad\.yaml: odometry\.sources\[0\]\.prior\.sigma_accel: expected a finite number, got inf",
        ),
        ({"mounting": {"auto": False, "pitch_deg": 90}}, r"bad\.yaml: mounting\.pitch_deg: Input should be less"),
    ],
    ids=["inf_weight", "nan_prior", "inf_motion_noise", "pitch_90"],
)
def test_bad_config_is_refused_in_one_line(
    edit: dict[str, object], match: str, fault_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump({"version": 1, **edit}))
    res = run(fault_scene, tmp_path / "out", config=cfg)
    err = capsys.readouterr().err.strip().splitlines()
    assert res.code == 1 and len(err) == 1 and re.search(match, err[0]), err
    assert not (tmp_path / "out").exists()  # refused before anything was written
