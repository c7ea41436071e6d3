// File: core/nn/linear.cc
#include "core/nn/linear.h"

#include "core/nn/parallel.h"

namespace transeg::nn {

namespace {
// Below this many rows per chunk, packing W again for the chunk's GEMM costs
// more than the split saves.
constexpr int64_t kMinRowsPerChunk = 64;
}  // namespace

void LinearInto(const Eigen::Ref<const RowMatrix>& x, const LinearWeights& w,
                Eigen::Ref<RowMatrix> y) {
  y.noalias() = x * w.weight.transpose();
  y.rowwise() += w.bias.transpose();
}

void Linear(const RowMatrix& x, const LinearWeights& w, int num_threads,
            RowMatrix* y) {
  y->resize(x.rows(), w.weight.rows());
  ParallelFor(x.rows(), num_threads, kMinRowsPerChunk,
              [&](int64_t begin, int64_t end) {
                LinearInto(x.middleRows(begin, end - begin), w,
                           y->middleRows(begin, end - begin));
              });
}

}  // namespace transeg::nn
