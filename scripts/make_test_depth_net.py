"""Write a small random-weight convolutional depth network as ONNX (for the CNN cue's benchmark row).

No real weights can be downloaded here, so the benchmark's CNN row runs this network through
the real ONNX Runtime path (preprocessing, inference, floor alignment, evidence): it measures
the cue's cost and checks that a network whose output is not depth gives no evidence (the
floor alignment rejects it), not accuracy. Usage: python scripts/make_test_depth_net.py OUT.onnx
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.cues.cnn_helpers import conv_depth_net

if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "bench_out/testnet.onnx")
    out.parent.mkdir(parents=True, exist_ok=True)
    conv_depth_net(out, w=256, h=256, width=16, layers=4, seed=0)
    print(out)
