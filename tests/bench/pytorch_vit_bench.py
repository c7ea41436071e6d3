#!/usr/bin/python3
"""PyTorch reference timings for docs/benchmarks.md (the C++ side is vit_bench).

Runs the DINO ViT of tests/testdata/vit/make_fixtures.py (written from
dino.md §1) with Debian's PyTorch on one frame, the same computation as
VitModel::Forward: get_intermediate_layers(x, n=1), i.e. all blocks and the
final norm. Weights are the fixtures' deterministic ones (values do not change
the time). Run from the repository root, as docs/benchmarks.md says:

    env -u OPENBLAS_CORETYPE OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 \
        /usr/bin/python3 tests/bench/pytorch_vit_bench.py [--sides 224 480] [--reps 5]
"""
import argparse
import os
import resource
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testdata", "vit"))
import make_fixtures  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--arch", default="vit_small8", choices=["vit_tiny8", "vit_small8", "vit_small16"])
    parser.add_argument("--sides", type=int, nargs="+", default=[224, 480])
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE')}")
    model, _ = make_fixtures.build(args.arch)
    for side in args.sides:
        x = torch.randn(1, 3, side, side)
        times = []
        with torch.no_grad():
            model.get_intermediate_layers(x, n=1)  # warm-up
            for _ in range(args.reps):
                t0 = time.perf_counter()
                model.get_intermediate_layers(x, n=1)
                times.append(time.perf_counter() - t0)
        rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{args.arch} {side}x{side}: median {statistics.median(times) * 1e3:.0f} ms, "
              f"min {min(times) * 1e3:.0f} ms over {args.reps} runs; peak RSS so far {rss_mb:.0f} MB")


if __name__ == "__main__":
    main()
