// File: core/nn/linear.h
//
// Fully connected layer (torch.nn.Linear) on Eigen's GEMM. With TRANSEG_NATIVE
// the GEMM uses the build machine's widest SIMD (AVX-512 on the development
// machine); docs/benchmarks.md has the throughput.
#ifndef TRANSEG_CORE_NN_LINEAR_H_
#define TRANSEG_CORE_NN_LINEAR_H_

#include "core/nn/matrix.h"

namespace transeg::nn {

// y = x W^T + b for x [rows, in], W [out, in], b [out], on the calling
// thread. `y` is a caller-sized [rows, out] block (e.g. middleRows of a
// larger matrix) that must not alias `x`. Preconditions (checked by the
// weight loader, not here): x.cols() == W.cols(), b.size() == W.rows().
void LinearInto(const Eigen::Ref<const RowMatrix>& x, const LinearWeights& w,
                Eigen::Ref<RowMatrix> y);

// LinearInto with y resized to [rows, out] and the rows split over
// `num_threads` threads.
void Linear(const RowMatrix& x, const LinearWeights& w, int num_threads,
            RowMatrix* y);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_LINEAR_H_
