// File: tests/core/propagation/propagation_kernel_test.cc
#include "core/propagation/propagation_kernel.h"

#include <cmath>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/propagation/dense_reference.h"

namespace transeg::propagation {
namespace {

using ::testing::HasSubstr;

// Random L2-normalised features [n, dim].
nn::RowMatrix RandomFeatures(std::mt19937& rng, int n, int dim) {
  std::normal_distribution<float> normal;
  nn::RowMatrix f(n, dim);
  for (Eigen::Index i = 0; i < f.size(); ++i) f.data()[i] = normal(rng);
  return L2NormalizeRows(f);
}

// Random soft labels [n, c], rows summing to 1.
nn::RowMatrix RandomSoft(std::mt19937& rng, int n, int c) {
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  nn::RowMatrix s(n, c);
  for (Eigen::Index i = 0; i < s.size(); ++i) s.data()[i] = uniform(rng);
  for (Eigen::Index i = 0; i < n; ++i) s.row(i) /= s.row(i).sum();
  return s;
}

struct Case {
  int grid_h, grid_w, dim, contexts, classes, topk, neighborhood, threads;
};

class WindowedVsDenseTest : public ::testing::TestWithParam<Case> {};

TEST_P(WindowedVsDenseTest, SameSoftLabelsAndLabels) {
  const Case c = GetParam();
  std::mt19937 rng(1234 + c.grid_h * 31 + c.contexts);
  const int n = c.grid_h * c.grid_w;
  std::vector<ContextFrame> frames(c.contexts);
  std::vector<const ContextFrame*> context;
  for (ContextFrame& f : frames) {
    f.features = RandomFeatures(rng, n, c.dim);
    f.soft = RandomSoft(rng, n, c.classes);
    context.push_back(&f);
  }
  const nn::RowMatrix target = RandomFeatures(rng, n, c.dim);
  PropagationOptions options;
  options.topk = c.topk;
  options.neighborhood = c.neighborhood;
  options.num_threads = c.threads;
  absl::StatusOr<nn::RowMatrix> windowed =
      PropagateSoftLabels(target, c.grid_h, c.grid_w, context, options);
  ASSERT_TRUE(windowed.ok()) << windowed.status();
  const nn::RowMatrix dense = testing::DenseLabelPropagation(
      target, c.grid_h, c.grid_w, context, c.topk, c.neighborhood, 0.1f);
  ASSERT_EQ(windowed->rows(), n);
  // Same sources and weights; only the float summation order differs.
  EXPECT_LT((*windowed - dense).cwiseAbs().maxCoeff(), 1e-5f);

  std::vector<int> ids;
  for (int k = 0; k < c.classes; ++k) ids.push_back(3 * k + 1);
  const int patch = 8;
  const cv::Size out_size(c.grid_w * patch + 6, c.grid_h * patch - 3);
  const cv::Mat a = DecodeSoftLabels(*windowed, c.grid_h, c.grid_w, patch,
                                     out_size, ids, c.threads);
  const cv::Mat b =
      DecodeSoftLabels(dense, c.grid_h, c.grid_w, patch, out_size, ids, 1);
  const double agree =
      1.0 - static_cast<double>(cv::countNonZero(a != b)) / a.total();
  EXPECT_GE(agree, 0.995);
}

INSTANTIATE_TEST_SUITE_P(
    Grids, WindowedVsDenseTest,
    ::testing::Values(
        // DINO's parameters on a grid wider than the window.
        Case{30, 40, 32, 8, 3, 5, 12, 2},
        // Window larger than the grid in one direction, one context frame.
        Case{9, 33, 16, 1, 2, 5, 12, 1},
        // Small window, many classes, top-1, tile-unaligned grid.
        Case{13, 19, 8, 4, 20, 1, 2, 3},
        // No window (neighborhood 0 = whole frame).
        Case{10, 12, 8, 3, 4, 7, 0, 2}));

// The kernel reuses its thread's tile buffers: a larger call in between
// leaves the next call's result unchanged bit for bit.
TEST(PropagateSoftLabelsTest, ReusedBuffersChangeNoResult) {
  std::mt19937 rng(77);
  auto make_context = [&](int n, int dim, int contexts) {
    std::vector<ContextFrame> frames(contexts);
    for (ContextFrame& f : frames) {
      f.features = RandomFeatures(rng, n, dim);
      f.soft = RandomSoft(rng, n, 3);
    }
    return frames;
  };
  auto pointers = [](const std::vector<ContextFrame>& frames) {
    std::vector<const ContextFrame*> context;
    for (const ContextFrame& f : frames) context.push_back(&f);
    return context;
  };
  const std::vector<ContextFrame> small = make_context(17 * 21, 8, 2);
  const nn::RowMatrix small_target = RandomFeatures(rng, 17 * 21, 8);
  const std::vector<ContextFrame> large = make_context(40 * 50, 16, 5);
  const nn::RowMatrix large_target = RandomFeatures(rng, 40 * 50, 16);
  const PropagationOptions options;
  absl::StatusOr<nn::RowMatrix> first =
      PropagateSoftLabels(small_target, 17, 21, pointers(small), options);
  ASSERT_TRUE(
      PropagateSoftLabels(large_target, 40, 50, pointers(large), options).ok());
  absl::StatusOr<nn::RowMatrix> again =
      PropagateSoftLabels(small_target, 17, 21, pointers(small), options);
  ASSERT_TRUE(first.ok() && again.ok());
  EXPECT_EQ((*first - *again).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(PropagateSoftLabelsTest, TiesWithTheKthValueSurvive) {
  // All sources identical: every similarity ties, so DINO keeps all of them
  // (aff < kth is false for each) and the result is the plain mean.
  const int h = 3, w = 4, n = h * w;
  ContextFrame frame;
  frame.features = nn::RowMatrix::Ones(n, 2) / std::sqrt(2.0f);
  frame.soft = nn::RowMatrix::Zero(n, 2);
  for (int i = 0; i < n; ++i) frame.soft(i, i < 3 ? 1 : 0) = 1.0f;
  PropagationOptions options;
  options.topk = 2;
  absl::StatusOr<nn::RowMatrix> out =
      PropagateSoftLabels(frame.features, h, w, {&frame}, options);
  ASSERT_TRUE(out.ok()) << out.status();
  for (int i = 0; i < n; ++i) EXPECT_NEAR((*out)(i, 1), 3.0f / n, 1e-6f);
}

TEST(PropagateSoftLabelsTest, RejectsBadInput) {
  ContextFrame frame;
  frame.features = nn::RowMatrix::Ones(6, 2);
  frame.soft = nn::RowMatrix::Ones(6, 1);
  PropagationOptions options;
  EXPECT_THAT(
      PropagateSoftLabels(frame.features, 2, 3, {}, options).status().message(),
      HasSubstr("empty context"));
  EXPECT_FALSE(
      PropagateSoftLabels(frame.features, 3, 3, {&frame}, options).ok());
  ContextFrame other = frame;
  other.features = nn::RowMatrix::Ones(6, 3);
  EXPECT_THAT(
      PropagateSoftLabels(frame.features, 2, 3, {&frame, &other}, options)
          .status()
          .message(),
      HasSubstr("context frame 1"));
  options.topk = 0;
  EXPECT_THAT(ValidatePropagationOptions(options).message(), HasSubstr("topk"));
  options = {};
  options.temperature = 0.0f;
  EXPECT_THAT(ValidatePropagationOptions(options).message(),
              HasSubstr("temperature"));
}

TEST(ResizeLabelsNearestTest, FollowsPilNearest) {
  // DAVIS 854 x 480 to the 104 x 60 grid: src = floor((x + 0.5) * 854 / 104).
  cv::Mat labels(480, 854, CV_8UC1);
  for (int y = 0; y < 480; ++y) {
    for (int x = 0; x < 854; ++x) {
      labels.at<uint8_t>(y, x) = static_cast<uint8_t>((x + 7 * y) % 251);
    }
  }
  const cv::Mat out = ResizeLabelsNearest(labels, cv::Size(104, 60));
  ASSERT_EQ(out.size(), cv::Size(104, 60));
  // x = 0 -> 4 (0.5 * 8.21), x = 103 -> 849, y = 0 -> 4, y = 59 -> 476.
  EXPECT_EQ(out.at<uint8_t>(0, 0), labels.at<uint8_t>(4, 4));
  EXPECT_EQ(out.at<uint8_t>(0, 103), labels.at<uint8_t>(4, 849));
  EXPECT_EQ(out.at<uint8_t>(59, 0), labels.at<uint8_t>(476, 4));
  EXPECT_EQ(out.at<uint8_t>(30, 50), labels.at<uint8_t>(244, 414));
}

TEST(OneHotTest, VoidIdsGetZeroRows) {
  cv::Mat grid = (cv::Mat_<uint8_t>(1, 4) << 0, 7, 255, 7);
  const nn::RowMatrix soft = OneHot(grid, {0, 7});
  ASSERT_EQ(soft.rows(), 4);
  ASSERT_EQ(soft.cols(), 2);
  EXPECT_EQ(soft(0, 0), 1.0f);
  EXPECT_EQ(soft(1, 1), 1.0f);
  EXPECT_EQ(soft.row(2).sum(), 0.0f);
  EXPECT_EQ(soft(3, 1), 1.0f);
}

// The decode steps written out plainly: the full upsampled [C, H, W] map
// (PyTorch bilinear, align_corners=False), norm_mask, argmax, PIL nearest.
cv::Mat DecodeReference(const nn::RowMatrix& soft, int gh, int gw, int p,
                        cv::Size out_size, const std::vector<int>& ids) {
  const int c_count = static_cast<int>(soft.cols());
  const int uh = gh * p, uw = gw * p;
  std::vector<std::vector<float>> up(c_count, std::vector<float>(uh * uw));
  for (int c = 0; c < c_count; ++c) {
    for (int y = 0; y < uh; ++y) {
      const float sy = std::max(0.0f, (y + 0.5f) / p - 0.5f);
      const int y0 = static_cast<int>(sy), y1 = std::min(y0 + 1, gh - 1);
      const float ly = sy - y0;
      for (int x = 0; x < uw; ++x) {
        const float sx = std::max(0.0f, (x + 0.5f) / p - 0.5f);
        const int x0 = static_cast<int>(sx), x1 = std::min(x0 + 1, gw - 1);
        const float lx = sx - x0;
        auto v = [&](int yy, int xx) { return soft(yy * gw + xx, c); };
        up[c][y * uw + x] = (1 - ly) * ((1 - lx) * v(y0, x0) + lx * v(y0, x1)) +
                            ly * ((1 - lx) * v(y1, x0) + lx * v(y1, x1));
      }
    }
    const float hi = *std::max_element(up[c].begin(), up[c].end());
    if (hi > 0) {
      const float lo = *std::min_element(up[c].begin(), up[c].end());
      for (float& v : up[c]) v = (v - lo) / (hi - lo);
    }
  }
  cv::Mat out(out_size, CV_8UC1);
  for (int y = 0; y < out_size.height; ++y) {
    const int sy = std::min(
        uh - 1, static_cast<int>(std::floor((y + 0.5) * uh / out_size.height)));
    for (int x = 0; x < out_size.width; ++x) {
      const int sx = std::min(
          uw - 1,
          static_cast<int>(std::floor((x + 0.5) * uw / out_size.width)));
      int best = 0;
      for (int c = 1; c < c_count; ++c) {
        if (up[c][sy * uw + sx] > up[best][sy * uw + sx]) best = c;
      }
      out.at<uint8_t>(y, x) = static_cast<uint8_t>(ids[best]);
    }
  }
  return out;
}

TEST(DecodeSoftLabelsTest, MatchesPlainUpsampleNormaliseArgmax) {
  std::mt19937 rng(7);
  const int gh = 7, gw = 13, p = 8;
  const nn::RowMatrix soft = RandomSoft(rng, gh * gw, 3);
  const std::vector<int> ids = {0, 4, 9};
  const cv::Size out_size(110, 53);
  const cv::Mat a = DecodeSoftLabels(soft, gh, gw, p, out_size, ids, 2);
  const cv::Mat b = DecodeReference(soft, gh, gw, p, out_size, ids);
  const double agree = 1.0 - cv::countNonZero(a != b) / double(a.total());
  EXPECT_GE(agree, 0.999);
}

TEST(DecodeSoftLabelsTest, OnlyGivenClassIdsAppear) {
  std::mt19937 rng(9);
  const nn::RowMatrix soft = RandomSoft(rng, 4 * 5, 2);
  const cv::Mat labels =
      DecodeSoftLabels(soft, 4, 5, 8, cv::Size(40, 32), {3, 17}, 1);
  for (int y = 0; y < labels.rows; ++y) {
    for (int x = 0; x < labels.cols; ++x) {
      const int v = labels.at<uint8_t>(y, x);
      EXPECT_TRUE(v == 3 || v == 17) << v;
    }
  }
}

TEST(MeanMaxProbabilityTest, AveragesRowMaxima) {
  nn::RowMatrix soft(2, 2);
  soft << 0.9f, 0.1f, 0.4f, 0.6f;
  EXPECT_NEAR(MeanMaxProbability(soft), 0.75f, 1e-6f);
}

}  // namespace
}  // namespace transeg::propagation
