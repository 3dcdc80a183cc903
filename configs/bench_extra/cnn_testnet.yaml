# CNN cue row with a test-built random-weight network (scripts/make_test_depth_net.py):
# exercises the ONNX Runtime path end to end and measures its cost; it is not a depth estimator.
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - cue: cnn_depth
    params:
      every_n_frames: 1
      model: {path: bench_out/testnet.onnx, kind: inverse_relative, input_size: [256, 256]}
