// File: core/nn/linear.cc
#include "core/nn/linear.h"

#include "core/nn/parallel.h"

namespace transeg::nn {

namespace {
// Below this many rows per thread the second GEMM's packing of W costs more
// than the split saves.
constexpr int64_t kMinRowsPerThread = 32;
}  // namespace

void Linear(const RowMatrix& x, const LinearWeights& w, int num_threads,
            RowMatrix* y) {
  y->resize(x.rows(), w.weight.rows());
  ParallelFor(x.rows(), num_threads, kMinRowsPerThread,
              [&](int64_t begin, int64_t end) {
                auto out = y->middleRows(begin, end - begin);
                out.noalias() =
                    x.middleRows(begin, end - begin) * w.weight.transpose();
                out.rowwise() += w.bias.transpose();
              });
}

}  // namespace transeg::nn
