// File: tests/core/nn/linear_test.cc
#include "core/nn/linear.h"

#include "gtest/gtest.h"

namespace transeg::nn {
namespace {

TEST(LinearTest, MatchesDoubleReferenceOnEveryThreadCount) {
  const RowMatrix x = RowMatrix::Random(97, 40);
  LinearWeights w{RowMatrix::Random(24, 40), Vector::Random(24)};
  for (int threads : {1, 2, 3}) {
    RowMatrix y;
    Linear(x, w, threads, &y);
    ASSERT_EQ(y.rows(), 97);
    ASSERT_EQ(y.cols(), 24);
    for (int r = 0; r < 97; ++r) {
      for (int o = 0; o < 24; ++o) {
        double ref = w.bias[o];
        for (int i = 0; i < 40; ++i) ref += double{x(r, i)} * w.weight(o, i);
        EXPECT_NEAR(y(r, o), ref, 1e-5) << "row " << r << " out " << o;
      }
    }
  }
}

TEST(LinearTest, SingleRow) {
  const RowMatrix x = RowMatrix::Constant(1, 3, 2.0f);
  LinearWeights w{RowMatrix::Ones(2, 3), Vector::Constant(2, -1.0f)};
  RowMatrix y;
  Linear(x, w, 2, &y);
  EXPECT_FLOAT_EQ(y(0, 0), 5.0f);
  EXPECT_FLOAT_EQ(y(0, 1), 5.0f);
}

}  // namespace
}  // namespace transeg::nn
