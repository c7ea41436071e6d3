#!/usr/bin/python3
"""PyTorch reference timings for docs/benchmarks.md, interleaved with the C++.

Runs the DINO ViT of tests/testdata/vit/make_fixtures.py (written from
dino.md §1), or with --arch dinov2_s14[_reg] the DINOv2 ViT-S/14 of
make_dinov2_fixtures.py, with Debian's PyTorch on one frame, the same
computation as VitModel::Forward: get_intermediate_layers(x, n=1)
(forward_features for DINOv2), i.e. all blocks and the final norm. Weights are the fixtures' deterministic ones (values do not change
the time). With --cxx, each PyTorch repetition is followed by one run of the
C++ benchmark (vit_bench, BM_VitForward at the same size, 1 and 2 threads), so
both see the same machine load, and the medians and ratios are printed.
Run from the repository root, as docs/benchmarks.md says (LD_LIBRARY_PATH
selects OpenBLAS where the libblas.so.3 alternative is the reference BLAS):

    env -u OPENBLAS_CORETYPE OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 \
        LD_LIBRARY_PATH=/usr/lib/x86_64-linux-gnu/openblas-pthread \
        /usr/bin/python3 tests/bench/pytorch_vit_bench.py --sides 224 480 --reps 5 \
        --cxx build-vit/tests/bench/vit_bench
(add --sgemm to compare OpenBLAS's sgemm, through torch.mm, with Eigen's.)
"""
import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testdata", "vit"))
import make_fixtures  # noqa: E402
import make_dinov2_fixtures  # noqa: E402


def run_cxx(binary, arch, side, threads):
    """One BM_VitForward (BM_Dinov2Forward) run in a fresh process: (wall s, process CPU s, peak RSS MB)."""
    if arch in DINOV2:
        registers = make_dinov2_fixtures.ARCHS[arch][4]
        name = f"BM_Dinov2Forward/registers:{registers}/side:{side}/threads:{threads}/process_time/real_time"
    else:
        dim, _, patch, _, _ = make_fixtures.ARCHS[arch]
        name = f"BM_VitForward/dim:{dim}/patch:{patch}/side:{side}/threads:{threads}/process_time/real_time"
    out = subprocess.run([binary, f"--benchmark_filter=^{name}$", "--benchmark_min_time=0.01",
                          "--benchmark_format=json"], check=True, capture_output=True, text=True).stdout
    run = json.loads(out)["benchmarks"][0]
    assert run["time_unit"] == "ms", run["time_unit"]
    return run["real_time"] / 1e3, run["cpu_time"] / 1e3, run["peak_rss_MB"]


def run_cxx_sgemm(binary, m, threads):
    """One BM_Sgemm run (y[m, 1536] = x[m, 384] W^T, Eigen): GFLOP/s."""
    name = f"BM_Sgemm/{m}/{threads}/real_time"
    out = subprocess.run([binary, f"--benchmark_filter=^{name}$", "--benchmark_min_time=0.2",
                          "--benchmark_format=json"], check=True, capture_output=True, text=True).stdout
    return json.loads(out)["benchmarks"][0]["GFLOP/s"]


def sgemm(binary, reps):
    """OpenBLAS sgemm through torch.mm against Eigen's (BM_Sgemm), interleaved."""
    for m in (785, 3601):
        x, w = torch.randn(m, 384), torch.randn(1536, 384)
        for threads in (1, 2):
            torch.set_num_threads(threads)
            blas, eigen = [], []
            for _ in range(reps):
                torch.mm(x, w.t())
                t0, n = time.perf_counter(), 0
                while time.perf_counter() - t0 < 0.2:
                    torch.mm(x, w.t())
                    n += 1
                blas.append(2.0 * m * 384 * 1536 * n / (time.perf_counter() - t0) / 1e9)
                if binary:
                    eigen.append(run_cxx_sgemm(binary, m, threads))
            line = f"sgemm {m}x384 * 384x1536, {threads} thread(s): OpenBLAS (torch.mm) median " \
                   f"{statistics.median(blas):.0f} GFLOP/s"
            if eigen:
                line += f", Eigen (BM_Sgemm) median {statistics.median(eigen):.0f} GFLOP/s"
            print(line + f"; load {os.getloadavg()[0]:.1f}")
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "2")))


# DINOv2 ViT-S/14 of make_dinov2_fixtures.py (official module semantics,
# hub settings); timed through forward_features.
DINOV2 = ("dinov2_s14", "dinov2_s14_reg")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--arch", default="vit_small8",
                        choices=["vit_tiny8", "vit_small8", "vit_small16", *DINOV2])
    parser.add_argument("--sides", type=int, nargs="*", default=[224, 480])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--cxx", help="path of vit_bench to interleave with (optional)")
    parser.add_argument("--sgemm", action="store_true", help="compare sgemm rates first")
    args = parser.parse_args()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE')}, "
          f"load {os.getloadavg()[0]:.1f}")
    if args.sgemm:
        sgemm(args.cxx, args.reps)
    if args.arch in DINOV2:
        model, _ = make_dinov2_fixtures.build(args.arch)
        forward = model.forward_features
    else:
        model, _ = make_fixtures.build(args.arch)
        forward = lambda x: model.get_intermediate_layers(x, n=1)  # noqa: E731
    for side in args.sides:
        x = torch.randn(1, 3, side, side)
        times, cpu, cxx = [], [], {1: [], 2: []}
        with torch.no_grad():
            forward(x)  # warm-up
            for _ in range(args.reps):
                t0, c0 = time.perf_counter(), time.process_time()
                forward(x)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
                if args.cxx:
                    for threads in (1, 2):
                        cxx[threads].append(run_cxx(args.cxx, args.arch, side, threads))
        rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        torch_median, torch_cpu = statistics.median(times), statistics.median(cpu)
        print(f"{args.arch} {side}x{side}: PyTorch median {torch_median * 1e3:.0f} ms wall "
              f"(min {min(times) * 1e3:.0f}, {args.reps} runs), {torch_cpu * 1e3:.0f} ms CPU, "
              f"peak RSS so far {rss_mb:.0f} MB; load {os.getloadavg()[0]:.1f}")
        for threads, runs in cxx.items():
            if not runs:
                continue
            median = statistics.median(t for t, _, _ in runs)
            median_cpu = statistics.median(c for _, c, _ in runs)
            print(f"  C++ {threads} thread(s): median {median * 1e3:.0f} ms wall "
                  f"(min {min(t for t, _, _ in runs) * 1e3:.0f}), ratio {median / torch_median:.3f}; "
                  f"{median_cpu * 1e3:.0f} ms CPU, ratio {median_cpu / torch_cpu:.3f}; "
                  f"peak RSS {max(r for _, _, r in runs):.0f} MB")


if __name__ == "__main__":
    main()
