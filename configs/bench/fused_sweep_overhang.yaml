# configs/bench/fused_multibaseline.yaml (the default, ground-truth poses) with the sweep's overhang evidence
# (cues/sweep_surfaces.py: slope / standing / see-through tests) weighted in at 0.5, as the overhang work chose on
# train in session 4. Not the default: its overhang false alarms in furniture rooms (BENCHMARKS.md top section).
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: multibaseline_sweep, weight: {dropoff: 1.0, overhang: 0.5}}  # the sweep's overhang evidence on
  - {cue: expected_flow, enabled: false, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: flow_discontinuity, weight: {dropoff: 0.5, overhang: 1.0}}
