// File: core/nn/linear.h
//
// Fully connected layer (torch.nn.Linear) on Eigen's GEMM. With TRANSEG_NATIVE
// the GEMM uses the build machine's widest SIMD (AVX-512 on the development
// machine); docs/benchmarks.md has the throughput.
#ifndef TRANSEG_CORE_NN_LINEAR_H_
#define TRANSEG_CORE_NN_LINEAR_H_

#include "core/nn/matrix.h"

namespace transeg::nn {

// y = x W^T + b for x [rows, in], W [out, in], b [out]; y is resized to
// [rows, out]. Rows are split over `num_threads` threads. Preconditions
// (checked by the weight loader, not here): x.cols() == W.cols() and
// b.size() == W.rows(). `y` must not alias `x`.
void Linear(const RowMatrix& x, const LinearWeights& w, int num_threads,
            RowMatrix* y);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_LINEAR_H_
