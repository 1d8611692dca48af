"""ONNX Runtime against torch on the CPU, same model, same input, same thread count.

For each bundled cfg at 416 (random weights), the median latency of the network forward pass
(raw [yolo] heads, batch 1) in torch (``torch.set_num_threads(T)``, inference mode) and in ONNX
Runtime (``intra_op_num_threads = T``, full graph optimisation), and the ratio torch / ORT
(> 1: ONNX Runtime is faster).

    .venv/bin/python benchmarks/bench_onnx_vs_torch.py [--threads 2] [--runs 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from bench_perception import export_models  # same folder; run as a script

from strawpick.models.darknet import Darknet
from strawpick.models.zoo import resolve_cfg
from strawpick.runtime.detector import make_session


def median_ms(fn, runs: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--size", type=int, default=416)
    parser.add_argument("--models", default="yolov4-tiny-strawberry,yolov4-strawberry")
    args = parser.parse_args()
    paths = export_models(args.size)
    torch.set_num_threads(args.threads)
    x = np.random.default_rng(0).random((1, 3, args.size, args.size), dtype=np.float32)
    print(
        f"{'model':<24} {'torch ms':>9} {'ORT ms':>8} {'torch/ORT':>10}  ({args.threads} threads)"
    )
    for name in args.models.split(","):
        torch.manual_seed(0)
        model = Darknet.from_file(str(resolve_cfg(name))).eval()
        xt = torch.from_numpy(x)

        def run_torch(model=model, xt=xt) -> None:
            with torch.inference_mode():
                model(xt)

        session = make_session(paths[name], args.threads, "all", "cpu")
        feed = {session.get_inputs()[0].name: x}
        t_torch = median_ms(run_torch, args.runs)
        t_ort = median_ms(lambda s=session, f=feed: s.run(None, f), args.runs)
        print(f"{name:<24} {t_torch:>9.1f} {t_ort:>8.1f} {t_torch / t_ort:>9.2f}x")


if __name__ == "__main__":
    main()
