"""Score configurations on chosen cached train scenes (by seed): overhang and drop-off figures, false alarms by class.

``monohazard bench --max-scenes N`` takes the first N scenes of a split; tuning the overhang
evidence needs the scenes with tables, shelves and ramps. Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/bench_overhang_subset.py --seeds 1031,1059 \
        --configs fused_multibaseline /tmp/variant.yaml --out /tmp/subset

Scenes must already be rendered in the cache; the scoring is the benchmark's own
(``monohazard.bench.run``; a rerun reuses a scene's score only if the configuration's text is
unchanged, not the code: use a new ``--out`` after a code change). Prints per scene the overhang
and drop-off recall / precision and, for hazard-free scenes, the false alarms split into drop-off
and overhang marks; then the pooled figures per configuration (pooled like ``ConfigResult.micro``:
positives-weighted recall, lethal-weighted precision).
"""

from __future__ import annotations

import json

import numpy as np

from tests.cues.bench_dropoff_subset import false_alarm_cells, parse_and_score


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def main() -> None:
    a, dirs, rows, thr = parse_and_score(__doc__.splitlines()[0], "bench_overhang_subset")
    # per config: over TP, over pos, over P*lethal, over lethal, drop (same 4), FA drop, FA over, free observed
    tot: dict[str, np.ndarray] = {}
    for d, per in zip(dirs, rows, strict=True):
        for name, s, _info in per:
            if isinstance(s, str):
                print(f"{name:24s} {d.name[:11]} error: {s}")
                continue
            t = tot.setdefault(name, np.zeros(11))
            for k, c in enumerate((s.overhang, s.dropoff)):
                t[4 * k : 4 * k + 4] += [
                    (c.recall or 0.0) * c.positives,
                    c.positives,
                    (c.precision or 0.0) * c.lethal,
                    c.lethal,
                ]
            fa = ""
            if s.false_alarm_rate is not None and s.free_observed:
                fd, fo = false_alarm_cells(a.out / name / d.name, thr)
                t[8:] += [fd, fo, s.free_observed]
                fa = f" FA drop {100 * fd / s.free_observed:.2f} % over {100 * fo / s.free_observed:.2f} %"
            o, dr = s.overhang, s.dropoff
            print(
                f"{name:24s} {d.name[:11]} over R {_fmt(o.recall)} P {_fmt(o.precision)} (pos {o.positives}, "
                f"lethal {o.lethal})  drop R {_fmt(dr.recall)} P {_fmt(dr.precision)} (pos {dr.positives}){fa}"
            )
    summary = {}
    for name, t in tot.items():
        orr, op = t[0] / max(t[1], 1), t[2] / max(t[3], 1)
        dr, dp = t[4] / max(t[5], 1), t[6] / max(t[7], 1)
        fd, fo = 100 * t[8] / max(t[10], 1), 100 * t[9] / max(t[10], 1)
        summary[name] = {
            "over_R": orr,
            "over_P": op,
            "drop_R": dr,
            "drop_P": dp,
            "drop_FA_pct": fd,
            "over_FA_pct": fo,
        }
        print(
            f"TOTAL {name:24s} over R {orr:.3f} P {op:.3f}  drop R {dr:.3f} P {dp:.3f}  "
            f"false alarms: drop-off {fd:.2f} %, overhang {fo:.2f} %"
        )
    (a.out / "subset_summary.json").write_text(json.dumps({"seeds": a.seeds, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
