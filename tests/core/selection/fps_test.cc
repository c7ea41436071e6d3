// File: tests/core/selection/fps_test.cc
//
// FarthestPointSampling against a brute-force reference that evaluates eq. 3
// literally (double precision, every distance from scratch, N x N allowed
// here because N is small).
#include "core/selection/fps.h"

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/selection/random_pool.h"

namespace transeg::selection {
namespace {

using ::testing::HasSubstr;

// eq. 3 literally: argmax over i not in R_A of min_j ||x_i - x_j|| + lambda *
// E(i), scanning i upwards and keeping the first maximum (lowest index).
std::vector<int> BruteForce(const nn::RowMatrix& x, const std::vector<float>& e,
                            double lambda, int first, int budget) {
  const int n = static_cast<int>(x.rows());
  std::vector<int> picks = {first};
  std::vector<bool> in(n, false);
  in[first] = true;
  while (static_cast<int>(picks.size()) < budget) {
    double best = -std::numeric_limits<double>::infinity();
    int arg = -1;
    for (int i = 0; i < n; ++i) {
      if (in[i]) continue;
      double m = std::numeric_limits<double>::infinity();
      for (int j : picks) {
        m = std::min(
            m, (x.row(i).cast<double>() - x.row(j).cast<double>()).norm());
      }
      const double s = m + lambda * (e.empty() ? 0.0 : e[i]);
      if (s > best) {
        best = s;
        arg = i;
      }
    }
    picks.push_back(arg);
    in[arg] = true;
  }
  return picks;
}

std::vector<int> Indices(const std::vector<Pick>& picks) {
  std::vector<int> out;
  for (const Pick& p : picks) out.push_back(p.index);
  return out;
}

TEST(FpsTest, DiversityMatchesBruteForceOverSeeds) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const nn::RowMatrix x = RandomPool(60, 7, seed);
    for (int threads : {1, 3}) {
      FpsOptions options;
      options.first = static_cast<int>(seed % 5);
      options.num_threads = threads;
      auto picks = FarthestPointSampling(x, {}, 20, options);
      ASSERT_TRUE(picks.ok()) << picks.status();
      EXPECT_EQ(Indices(*picks), BruteForce(x, {}, 0.0, options.first, 20))
          << "seed " << seed << " threads " << threads;
    }
  }
}

TEST(FpsTest, UncertaintyMatchesBruteForceOverSeeds) {
  for (unsigned seed = 11; seed <= 16; ++seed) {
    const nn::RowMatrix x = RandomPool(50, 5, seed);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<float> e(50);
    for (float& v : e) v = u(rng);
    for (double lambda : {0.5, 3.0, 1000.0}) {
      FpsOptions options;
      options.lambda = lambda;
      options.num_threads = 2;
      auto picks = FarthestPointSampling(x, e, 25, options);
      ASSERT_TRUE(picks.ok()) << picks.status();
      EXPECT_EQ(Indices(*picks), BruteForce(x, e, lambda, 0, 25))
          << "seed " << seed << " lambda " << lambda;
    }
  }
}

TEST(FpsTest, ScoresAreTheMaximisedQuantity) {
  const nn::RowMatrix x = RandomPool(40, 4, 3);
  std::vector<float> e(40);
  for (int i = 0; i < 40; ++i) e[i] = 0.01f * static_cast<float>(i % 7);
  FpsOptions options;
  options.lambda = 2.0;
  auto picks = FarthestPointSampling(x, e, 10, options);
  ASSERT_TRUE(picks.ok()) << picks.status();
  EXPECT_EQ((*picks)[0].score, 0.0);
  for (size_t k = 1; k < picks->size(); ++k) {
    const Pick& p = (*picks)[k];
    double m = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < k; ++j) {
      m = std::min(
          m, (x.row(p.index) - x.row((*picks)[j].index)).cast<double>().norm());
    }
    EXPECT_NEAR(p.diversity, m, 1e-5 * m);
    EXPECT_DOUBLE_EQ(p.uncertainty, e[p.index]);
    EXPECT_NEAR(p.score, p.diversity + 2.0 * e[p.index], 1e-9);
  }
}

TEST(FpsTest, TiesGoToTheLowestIndex) {
  // Integer points on a line and a square: distances are exact in float, so
  // ties are real ties. From 0, frames 1..4 (unit square corners and
  // duplicates) tie in places; the reference breaks ties the same way.
  nn::RowMatrix x(8, 2);
  x << 0, 0, 1, 0, 0, 1, 1, 1, 1, 0, 0, 1, 1, 1, 0, 0;
  auto picks = FarthestPointSampling(x, {}, 8, {});
  ASSERT_TRUE(picks.ok()) << picks.status();
  EXPECT_EQ(Indices(*picks), BruteForce(x, {}, 0.0, 0, 8));
  // From 0: the farthest is corner (1,1) at rows 3 and 6: row 3 wins.
  EXPECT_EQ((*picks)[1].index, 3);
  // Then (1,0) rows 1,4 and (0,1) rows 2,5 tie at distance 1: row 1 wins.
  EXPECT_EQ((*picks)[2].index, 1);
  // Every remaining candidate ties at equal uncertainty in a constant pool.
  nn::RowMatrix same = nn::RowMatrix::Constant(5, 3, 2.0f);
  auto flat = FarthestPointSampling(same, {}, 5, {});
  ASSERT_TRUE(flat.ok());
  EXPECT_THAT(Indices(*flat), ::testing::ElementsAre(0, 1, 2, 3, 4));
}

TEST(FpsTest, ThreadCountDoesNotChangeThePicks) {
  // Large enough for ParallelFor to split rows over threads (chunks >= 4096).
  const nn::RowMatrix x = RandomPool(20000, 8, 4);
  std::vector<float> e(20000);
  for (int i = 0; i < 20000; ++i) e[i] = 0.001f * static_cast<float>(i % 13);
  FpsOptions one;
  one.lambda = 10.0;
  FpsOptions four = one;
  four.num_threads = 4;
  auto a = FarthestPointSampling(x, e, 40, one);
  auto b = FarthestPointSampling(x, e, 40, four);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(Indices(*a), Indices(*b));
  for (size_t k = 0; k < a->size(); ++k) {
    EXPECT_EQ((*a)[k].score, (*b)[k].score);
  }
}

TEST(FpsTest, ClusteredPoolMatchesBruteForce) {
  // Tight clusters far apart: the triangle-inequality skip is taken for most
  // rows, and must not change the picks.
  std::mt19937 rng(5);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  nn::RowMatrix x(120, 6);
  for (int i = 0; i < 120; ++i) {
    for (int j = 0; j < 6; ++j) {
      x(i, j) = 50.0f * static_cast<float>((i % 6) == j) + 0.3f * gauss(rng);
    }
  }
  auto picks = FarthestPointSampling(x, {}, 40, {});
  ASSERT_TRUE(picks.ok());
  EXPECT_EQ(Indices(*picks), BruteForce(x, {}, 0.0, 0, 40));
}

TEST(FpsTest, ContinuesFromASelectedSet) {
  const nn::RowMatrix x = RandomPool(30, 3, 9);
  auto full = FarthestPointSampling(x, {}, 12, {});
  ASSERT_TRUE(full.ok());
  FpsOptions options;
  const std::vector<int> all = Indices(*full);
  options.selected.assign(all.begin(), all.begin() + 5);
  auto resumed = FarthestPointSampling(x, {}, 12, options);
  ASSERT_TRUE(resumed.ok());
  EXPECT_EQ(Indices(*resumed), all);
}

TEST(FpsTest, BudgetEqualToPoolPicksEveryFrameOnce) {
  const nn::RowMatrix x = RandomPool(9, 2, 2);
  auto picks = FarthestPointSampling(x, {}, 9, {});
  ASSERT_TRUE(picks.ok());
  std::vector<int> sorted = Indices(*picks);
  std::sort(sorted.begin(), sorted.end());
  EXPECT_THAT(sorted, ::testing::ElementsAre(0, 1, 2, 3, 4, 5, 6, 7, 8));
}

TEST(FpsTest, BadInputsAreInvalidArgumentNamingWhat) {
  nn::RowMatrix x = RandomPool(10, 3, 1);
  auto too_big = FarthestPointSampling(x, {}, 11, {});
  EXPECT_EQ(too_big.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(too_big.status().message(), HasSubstr("budget 11"));
  EXPECT_EQ(FarthestPointSampling(x, {}, 0, {}).status().code(),
            absl::StatusCode::kInvalidArgument);

  nn::RowMatrix bad = x;
  bad(4, 2) = std::numeric_limits<float>::quiet_NaN();
  auto nan = FarthestPointSampling(bad, {}, 3, {});
  EXPECT_EQ(nan.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(nan.status().message(), HasSubstr("frame 4"));
  bad(4, 2) = std::numeric_limits<float>::infinity();
  EXPECT_THAT(FarthestPointSampling(bad, {}, 3, {}).status().message(),
              HasSubstr("dimension 2"));

  std::vector<float> e(9, 0.0f);
  auto short_e = FarthestPointSampling(x, e, 3, {});
  EXPECT_THAT(short_e.status().message(), HasSubstr("9 uncertainty values"));
  e.push_back(std::numeric_limits<float>::infinity());
  EXPECT_THAT(FarthestPointSampling(x, e, 3, {}).status().message(),
              HasSubstr("uncertainty of frame 9"));

  FpsOptions options;
  options.first = 10;
  EXPECT_THAT(FarthestPointSampling(x, {}, 3, options).status().message(),
              HasSubstr("first pick 10"));
  options = {};
  options.lambda = -1.0;
  EXPECT_THAT(FarthestPointSampling(x, {}, 3, options).status().message(),
              HasSubstr("lambda"));
  options = {};
  options.selected = {1, 1};
  EXPECT_THAT(FarthestPointSampling(x, {}, 3, options).status().message(),
              HasSubstr("twice"));

  auto ragged = StackDescriptors(
      {nn::Vector::Zero(4), nn::Vector::Zero(4), nn::Vector::Zero(5)});
  EXPECT_EQ(ragged.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(ragged.status().message(), HasSubstr("frame 2 has 5 dims"));
  EXPECT_EQ(StackDescriptors({}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::selection
