"""Per-factor breakdown of benchmark results: where a weakness lives.

Every scene of a randomized suite records its factors (``ground_truth/scene.json``,
:mod:`monohazard.sim.random_scene`); the breakdown re-pools each configuration's scene scores
per factor value (numeric factors in fixed bins) with the same micro averages as the main
table.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from typing import Any

from monohazard.bench.run import ConfigResult, _f

#: Factors of the breakdown, in table order; numeric ones are binned by :data:`BINS`.
FACTORS = (
    "hazard",
    "lookalike",
    "floor",
    "lighting",
    "shadows",
    "noise",
    "distortion",
    "fps",
    "size",
    "camera_height",
    "pitch_deg",
    "speed",
    "approach_m",
)

#: Bin edges of numeric factors (value v goes to the bin [e_i, e_i+1)).
BINS: dict[str, tuple[float, ...]] = {
    "camera_height": (0.6, 0.9, 1.2, 1.5),
    "pitch_deg": (0.0, 10.0, 20.0, 30.0),
    "speed": (0.2, 0.5, 0.8, 1.2),
    # closest distance (m) of the drive to its drop edge (derived from the ground truth, not rendered)
    "approach_m": (0.0, 1.0, 2.5, 4.0, 20.0),
}


def factor_value(factors: dict[str, object], key: str) -> str | None:
    """The breakdown label of ``key`` for a scene (None if the scene does not record it)."""
    if key not in factors:
        return None
    v = factors[key]
    if key in BINS and isinstance(v, (int, float)):
        edges = BINS[key]
        for lo, hi in pairwise(edges):
            if lo <= float(v) < hi or (hi == edges[-1] and float(v) == hi):  # last bin closed
                return f"{lo:g}-{hi:g}"
        return f"{v}"
    if isinstance(v, float) and v.is_integer():
        return f"{int(v)}"
    return str(v)


@dataclass
class Row:
    config: str
    factor: str
    value: str
    result: ConfigResult


def breakdown(results: list[ConfigResult], factors: tuple[str, ...] = FACTORS) -> list[Row]:
    """One row per (configuration, factor, value) with the scenes that have that value."""
    rows: list[Row] = []
    for r in results:
        for key in factors:
            groups: dict[str, ConfigResult] = {}
            for s in r.scenes:
                val = factor_value(s.factors, key)
                if val is None:
                    continue
                groups.setdefault(val, ConfigResult(name=r.name)).scenes.append(s)
            for val in sorted(groups):
                rows.append(Row(r.name, key, val, groups[val]))
    return rows


def row_figures(row: Row) -> dict[str, Any]:
    dr, dp, _ = row.result.micro("dropoff")
    orr, op, _ = row.result.micro("overhang")
    d, nf, ne = row.result.detection()
    return {
        "scenes": len(row.result.scenes),
        "dropoff_recall": dr,
        "dropoff_precision": dp,
        "overhang_recall": orr,
        "overhang_precision": op,
        "false_alarm_rate": row.result.false_alarm(),
        "hazard_free_scenes": sum(1 for s in row.result.scenes if s.false_alarm_rate is not None),
        "edges_found": nf,
        "edges": ne,
        "detect_dist_m": d,
    }


def format_breakdown(rows: list[Row]) -> str:
    """Markdown table of :func:`breakdown` rows."""
    head = (
        "| configuration | factor | value | scenes | drop R | drop P | over R | over P | "
        "false alarms (hazard-free scenes) | edges found |"
    )
    lines = [head, "|" + "---|" * 10]
    for row in rows:
        f = row_figures(row)
        fa = f"{_f(f['false_alarm_rate'], pct=True, nd=3)} ({f['hazard_free_scenes']})"
        lines.append(
            f"| {row.config} | {row.factor} | {row.value} | {f['scenes']} | {_f(f['dropoff_recall'])} | "
            f"{_f(f['dropoff_precision'])} | {_f(f['overhang_recall'])} | {_f(f['overhang_precision'])} | "
            f"{fa} | {f['edges_found']}/{f['edges']} |"
        )
    return "\n".join(lines)


def worst_factors(rows: list[Row], config: str, min_scenes: int = 3, n: int = 3) -> list[str]:
    """The ``n`` factor values with the lowest drop-off recall and the highest false alarms."""
    mine = [r for r in rows if r.config == config and len(r.result.scenes) >= min_scenes]
    out: list[str] = []
    rec = [(row_figures(r)["dropoff_recall"], r) for r in mine]
    rec = [(v, r) for v, r in rec if v is not None]
    for v, r in sorted(rec, key=lambda t: t[0])[:n]:
        out.append(f"drop R {v:.2f} at {r.factor}={r.value} ({len(r.result.scenes)} scenes)")
    fa = [(row_figures(r)["false_alarm_rate"], r) for r in mine]
    fa = [(v, r) for v, r in fa if v is not None]
    for v, r in sorted(fa, key=lambda t: -t[0])[:n]:
        out.append(f"false alarms {100 * v:.2f}% at {r.factor}={r.value} ({len(r.result.scenes)} scenes)")
    return out


def breakdown_json(rows: list[Row]) -> list[dict[str, Any]]:
    return [{"config": r.config, "factor": r.factor, "value": r.value, **row_figures(r)} for r in rows]


def variant_table(results: list[ConfigResult], key: str = "fps") -> str:
    """Drop-off recall of the same scenes at each value of a rendered variant (``key``).

    Scenes are paired by their factor ``scene`` (the label without the variant,
    :class:`monohazard.sim.suites.SceneRun`); only scenes scored at every value count in the
    pooled rows, so the columns differ by ``key`` alone. Empty when no scene was scored at
    every value (a suite without variants).
    """
    lines: list[str] = []
    for r in results:
        by: dict[str, dict[str, Any]] = {}
        for s in r.scenes:
            val, base = factor_value(s.factors, key), s.factors.get("scene")
            if val is not None and base is not None:
                by.setdefault(str(base), {})[val] = s
        values = sorted({v for d in by.values() for v in d}, key=_num_or_text)
        if len(values) < 2:
            continue
        paired = sorted(b for b, d in by.items() if all(v in d for v in values))
        if not paired:  # e.g. validation: every scene at its own frame rate, nothing to pair
            continue
        if not lines:
            lines += [
                "| configuration | scene | " + " | ".join(f"drop R at {key} {v}" for v in values) + " | spread |",
                "|" + "---|" * (len(values) + 3),
            ]
        for b in paired:
            rec = [by[b][v].dropoff.recall for v in values]
            lines.append(f"| {r.name} | {b} | " + " | ".join(_f(x) for x in rec) + f" | {_f(_spread(rec))} |")
        pooled: list[float | None] = []
        prec: list[float | None] = []
        for v in values:
            group = ConfigResult(name=r.name, scenes=[by[b][v] for b in paired])
            dr, dp, _ = group.micro("dropoff")
            pooled.append(dr)
            prec.append(dp)
        lines.append(
            f"| {r.name} | **pooled, {len(paired)} scenes** | "
            + " | ".join(f"**{_f(x)}** (P {_f(p)})" for x, p in zip(pooled, prec, strict=True))
            + f" | **{_f(_spread(pooled))}** |"
        )
    return "\n".join(lines)


def _spread(values: list[float | None]) -> float | None:
    got = [v for v in values if v is not None]
    return max(got) - min(got) if len(got) >= 2 else None


def _num_or_text(v: str) -> tuple[int, float, str]:
    try:
        return (0, float(v), v)
    except ValueError:
        return (1, 0.0, v)
