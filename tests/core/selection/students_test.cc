// File: tests/core/selection/students_test.cc
#include "core/selection/students.h"

#include <cmath>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/selection/random_pool.h"

namespace transeg::selection {
namespace {

using ::testing::HasSubstr;

features::FeatureMap RandomMap(int patches, int dim, std::mt19937& rng) {
  std::normal_distribution<float> g(0.0f, 1.0f);
  features::FeatureMap m;
  m.grid_h = 1;
  m.grid_w = patches;
  m.patch_size = 8;
  m.patches.resize(patches, dim);
  for (int i = 0; i < patches * dim; ++i) m.patches.data()[i] = g(rng);
  return m;
}

TEST(DepthStudentTest, RecoversALinearTargetAndFlagsTheOddFrame) {
  std::mt19937 rng(1);
  const int dim = 6;
  nn::Vector w(dim);
  w << 0.05f, -0.03f, 0.02f, 0.04f, -0.01f, 0.03f;
  std::vector<features::FeatureMap> maps;
  std::vector<nn::Vector> targets;
  for (int i = 0; i < 10; ++i) {
    maps.push_back(RandomMap(30, dim, rng));
    nn::Vector t = (maps.back().patches * w).array() + 0.5f;
    if (i == 7) t = (0.5f - t.array()).abs();  // Another relation.
    targets.push_back(t);
  }
  auto student = DepthStudent::Create(maps, targets, {.ridge = 1e-6});
  ASSERT_TRUE(student.ok()) << student.status();
  const std::vector<int> labelled = {0, 1, 2};
  auto e = (*student)->TrainAndScore(labelled);
  ASSERT_TRUE(e.ok()) << e.status();
  ASSERT_EQ(e->size(), 10u);
  for (int i = 0; i < 10; ++i) {
    if (i == 7) continue;
    EXPECT_LT((*e)[i], 1e-4) << "frame " << i;
  }
  // |log(1+a) - log(1+b)| for targets ~0.5 vs ~0.05: about 0.3.
  EXPECT_GT((*e)[7], 0.1);
  // Reference value for frame 7 from the known solution w.
  const nn::Vector ds =
      ((maps[7].patches * w).array() + 0.5f).cwiseMax(0.0f).cwiseMin(1.0f);
  double ref = 0.0;
  for (int p = 0; p < 30; ++p) {
    ref += std::abs(std::log1p(ds(p)) - std::log1p(targets[7](p)));
  }
  EXPECT_NEAR((*e)[7], ref / 30, 1e-4);
  const std::vector<int> bad = {10};
  EXPECT_THAT((*student)->TrainAndScore(bad).status().message(),
              HasSubstr("outside the pool"));
}

TEST(DepthStudentTest, BadInputs) {
  std::mt19937 rng(2);
  std::vector<features::FeatureMap> maps = {RandomMap(4, 3, rng),
                                            RandomMap(4, 2, rng)};
  std::vector<nn::Vector> targets = {nn::Vector::Zero(4), nn::Vector::Zero(4)};
  EXPECT_THAT(DepthStudent::Create(maps, targets, {}).status().message(),
              HasSubstr("frame 1"));
  EXPECT_EQ(DepthStudent::Create(maps, {}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(PseudoDepthTargetTest, AreaAveragedAndMinMaxNormalised) {
  cv::Mat d(4, 4, CV_32FC1);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 4; ++x)
      d.at<float>(y, x) = static_cast<float>(x + 4 * y);
  }
  auto t = PseudoDepthTarget(d, 2, 2);
  ASSERT_TRUE(t.ok());
  // Cell means 2.5, 4.5, 10.5, 12.5 -> (v - 2.5) / 10.
  EXPECT_FLOAT_EQ((*t)(0), 0.0f);
  EXPECT_FLOAT_EQ((*t)(1), 0.2f);
  EXPECT_FLOAT_EQ((*t)(3), 1.0f);
  EXPECT_EQ(PseudoDepthTarget(cv::Mat(), 2, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(LabelUncertaintyTest, EntropyAndMargin) {
  nn::RowMatrix p(3, 4);
  p << 1, 1, 1, 1,  // Uniform (unnormalised): entropy log 4, margin 1.
      0, 0, 0, 0,   // Void: left out.
      0, 2, 0, 0;   // Certain: 0 and 0.
  auto h = LabelUncertainty(p, LabelUncertaintyMeasure::kEntropy);
  ASSERT_TRUE(h.ok());
  EXPECT_NEAR(*h, std::log(4.0) / 2, 1e-9);
  auto m = LabelUncertainty(p, LabelUncertaintyMeasure::kMargin);
  ASSERT_TRUE(m.ok());
  EXPECT_NEAR(*m, 0.5, 1e-9);
  nn::RowMatrix q(1, 3);
  q << 0.6f, 0.3f, 0.1f;
  EXPECT_NEAR(*LabelUncertainty(q, LabelUncertaintyMeasure::kMargin), 0.7,
              1e-6);
  EXPECT_EQ(LabelUncertainty(nn::RowMatrix::Zero(2, 3),
                             LabelUncertaintyMeasure::kEntropy)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  q(0, 1) = -0.1f;
  EXPECT_THAT(
      LabelUncertainty(q, LabelUncertaintyMeasure::kEntropy).status().message(),
      HasSubstr("row 0"));
}

// Returns a fixed E and records R_A at each call.
class FixedStudent : public Student {
 public:
  explicit FixedStudent(std::vector<float> e) : e_(std::move(e)) {}
  absl::StatusOr<std::vector<float>> TrainAndScore(
      absl::Span<const int> labelled) override {
    calls.emplace_back(labelled.begin(), labelled.end());
    return e_;
  }
  std::vector<std::vector<int>> calls;

 private:
  std::vector<float> e_;
};

TEST(SelectInRoundsTest, RoundsRetrainOnRAAndApplyEq3) {
  const nn::RowMatrix x = RandomPool(80, 4, 3);
  std::vector<float> e(80);
  for (int i = 0; i < 80; ++i) e[i] = static_cast<float>((i * 37) % 11);
  FixedStudent student(e);
  RoundsOptions options;
  options.schedule = {5, 10, 20};
  options.lambda = 0.3;
  auto r = SelectInRounds(x, &student, options);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->picks.size(), 20u);
  ASSERT_EQ(student.calls.size(), 2u);
  EXPECT_EQ(student.calls[0].size(), 5u);
  EXPECT_EQ(student.calls[1].size(), 10u);
  // Round 0 is pure FPS; round 1 is eq. 3 continued from R_A.
  auto r0 = FarthestPointSampling(x, {}, 5, {});
  ASSERT_TRUE(r0.ok());
  FpsOptions fps;
  fps.lambda = 0.3;
  for (const Pick& p : *r0) fps.selected.push_back(p.index);
  auto r1 = FarthestPointSampling(x, e, 10, fps);
  ASSERT_TRUE(r1.ok());
  for (int k = 0; k < 10; ++k) EXPECT_EQ(r->picks[k].index, (*r1)[k].index);
  for (int k = 0; k < 10; ++k) EXPECT_EQ(student.calls[1][k], (*r1)[k].index);
  // Without a student: one FPS to the last budget.
  auto plain = SelectInRounds(x, nullptr, options);
  auto fps20 = FarthestPointSampling(x, {}, 20, {});
  ASSERT_TRUE(plain.ok() && fps20.ok());
  for (int k = 0; k < 20; ++k) {
    EXPECT_EQ(plain->picks[k].index, (*fps20)[k].index);
  }
  options.schedule = {5, 5};
  EXPECT_THAT(SelectInRounds(x, &student, options).status().message(),
              HasSubstr("must increase"));
}

}  // namespace
}  // namespace transeg::selection
