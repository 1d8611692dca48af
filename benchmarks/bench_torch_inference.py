"""PyTorch CPU inference time of the bundled strawberry detectors at 416 x 416.

Prints ms per image (network forward only, batch 1, random weights: the time does not depend
on their values) for yolov4-tiny-strawberry and yolov4-strawberry, the thread count used, and
the ratio tiny / full measured in the same process, to compare against ONNX Runtime later.

    python benchmarks/bench_torch_inference.py [--threads 1] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from strawpick.models.darknet import Darknet
from strawpick.models.zoo import cfg_path


def time_model(name: str, repeats: int, warmup: int = 1) -> float:
    """Median ms per 416 x 416 image over ``repeats`` timed forwards."""
    torch.manual_seed(0)
    model = Darknet.from_file(str(cfg_path(name))).eval()
    x = torch.rand(1, 3, model.net.height, model.net.width)
    times = []
    with torch.inference_mode():
        for i in range(warmup + repeats):
            start = time.perf_counter()
            model(x)
            if i >= warmup:
                times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, CPU, {torch.get_num_threads()} thread(s), batch 1, 416x416")
    tiny = time_model("yolov4-tiny-strawberry", args.repeats)
    print(f"yolov4-tiny-strawberry: {tiny:8.1f} ms/image")
    full = time_model("yolov4-strawberry", args.repeats)
    print(f"yolov4-strawberry:      {full:8.1f} ms/image")
    print(f"ratio tiny / full: {tiny / full:.3f} (tiny is {full / tiny:.1f}x faster)")


if __name__ == "__main__":
    main()
