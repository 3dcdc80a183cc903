"""The default configuration on chosen **train** scenes under two input gates, scored by the bench
scorer: ``python3 -m tests.faults.gate_train --seeds 1004,1017 [--gates session3,current]``.

``session3`` is ``ImageQualityGate(**SESSION3_GATE)`` (mean grey < 25 refused as dark), ``current``
the default gate. Prints per scene the frames processed / refused and the scores, and the pooled
figures per gate (the table of BENCHMARKS.md, "Benchmark fidelity, session 4"). Refuses seeds
outside train: gate thresholds are chosen on train only.
"""

from __future__ import annotations

import argparse
import functools
import logging
import re
import sys
from pathlib import Path

from monohazard.io.validate import SESSION3_GATE, ImageQualityGate

GATES = {"session3": SESSION3_GATE, "current": {}}


def main(argv: list[str]) -> int:
    import cv2

    import monohazard.fusion.runner as runner
    from monohazard.bench.run import BENCH_CONFIGS, ConfigResult, default_cache, score_run
    from monohazard.config import load_config
    from monohazard.sim.suites import TRAIN_SEEDS, ensure_scene

    ap = argparse.ArgumentParser(prog="python3 -m tests.faults.gate_train")
    ap.add_argument("--seeds", required=True, help="comma-separated train seeds (1000-1063), or all")
    ap.add_argument("--gates", default="session3,current")
    ap.add_argument("--config", default="fused_multibaseline")
    ap.add_argument("--out", type=Path, default=Path("/tmp/gate_train"))
    ap.add_argument("--gate-only", action="store_true", help="only count each gate's refusals (no pipeline run)")
    a = ap.parse_args(argv)
    seeds = list(TRAIN_SEEDS) if a.seeds == "all" else [int(s) for s in a.seeds.split(",")]
    if any(s not in TRAIN_SEEDS for s in seeds):
        print("gate_train: train seeds only (1000-1063)", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    logging.disable(logging.WARNING)
    if a.gate_only:
        return _count_refusals(seeds, a.gates.split(","))
    loaded = load_config(BENCH_CONFIGS / f"{a.config}.yaml")
    real_gate = runner.ImageQualityGate
    try:
        for gate in a.gates.split(","):
            runner.ImageQualityGate = functools.partial(ImageQualityGate, **GATES[gate])  # type: ignore[misc]
            r = ConfigResult(name=gate)
            for seed in seeds:
                scene = ensure_scene("random", seed, default_cache())
                s, _ = score_run(scene, loaded, a.out / gate / str(seed))
                r.scenes.append(s)
                print(
                    f"{gate} {seed}: processed {s.frames_processed}, refused {s.frames_refused}; drop R "
                    f"{s.dropoff.recall} P {s.dropoff.precision} ({s.dropoff.positives} cells); false alarms "
                    f"{s.false_alarm_rate}",
                    flush=True,
                )
            (dr, dp, _), fa = r.micro("dropoff"), r.false_alarm()
            print(f"TOTAL {gate}: drop R {dr} P {dp}; false alarms (hazard-free) {fa}", flush=True)
    finally:
        runner.ImageQualityGate = real_gate  # type: ignore[misc]
    return 0


def _count_refusals(seeds: list[int], gates: list[str]) -> int:
    """Frames each gate refuses on the scenes' images alone, by reason."""
    from collections import Counter

    import cv2

    from monohazard.bench.run import default_cache
    from monohazard.io.validate import FrameRejectedError
    from monohazard.sim.suites import ensure_scene
    from tests.faults.scene import rows

    totals: Counter[str] = Counter()
    for seed in seeds:
        scene = ensure_scene("random", seed, default_cache())
        listing = rows(scene / "rgb.txt")
        per = {g: (ImageQualityGate(**GATES[g]), Counter[str]()) for g in gates}
        for k, (_stamp, rel) in enumerate(listing):
            gray = cv2.imread(str(scene / rel), cv2.IMREAD_GRAYSCALE)
            for gate, counts in per.values():
                try:
                    gate.check(k, gray, rel)
                except FrameRejectedError as exc:
                    counts[re.sub(r"frame \d+", "frame N", exc.reason.split(" (")[0])] += 1
        for g, (_gate, counts) in per.items():
            totals[g] += sum(counts.values())
        if len({tuple(sorted(c.items())) for _g, c in per.values()}) > 1:
            print(f"{seed} ({len(listing)} frames): " + "; ".join(f"{g} {dict(c)}" for g, (_x, c) in per.items()))
    print(f"frames refused over {len(seeds)} scenes: " + ", ".join(f"{g} {n}" for g, n in totals.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
