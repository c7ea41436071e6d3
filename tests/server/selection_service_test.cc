// Integration test of SelectFrames and GetAnnotationStatus: the real server
// on 127.0.0.1:0, real DAVIS frames uploaded through it, picks compared with
// core/selection run directly on the same bytes (the default PROPAGATION
// strategy against SelectPropagationKeyframes / AllocateBudget, eq. 2 and
// eq. 3 against SelectPerSequence / SelectGlobal), rounds with submitted
// masks, durability, cancellation and every bad input.

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_format.h"
#include "client/commands/local_selection.h"
#include "core/data/ontology.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/features/vit_feature_extractor.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/io/npy.h"
#include "core/sde/depth_network.h"
#include "core/selection/descriptors.h"
#include "core/selection/propagation_keyframes.h"
#include "core/selection/sequence_selection.h"
#include "core/selection/student_soft_labels.h"
#include "core/selection/students.h"
#include "core/store/sqlite_store.h"
#include "core/util/sha256.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/jobs/frame_selection.h"
#include "server/server.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAreArray;
using ::testing::HasSubstr;

const fs::path kMiniVit = "tests/testdata/vit/mini_dino.safetensors";
const fs::path kTinySde = "tests/testdata/sde/tiny_monodepth";

struct Uploaded {
  std::string id;
  std::vector<std::string> bytes;  // By index 0..n-1.
};

class SelectionServiceTest : public ServerFixture {
 protected:
  void SetUp() override { StartServer(); }

  void StartServerWithModels(const fs::path& model_dir,
                             bool with_metrics = false) {
    ServerOptions options;
    options.model_dir = model_dir;
    StartServer(options, with_metrics);
  }

  void Upload(const Uploaded& sequence) {
    UploadFrames(sequence.id, sequence.bytes);
  }

  // The first `count` frames of a DAVIS sequence, uploaded.
  Uploaded UploadDavis(const fs::path& data, const std::string& name,
                       int count) {
    Uploaded out{name, DavisFrames(data, name, count)};
    Upload(out);
    return out;
  }

  // Submits DAVIS ground truth of `indices` as annotations.
  void Annotate(const fs::path& data, const std::string& name,
                const std::vector<int64_t>& indices) {
    SubmitDavisMasks(data, name, name, indices);
  }

  // Runs SelectFrames to the end.
  grpc::Status Select(const v1::SelectRequest& request,
                      std::vector<v1::Pick>* picks) {
    grpc::ClientContext context;
    auto reader = labelling_->SelectFrames(&context, request);
    v1::Pick pick;
    while (reader->Read(&pick)) picks->push_back(pick);
    return reader->Finish();
  }

  v1::AnnotationStatus Status(const std::string& id) {
    grpc::ClientContext context;
    v1::AnnotationStatusRequest request;
    request.set_sequence_id(id);
    v1::AnnotationStatus status;
    grpc::Status s =
        labelling_->GetAnnotationStatus(&context, request, &status);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return status;
  }
};

v1::SelectRequest Request(const std::vector<std::string>& ids, int per,
                          int global) {
  v1::SelectRequest request;
  for (const std::string& id : ids) request.add_sequence_ids(id);
  request.set_budget_per_sequence(per);
  request.set_global_budget(global);
  return request;
}

// The same request for eq. 2 (farthest point sampling), named explicitly:
// the default strategy is PROPAGATION.
v1::SelectRequest DiversityRequest(const std::vector<std::string>& ids, int per,
                                   int global) {
  v1::SelectRequest request = Request(ids, per, global);
  request.set_strategy(v1::SELECTION_STRATEGY_DIVERSITY);
  return request;
}

// Core's descriptors of the uploaded bytes: a FrameDescriber over
// `extractor`, one block per sequence.
nn::RowMatrix CoreDescriptors(const std::vector<Uploaded>& pool,
                              const features::FeatureExtractor& extractor,
                              const selection::DescriptorOptions& options,
                              bool standardise_each) {
  auto describer =
      selection::CreateFrameDescriber(options, nullptr, &extractor);
  EXPECT_TRUE(describer.ok());
  std::vector<nn::RowMatrix> blocks;
  int rows = 0;
  for (const Uploaded& seq : pool) {
    std::vector<cv::Mat> frames;
    for (const std::string& b : seq.bytes)
      frames.push_back(*io::DecodeImage(b));
    auto phi = selection::DescribeFrames(**describer, frames, 2);
    EXPECT_TRUE(phi.ok()) << phi.status();
    if (standardise_each) {
      EXPECT_TRUE(selection::StandardisePerChannel(
                      (*describer)->cells_per_channel(), &*phi)
                      .ok());
    }
    rows += static_cast<int>(phi->rows());
    blocks.push_back(std::move(*phi));
  }
  nn::RowMatrix all(rows, blocks[0].cols());
  int offset = 0;
  for (const nn::RowMatrix& b : blocks) {
    all.middleRows(offset, b.rows()) = b;
    offset += static_cast<int>(b.rows());
  }
  if (!standardise_each) {
    EXPECT_TRUE(selection::StandardisePerChannel(
                    (*describer)->cells_per_channel(), &all)
                    .ok());
  }
  return all;
}

// The core selection flattened to (sequence, index, diversity, score) in
// pool order.
struct Expected {
  std::string sequence;
  int64_t index;
  double diversity;
  double score;
};

std::vector<Expected> Flatten(
    const std::vector<Uploaded>& pool,
    const std::vector<selection::SequenceSelection>& selected) {
  std::vector<std::pair<int, Expected>> ranked;
  for (size_t t = 0; t < selected.size(); ++t) {
    for (size_t k = 0; k < selected[t].picks.size(); ++k) {
      const selection::Pick& p = selected[t].picks[k];
      ranked.push_back({selected[t].pool_rank[k],
                        Expected{pool[t].id, p.index, p.diversity, p.score}});
    }
  }
  std::sort(ranked.begin(), ranked.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<Expected> out;
  for (auto& r : ranked) out.push_back(r.second);
  return out;
}

void ExpectPicksEqual(const std::vector<v1::Pick>& picks,
                      const std::vector<Expected>& expected) {
  ASSERT_EQ(picks.size(), expected.size());
  for (size_t k = 0; k < picks.size(); ++k) {
    EXPECT_EQ(picks[k].rank(), static_cast<int>(k));
    EXPECT_EQ(picks[k].sequence_id(), expected[k].sequence) << k;
    EXPECT_EQ(picks[k].index(), expected[k].index) << k;
    EXPECT_NEAR(picks[k].diversity(), expected[k].diversity,
                1e-6 * (1 + expected[k].diversity))
        << k;
    EXPECT_NEAR(picks[k].score(), expected[k].score,
                1e-6 * (1 + expected[k].score))
        << k;
    EXPECT_EQ(picks[k].uncertainty(), 0.0) << k;
  }
}

// Core's PROPAGATION picks of one sequence: SelectPropagationKeyframes on
// its descriptors `phi` (standardised on their own) with `fixed` kept and
// `budget` new keyframes, as the service must give them: new frames
// ascending, score the predicted error with every keyframe, batches split
// at every keyframe.
struct DpPicks {
  std::vector<int64_t> indices;
  double error = 0;
  std::vector<selection::Batch> batches;
  selection::PropagationKeyframes keys;
};

DpPicks CoreDp(const nn::RowMatrix& phi, const std::vector<int>& fixed,
               int budget, int first_new = -1) {
  selection::PropagationKeyframeOptions options;
  options.fixed_keyframes = fixed;
  options.first_new = first_new;
  auto keys = selection::SelectPropagationKeyframes(phi, budget, options);
  EXPECT_TRUE(keys.ok()) << keys.status();
  DpPicks out;
  out.keys = *keys;
  out.indices.assign(keys->added.begin(), keys->added.end());
  out.error = keys->predicted_error.empty() ? keys->fixed_error
                                            : keys->predicted_error.back();
  out.batches = *selection::SplitIntoBatches(static_cast<int>(phi.rows()),
                                             keys->keyframes);
  return out;
}

// `picks` (from `offset` on, `want.indices.size()` of them) are `want`'s, of
// `sequence`, with PROPAGATION's fields.
void ExpectDpPicks(const std::vector<v1::Pick>& picks, size_t offset,
                   const std::string& sequence, const DpPicks& want) {
  ASSERT_GE(picks.size(), offset + want.indices.size());
  for (size_t k = 0; k < want.indices.size(); ++k) {
    const v1::Pick& p = picks[offset + k];
    EXPECT_EQ(p.rank(), static_cast<int>(offset + k));
    EXPECT_EQ(p.sequence_id(), sequence) << k;
    EXPECT_EQ(p.index(), want.indices[k]) << sequence << " " << k;
    EXPECT_EQ(p.diversity(), 0.0);
    EXPECT_EQ(p.uncertainty(), 0.0);
    EXPECT_NEAR(p.score(), want.error, 1e-9 * (1 + want.error)) << k;
    const auto it = std::find_if(
        want.batches.begin(), want.batches.end(),
        [&](const selection::Batch& b) { return b.keyframe == p.index(); });
    ASSERT_NE(it, want.batches.end());
    EXPECT_EQ(p.batch().begin(), it->begin);
    EXPECT_EQ(p.batch().end(), it->end);
  }
}

// Rows [offset, offset + length) of `phi`.
nn::RowMatrix Block(const nn::RowMatrix& phi, int offset, int length) {
  return phi.middleRows(offset, length);
}

TEST_F(SelectionServiceTest, DefaultStrategyIsThePropagationDp) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<Uploaded> pool = {UploadDavis(data, "blackswan", 30),
                                      UploadDavis(data, "car-shadow", 20)};
  std::vector<v1::Pick> picks;
  grpc::Status status =
      Select(Request({"blackswan", "car-shadow"}, 4, 0), &picks);
  ASSERT_TRUE(status.ok()) << status.error_message();
  auto builtin = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(builtin.ok());
  // The service's descriptors: builtin pooled 4 x 8, standardised per
  // sequence.
  const nn::RowMatrix phi = CoreDescriptors(
      pool, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/true);
  ASSERT_EQ(picks.size(), 8u);
  ExpectDpPicks(picks, 0, "blackswan", CoreDp(Block(phi, 0, 30), {}, 4));
  ExpectDpPicks(picks, 4, "car-shadow", CoreDp(Block(phi, 30, 20), {}, 4));
  // Not eq. 2 under another name: FPS starts at frame 0, the DP does not.
  std::vector<v1::Pick> fps;
  ASSERT_TRUE(
      Select(DiversityRequest({"blackswan", "car-shadow"}, 4, 0), &fps).ok());
  std::set<int64_t> dp_blackswan, fps_blackswan;
  for (const v1::Pick& p : picks)
    if (p.sequence_id() == "blackswan") dp_blackswan.insert(p.index());
  for (const v1::Pick& p : fps)
    if (p.sequence_id() == "blackswan") fps_blackswan.insert(p.index());
  EXPECT_NE(dp_blackswan, fps_blackswan);
  // The named strategy is the default.
  v1::SelectRequest named = Request({"blackswan", "car-shadow"}, 4, 0);
  named.set_strategy(v1::SELECTION_STRATEGY_PROPAGATION);
  std::vector<v1::Pick> again;
  ASSERT_TRUE(Select(named, &again).ok());
  ASSERT_EQ(again.size(), picks.size());
  for (size_t k = 0; k < picks.size(); ++k) {
    EXPECT_EQ(again[k].index(), picks[k].index());
    EXPECT_EQ(again[k].score(), picks[k].score());
  }
}

TEST_F(SelectionServiceTest, PropagationGlobalBudgetGoesByPredictedGain) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<Uploaded> pool = {UploadDavis(data, "blackswan", 20),
                                      UploadDavis(data, "car-shadow", 20),
                                      UploadDavis(data, "cows", 20)};
  std::vector<v1::Pick> picks;
  grpc::Status status =
      Select(Request({"blackswan", "car-shadow", "cows"}, 0, 8), &picks);
  ASSERT_TRUE(status.ok()) << status.error_message();
  auto builtin = features::BuiltinFeatureExtractor::Create();
  const nn::RowMatrix phi = CoreDescriptors(
      pool, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/true);
  // AllocateBudget over each sequence's errors for 1..8 keyframes, then
  // each sequence's DP for its share.
  std::vector<std::vector<double>> errors;
  for (int t = 0; t < 3; ++t) {
    errors.push_back(
        CoreDp(Block(phi, 20 * t, 20), {}, 8).keys.predicted_error);
  }
  auto shares = selection::AllocateBudget(errors, 8);
  ASSERT_TRUE(shares.ok()) << shares.status();
  size_t offset = 0;
  for (int t = 0; t < 3; ++t) {
    ASSERT_GE((*shares)[t], 1);
    const DpPicks want = CoreDp(Block(phi, 20 * t, 20), {}, (*shares)[t]);
    ExpectDpPicks(picks, offset, pool[t].id, want);
    offset += want.indices.size();
  }
  EXPECT_EQ(offset, 8u);
  EXPECT_EQ(picks.size(), 8u);
}

// A long sequence beside two of 2 frames: the long one's share goes past
// twice the even share (the server's first cap on each DP), and the split
// is still AllocateBudget's over every share it could get.
TEST_F(SelectionServiceTest, PropagationGlobalBudgetBeyondTheEvenShare) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<Uploaded> pool = {UploadDavis(data, "blackswan", 30),
                                      UploadDavis(data, "car-shadow", 2),
                                      UploadDavis(data, "cows", 2)};
  std::vector<v1::Pick> picks;
  grpc::Status status =
      Select(Request({"blackswan", "car-shadow", "cows"}, 0, 14), &picks);
  ASSERT_TRUE(status.ok()) << status.error_message();
  auto builtin = features::BuiltinFeatureExtractor::Create();
  const nn::RowMatrix phi = CoreDescriptors(
      pool, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/true);
  const int offsets[] = {0, 30, 32};
  const int lengths[] = {30, 2, 2};
  std::vector<std::vector<double>> errors;
  for (int t = 0; t < 3; ++t) {
    errors.push_back(
        CoreDp(Block(phi, offsets[t], lengths[t]), {}, std::min(14, lengths[t]))
            .keys.predicted_error);
  }
  auto shares = selection::AllocateBudget(errors, 14);
  ASSERT_TRUE(shares.ok()) << shares.status();
  EXPECT_GT((*shares)[0], 2 * 5);  // Beyond the first cap.
  size_t offset = 0;
  for (int t = 0; t < 3; ++t) {
    const DpPicks want =
        CoreDp(Block(phi, offsets[t], lengths[t]), {}, (*shares)[t]);
    ExpectDpPicks(picks, offset, pool[t].id, want);
    offset += want.indices.size();
  }
  EXPECT_EQ(picks.size(), 14u);
}

TEST_F(SelectionServiceTest, PropagationLaterRoundsKeepEarlierKeyframes) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<Uploaded> pool = {UploadDavis(data, "blackswan", 24),
                                      UploadDavis(data, "car-shadow", 16)};
  std::vector<v1::Pick> round0;
  ASSERT_TRUE(Select(Request({"blackswan"}, 3, 0), &round0).ok());
  std::vector<int> seeds;
  for (const v1::Pick& p : round0) seeds.push_back(static_cast<int>(p.index()));
  // An annotated frame nobody picked is a keyframe too.
  int other = 0;
  while (std::count(seeds.begin(), seeds.end(), other) > 0) ++other;
  Annotate(data, "blackswan", {other});
  seeds.push_back(other);
  auto builtin = features::BuiltinFeatureExtractor::Create();
  const nn::RowMatrix phi = CoreDescriptors(
      pool, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/true);

  // Per sequence: the DP's best 2 new keyframes around the 4 kept ones.
  v1::SelectRequest request = Request({"blackswan"}, 2, 0);
  request.set_round(1);
  std::vector<v1::Pick> round1;
  grpc::Status status = Select(request, &round1);
  ASSERT_TRUE(status.ok()) << status.error_message();
  const DpPicks want = CoreDp(Block(phi, 0, 24), seeds, 2);
  ASSERT_EQ(round1.size(), 2u);
  ExpectDpPicks(round1, 0, "blackswan", want);
  for (const v1::Pick& p : round1) {
    EXPECT_EQ(std::count(seeds.begin(), seeds.end(), p.index()), 0);
  }
  // The kept keyframes count: with them the error is at most that of the
  // best 2 keyframes alone.
  EXPECT_LE(want.error, CoreDp(Block(phi, 0, 24), {}, 2).error);

  // Global budget: blackswan has keyframes and may get none, car-shadow
  // has none and gets at least one; shares by marginal gain.
  v1::SelectRequest global = Request({"blackswan", "car-shadow"}, 0, 3);
  global.set_round(1);
  std::vector<v1::Pick> shared;
  status = Select(global, &shared);
  ASSERT_TRUE(status.ok()) << status.error_message();
  const DpPicks blackswan = CoreDp(Block(phi, 0, 24), seeds, 3);
  const DpPicks car = CoreDp(Block(phi, 24, 16), {}, 3);
  auto shares = selection::AllocateBudget(
      {blackswan.keys.fixed_error, car.keys.fixed_error},
      {blackswan.keys.predicted_error, car.keys.predicted_error}, 3);
  ASSERT_TRUE(shares.ok()) << shares.status();
  EXPECT_GE((*shares)[1], 1);
  size_t offset = 0;
  if ((*shares)[0] > 0) {
    const DpPicks b = CoreDp(Block(phi, 0, 24), seeds, (*shares)[0]);
    ExpectDpPicks(shared, 0, "blackswan", b);
    offset = b.indices.size();
  }
  ExpectDpPicks(shared, offset, "car-shadow",
                CoreDp(Block(phi, 24, 16), {}, (*shares)[1]));
  EXPECT_EQ(shared.size(), 3u);
}

TEST_F(SelectionServiceTest, PropagationFirstIndexIsOneOfThePicks) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<Uploaded> pool = {UploadDavis(data, "blackswan", 20)};
  v1::SelectRequest request = Request({"blackswan"}, 3, 0);
  request.set_first_index(7);
  std::vector<v1::Pick> picks;
  grpc::Status status = Select(request, &picks);
  ASSERT_TRUE(status.ok()) << status.error_message();
  auto builtin = features::BuiltinFeatureExtractor::Create();
  const nn::RowMatrix phi = CoreDescriptors(
      pool, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/true);
  // Frame 7 and two chosen around it.
  const DpPicks want = CoreDp(phi, {}, 3, /*first_new=*/7);
  EXPECT_EQ(std::count(want.indices.begin(), want.indices.end(), 7), 1);
  ExpectDpPicks(picks, 0, "blackswan", want);
  EXPECT_EQ(picks.size(), 3u);
}

TEST_F(SelectionServiceTest, PerSequencePicksEqualCoreAndCarryTheFrames) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<Uploaded> pool = {UploadDavis(data, "blackswan", 30),
                                      UploadDavis(data, "car-shadow", 20)};
  v1::SelectRequest request =
      DiversityRequest({"blackswan", "car-shadow"}, 5, 0);
  request.set_include_images(true);
  std::vector<v1::Pick> picks;
  grpc::Status status = Select(request, &picks);
  ASSERT_TRUE(status.ok()) << status.error_message();

  auto builtin = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(builtin.ok());
  const nn::RowMatrix phi = CoreDescriptors(
      pool, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/true);
  auto expected = selection::SelectPerSequence(phi, {}, {30, 20}, {5, 5}, {});
  ASSERT_TRUE(expected.ok()) << expected.status();
  ExpectPicksEqual(picks, Flatten(pool, *expected));
  for (const v1::Pick& p : picks) {
    const Uploaded& seq = p.sequence_id() == "blackswan" ? pool[0] : pool[1];
    EXPECT_EQ(p.frame().image(), seq.bytes[p.index()]);
    EXPECT_EQ(p.frame().sha256(), Sha256Hex(seq.bytes[p.index()]));
    EXPECT_EQ(p.frame().index(), p.index());
  }
  // Batches: from each keyframe to the next one of its sequence (the
  // first batch from frame 0, the last to the end).
  const auto& bs = (*expected)[0].batches;
  for (const v1::Pick& p : picks) {
    if (p.sequence_id() != "blackswan") continue;
    const auto it = std::find_if(bs.begin(), bs.end(), [&](const auto& b) {
      return b.keyframe == p.index();
    });
    ASSERT_NE(it, bs.end());
    EXPECT_EQ(p.batch().begin(), it->begin);
    EXPECT_EQ(p.batch().end(), it->end);
  }
  // Metadata only without include_images.
  request.set_include_images(false);
  std::vector<v1::Pick> bare;
  ASSERT_TRUE(Select(request, &bare).ok());
  ASSERT_EQ(bare.size(), picks.size());
  EXPECT_TRUE(bare[0].frame().image().empty());
  EXPECT_EQ(bare[0].frame().sha256(), picks[0].frame().sha256());
}

TEST_F(SelectionServiceTest, GlobalBudgetIsOneSamplingOverThePool) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<Uploaded> pool = {UploadDavis(data, "blackswan", 20),
                                      UploadDavis(data, "car-shadow", 20),
                                      UploadDavis(data, "cows", 20)};
  std::vector<v1::Pick> picks;
  grpc::Status status = Select(
      DiversityRequest({"blackswan", "car-shadow", "cows"}, 0, 9), &picks);
  ASSERT_TRUE(status.ok()) << status.error_message();
  auto builtin = features::BuiltinFeatureExtractor::Create();
  const nn::RowMatrix phi = CoreDescriptors(
      pool, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/false);
  auto expected = selection::SelectGlobal(phi, {}, {20, 20, 20}, 9, {});
  ASSERT_TRUE(expected.ok()) << expected.status();
  ExpectPicksEqual(picks, Flatten(pool, *expected));
  // Every sequence has its first frame; the rest follow the pool's order.
  std::set<std::string> firsts;
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(picks[k].index(), 0);
    firsts.insert(picks[k].sequence_id());
  }
  EXPECT_EQ(firsts.size(), 3u);
}

TEST_F(SelectionServiceTest, PicksAreDurableBeforeTheFirstIsReceived) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  UploadDavis(data, "blackswan", 20);
  grpc::ClientContext context;
  v1::SelectRequest request = Request({"blackswan"}, 6, 0);
  request.set_include_images(true);
  auto reader = labelling_->SelectFrames(&context, request);
  v1::Pick first;
  ASSERT_TRUE(reader->Read(&first));
  // The stream is still open: all six picks are already stored.
  const v1::AnnotationStatus during = Status("blackswan");
  EXPECT_EQ(during.picked_size(), 6);
  EXPECT_EQ(during.pending_size(), 6);
  std::vector<int64_t> streamed = {first.index()};
  v1::Pick pick;
  while (reader->Read(&pick)) streamed.push_back(pick.index());
  ASSERT_TRUE(reader->Finish().ok());
  std::sort(streamed.begin(), streamed.end());
  EXPECT_THAT(during.picked(), ElementsAreArray(streamed));
  // They survive a restart, and the store holds their scores.
  labelling_.reset();
  segmentation_.reset();
  server_.reset();
  auto store = store::OpenSqliteStore({.data_dir = dir_.path() / "store"});
  ASSERT_TRUE(store.ok()) << store.status();
  auto records = (*store)->ListPicks("blackswan");
  ASSERT_TRUE(records.ok());
  ASSERT_EQ(records->size(), 6u);
  EXPECT_EQ((*records)[0].index, first.index());
  EXPECT_EQ((*records)[0].strategy, "propagation");
  EXPECT_EQ((*records)[1].rank, 1);
  EXPECT_GT((*records)[1].score, 0.0);
}

TEST_F(SelectionServiceTest, AnnotationStatusAfterPicksAndMasks) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  UploadDavis(data, "blackswan", 20);
  std::vector<v1::Pick> picks;
  ASSERT_TRUE(Select(Request({"blackswan"}, 4, 0), &picks).ok());
  ASSERT_EQ(picks.size(), 4u);
  std::vector<int64_t> picked;
  for (const v1::Pick& p : picks) picked.push_back(p.index());
  std::sort(picked.begin(), picked.end());
  // Masks for two picks and for one frame nobody picked.
  int64_t other = 0;
  while (std::count(picked.begin(), picked.end(), other) > 0) ++other;
  Annotate(data, "blackswan", {picked[0], picked[2], other});
  const v1::AnnotationStatus status = Status("blackswan");
  EXPECT_EQ(status.sequence_id(), "blackswan");
  EXPECT_THAT(status.picked(), ElementsAreArray(picked));
  std::vector<int64_t> annotated = {picked[0], picked[2], other};
  std::sort(annotated.begin(), annotated.end());
  EXPECT_THAT(status.annotated(), ElementsAreArray(annotated));
  EXPECT_THAT(status.pending(),
              ElementsAreArray(std::vector<int64_t>{picked[1], picked[3]}));

  grpc::ClientContext context;
  v1::AnnotationStatusRequest ghost;
  ghost.set_sequence_id("ghost");
  v1::AnnotationStatus out;
  grpc::Status s = labelling_->GetAnnotationStatus(&context, ghost, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("ghost"));
}

// A round's own picks, once annotated, do not seed that round again:
// rerunning round 0 after annotating its picks picks the same frames (the
// demo and scripts rerun a round without drifting to new frames).
TEST_F(SelectionServiceTest, RerunningARoundGivesItsPicksAgain) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  UploadDavis(data, "blackswan", 20);
  std::vector<v1::Pick> first;
  ASSERT_TRUE(Select(Request({"blackswan"}, 4, 0), &first).ok());
  std::vector<int64_t> picked;
  for (const v1::Pick& p : first) picked.push_back(p.index());
  Annotate(data, "blackswan", picked);
  std::vector<v1::Pick> again;
  ASSERT_TRUE(Select(Request({"blackswan"}, 4, 0), &again).ok());
  ASSERT_EQ(again.size(), first.size());
  for (size_t k = 0; k < first.size(); ++k) {
    EXPECT_EQ(again[k].index(), first[k].index()) << k;
    EXPECT_EQ(again[k].score(), first[k].score()) << k;
  }
  EXPECT_THAT(Status("blackswan").picked(), ::testing::SizeIs(4));
}

TEST_F(SelectionServiceTest, LaterRoundUsesTheLabelEntropyStudent) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const Uploaded seq = UploadDavis(data, "blackswan", 24);
  std::vector<v1::Pick> round0;
  ASSERT_TRUE(Select(Request({"blackswan"}, 3, 0), &round0).ok());
  std::vector<int64_t> first_picks;
  for (const v1::Pick& p : round0) first_picks.push_back(p.index());
  Annotate(data, "blackswan", first_picks);

  v1::SelectRequest request = Request({"blackswan"}, 3, 0);
  request.set_round(1);
  request.set_strategy(v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY);
  request.set_lambda(30);
  std::vector<v1::Pick> round1;
  grpc::Status status = Select(request, &round1);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(round1.size(), 3u);
  for (const v1::Pick& p : round1) {
    EXPECT_GT(p.uncertainty(), 0.0) << p.index();
    EXPECT_NEAR(p.score(), p.diversity() + 30 * p.uncertainty(),
                1e-4 * p.score());
    EXPECT_EQ(std::count(first_picks.begin(), first_picks.end(), p.index()), 0)
        << p.index();
  }
  EXPECT_EQ(round1[0].rank(), 0);

  // Core directly: the student propagates the three masks, and eq. 3 runs
  // from R_A = round 0's picks in their pick order.
  auto builtin = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(builtin.ok());
  std::map<int, cv::Mat> masks;
  std::set<int> ids;
  for (int64_t i : first_picks) {
    auto png = io::ReadFileBytes(data / "davis2016/Annotations/480p/blackswan" /
                                 absl::StrFormat("%05d.png", i));
    ASSERT_TRUE(png.ok());
    auto labels = data::DecodeLabelMap(*png, data::Ontology::Davis());
    ASSERT_TRUE(labels.ok()) << labels.status();
    for (auto it = labels->begin<uint8_t>(); it != labels->end<uint8_t>();
         ++it) {
      if (!data::Ontology::Davis().IsIgnored(*it)) ids.insert(*it);
    }
    masks[static_cast<int>(i)] = *labels;
  }
  const std::vector<int> seeds(first_picks.begin(), first_picks.end());
  std::vector<int> keyframes = seeds;
  std::sort(keyframes.begin(), keyframes.end());
  selection::LabelEntropyStudent student(
      [&](absl::Span<const int> keys) {
        return selection::PropagateFromKeyframes(
            24, keys,
            [&](int t) -> absl::StatusOr<features::FeatureMap> {
              return (*builtin)->Extract(*io::DecodeImage(seq.bytes[t]));
            },
            [&](int t) -> absl::StatusOr<cv::Mat> { return masks.at(t); },
            std::vector<int>(ids.begin(), ids.end()), {});
      },
      selection::LabelUncertaintyMeasure::kEntropy);
  auto e = student.TrainAndScore(keyframes);
  ASSERT_TRUE(e.ok()) << e.status();
  const nn::RowMatrix phi = CoreDescriptors(
      {seq}, **builtin, {selection::DescriptorKind::kPooledPatches, 4, 8},
      /*standardise_each=*/true);
  selection::SequenceSelectionOptions options;
  options.seeds = {seeds};
  options.lambda = 30;
  auto expected = selection::SelectPerSequence(phi, *e, {24}, {6}, options);
  ASSERT_TRUE(expected.ok()) << expected.status();
  ASSERT_EQ((*expected)[0].picks.size(), 6u);
  for (size_t k = 0; k < 3; ++k) {
    const selection::Pick& want = (*expected)[0].picks[3 + k];
    EXPECT_EQ(round1[k].index(), want.index) << k;
    EXPECT_NEAR(round1[k].uncertainty(), want.uncertainty,
                1e-6 * (1 + want.uncertainty))
        << k;
    EXPECT_NEAR(round1[k].score(), want.score, 1e-6 * (1 + want.score)) << k;
  }

  const v1::AnnotationStatus after = Status("blackswan");
  EXPECT_EQ(after.picked_size(), 6);
  EXPECT_EQ(after.annotated_size(), 3);
  EXPECT_EQ(after.pending_size(), 3);
  // Re-running round 1 replaces its picks instead of adding to them.
  std::vector<v1::Pick> again;
  ASSERT_TRUE(Select(request, &again).ok());
  ASSERT_EQ(again.size(), 3u);
  EXPECT_EQ(again[0].index(), round1[0].index());
  EXPECT_EQ(Status("blackswan").picked_size(), 6);
  // A diversity round 2 also skips everything picked or annotated.
  v1::SelectRequest diversity = DiversityRequest({"blackswan"}, 2, 0);
  diversity.set_round(2);
  std::vector<v1::Pick> round2;
  ASSERT_TRUE(Select(diversity, &round2).ok());
  for (const v1::Pick& p : round2) {
    EXPECT_EQ(
        std::count(after.picked().begin(), after.picked().end(), p.index()), 0);
    EXPECT_EQ(p.uncertainty(), 0.0);
  }
}

TEST_F(SelectionServiceTest, CancellationStopsTheWork) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  UploadDavis(data, "blackswan", 50);
  UploadDavis(data, "cows", 104);
  // A long selection (two sequences, every frame decoded and described),
  // cancelled while the worker computes.
  auto context = std::make_unique<grpc::ClientContext>();
  auto reader = labelling_->SelectFrames(context.get(),
                                         Request({"blackswan", "cows"}, 5, 0));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto cancelled_at = std::chrono::steady_clock::now();
  context->TryCancel();
  v1::Pick pick;
  EXPECT_FALSE(reader->Read(&pick));
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  // The server keeps serving, and nothing of the cancelled run is stored.
  EXPECT_EQ(Status("blackswan").picked_size(), 0);
  // Shutting down waits for the cancelled call, whose worker must have
  // stopped: describing all 154 frames takes several seconds, and a call
  // still running would hold the shutdown for its 5 s drain.
  labelling_.reset();
  segmentation_.reset();
  server_.reset();
  const double seconds = std::chrono::duration<double>(
                             std::chrono::steady_clock::now() - cancelled_at)
                             .count();
  EXPECT_LT(seconds, 3.0);
  {
    auto store = store::OpenSqliteStore({.data_dir = dir_.path() / "store"});
    ASSERT_TRUE(store.ok());
    EXPECT_EQ((*store)->ListPicks("cows")->size(), 0u);
    EXPECT_EQ((*store)->ListPicks("blackswan")->size(), 0u);
  }
  // A fresh selection over the same store works.
  StartServer();
  std::vector<v1::Pick> small;
  ASSERT_TRUE(Select(Request({"blackswan"}, 2, 0), &small).ok());
  EXPECT_EQ(small.size(), 2u);
}

TEST_F(SelectionServiceTest, CancelAfterTheFirstPickEndsTheCall) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  UploadDavis(data, "blackswan", 30);
  grpc::ClientContext context;
  v1::SelectRequest request = Request({"blackswan"}, 20, 0);
  request.set_include_images(true);
  auto reader = labelling_->SelectFrames(&context, request);
  v1::Pick pick;
  ASSERT_TRUE(reader->Read(&pick));
  context.TryCancel();
  int more = 0;
  while (reader->Read(&pick)) ++more;
  EXPECT_LT(more, 19);
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_EQ(Status("blackswan").picked_size(), 20);  // Stored before.
}

TEST_F(SelectionServiceTest, BadInputsGetPreciseCodes) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  UploadDavis(data, "blackswan", 10);
  UploadDavis(data, "cows", 5);
  struct Case {
    const char* why;
    v1::SelectRequest request;
    grpc::StatusCode code;
    const char* message;
  };
  std::vector<Case> cases;
  cases.push_back({"unknown sequence", Request({"blackswan", "ghost"}, 2, 0),
                   grpc::StatusCode::NOT_FOUND, "ghost"});
  cases.push_back({"no sequence", Request({}, 2, 0),
                   grpc::StatusCode::INVALID_ARGUMENT, "sequence_ids"});
  cases.push_back({"repeated sequence", Request({"cows", "cows"}, 2, 0),
                   grpc::StatusCode::INVALID_ARGUMENT, "twice"});
  cases.push_back({"both budgets", Request({"blackswan"}, 2, 3),
                   grpc::StatusCode::INVALID_ARGUMENT, "exactly one budget"});
  cases.push_back({"neither budget", Request({"blackswan"}, 0, 0),
                   grpc::StatusCode::INVALID_ARGUMENT, "exactly one budget"});
  cases.push_back({"negative budget", Request({"blackswan"}, -1, 3),
                   grpc::StatusCode::INVALID_ARGUMENT, "exactly one budget"});
  cases.push_back({"budget beyond the frames",
                   Request({"blackswan", "cows"}, 6, 0),
                   grpc::StatusCode::INVALID_ARGUMENT, "'cows'"});
  cases.push_back({"global budget beyond the frames",
                   Request({"blackswan", "cows"}, 0, 16),
                   grpc::StatusCode::INVALID_ARGUMENT, "exceeds the 15"});
  cases.push_back({"global budget below the sequences",
                   Request({"blackswan", "cows"}, 0, 1),
                   grpc::StatusCode::INVALID_ARGUMENT, "below one pick"});
  v1::SelectRequest r = Request({"blackswan"}, 2, 0);
  r.set_lambda(-1);
  cases.push_back(
      {"negative lambda", r, grpc::StatusCode::INVALID_ARGUMENT, "lambda"});
  r = Request({"blackswan"}, 2, 0);
  r.set_round(-1);
  cases.push_back(
      {"negative round", r, grpc::StatusCode::INVALID_ARGUMENT, "round"});
  r = Request({"blackswan"}, 2, 0);
  r.set_first_index(7000);
  cases.push_back({"first index not stored", r, grpc::StatusCode::OUT_OF_RANGE,
                   "first_index 7000"});
  r = Request({"blackswan"}, 2, 0);
  r.set_descriptor_source(v1::DESCRIPTOR_SOURCE_VIT_CLS);
  r.set_model("nope");
  cases.push_back({"unknown model", r, grpc::StatusCode::NOT_FOUND, "nope"});
  r.set_model("");
  cases.push_back({"ViT source without a model", r,
                   grpc::StatusCode::INVALID_ARGUMENT, "needs a ViT"});
  r = Request({"blackswan"}, 2, 0);
  r.set_model("nope");
  cases.push_back({"model with the builtin source", r,
                   grpc::StatusCode::INVALID_ARGUMENT, "only used by"});
  r = Request({"blackswan"}, 2, 0);
  r.set_descriptor_source(v1::DESCRIPTOR_SOURCE_DEPTH);
  cases.push_back({"no depth network", r, grpc::StatusCode::FAILED_PRECONDITION,
                   "depth network"});
  r = Request({"blackswan"}, 2, 0);
  r.set_strategy(v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY);
  cases.push_back({"uncertainty without masks", r,
                   grpc::StatusCode::FAILED_PRECONDITION,
                   "uncertainty needs annotated frames"});
  r = Request({"blackswan"}, 2, 0);
  r.set_lambda(30);
  cases.push_back({"lambda with PROPAGATION", r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   "lambda 30 is only used by strategy "
                   "SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY"});
  r = Request({"blackswan"}, 2, 0);
  r.set_student(v1::STUDENT_LABEL_ENTROPY);
  cases.push_back({"student with PROPAGATION", r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   "student STUDENT_LABEL_ENTROPY is only used by strategy"});
  r = Request({"blackswan"}, 2, 0);
  r.set_strategy(static_cast<v1::SelectionStrategy>(7));
  cases.push_back(
      {"unknown strategy", r, grpc::StatusCode::INVALID_ARGUMENT, "strategy"});
  for (const Case& c : cases) {
    std::vector<v1::Pick> picks;
    grpc::Status s = Select(c.request, &picks);
    EXPECT_EQ(s.error_code(), c.code) << c.why << ": " << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(c.message)) << c.why;
    EXPECT_TRUE(picks.empty()) << c.why;
  }
  // Nothing was stored, and the server still serves.
  EXPECT_EQ(Status("blackswan").picked_size(), 0);
  std::vector<v1::Pick> picks;
  ASSERT_TRUE(Select(Request({"blackswan", "cows"}, 5, 0), &picks).ok());
  EXPECT_EQ(picks.size(), 10u);
}

TEST_F(SelectionServiceTest, CompletedRunsAreTimedAndCounted) {
  StartServerWithModels(fs::path(), /*with_metrics=*/true);
  Uploaded seq{"noise", {}};
  for (int i = 0; i < 8; ++i) seq.bytes.push_back(testing::NoisePng(64, 48, i));
  Upload(seq);
  std::vector<v1::Pick> picks;
  ASSERT_TRUE(Select(Request({"noise"}, 3, 0), &picks).ok());
  std::vector<v1::Pick> none;
  EXPECT_FALSE(Select(Request({"noise"}, 30, 0), &none).ok());
  const std::string page = HttpGet(server_->metrics_port(), "/metrics");
  EXPECT_THAT(page, HasSubstr("transeg_frames_picked_total 3"));
  EXPECT_THAT(page, HasSubstr("transeg_selection_seconds_count 1"));
}

TEST_F(SelectionServiceTest, VitDescriptorsEqualCore) {
  const fs::path models = dir_.path() / "models";
  fs::create_directories(models);
  fs::copy_file(kMiniVit, models / "mini.safetensors");
  StartServerWithModels(models);
  Uploaded seq{"noise", {}};
  for (int i = 0; i < 12; ++i)
    seq.bytes.push_back(testing::NoisePng(64, 48, i));
  Upload(seq);
  auto model = vit::VitModel::Load(kMiniVit, {});
  ASSERT_TRUE(model.ok()) << model.status();
  auto extractor = features::VitFeatureExtractor::FromModel(std::move(*model));
  ASSERT_TRUE(extractor.ok());
  for (auto [source, kind, grid] :
       {std::tuple{v1::DESCRIPTOR_SOURCE_VIT_CLS,
                   selection::DescriptorKind::kGlobal, 1},
        std::tuple{v1::DESCRIPTOR_SOURCE_VIT_PATCH_MEAN,
                   selection::DescriptorKind::kPooledPatches, 1}}) {
    v1::SelectRequest request = DiversityRequest({"noise"}, 4, 0);
    request.set_descriptor_source(source);
    request.set_model("mini");
    std::vector<v1::Pick> picks;
    grpc::Status status = Select(request, &picks);
    ASSERT_TRUE(status.ok()) << status.error_message();
    const nn::RowMatrix phi =
        CoreDescriptors({seq}, **extractor, {kind, grid, grid}, true);
    auto expected = selection::SelectPerSequence(phi, {}, {12}, {4}, {});
    ASSERT_TRUE(expected.ok());
    ExpectPicksEqual(picks, Flatten({seq}, *expected));
    // The default strategy: the DP on the same descriptors.
    request.set_strategy(v1::SELECTION_STRATEGY_UNSPECIFIED);
    std::vector<v1::Pick> dp;
    status = Select(request, &dp);
    ASSERT_TRUE(status.ok()) << status.error_message();
    ASSERT_EQ(dp.size(), 4u);
    ExpectDpPicks(dp, 0, "noise", CoreDp(phi, {}, 4));
  }
}

// A model directory with the tiny monodepth as sde model "depth" (version
// 1) and the mini ViT as "mini"; returns the sde.json served.
fs::path WriteDepthModels(const fs::path& models) {
  const fs::path version = models / "depth" / "1";
  fs::create_directories(version);
  fs::copy_file(kTinySde.string() + ".onnx", version / "tiny_monodepth.onnx");
  fs::copy_file(kTinySde.string() + ".json", version / "sde.json");
  std::ofstream(version / "model.json") << R"({"kind": "sde"})";
  fs::copy_file(kMiniVit, models / "mini.safetensors");
  return version / "sde.json";
}

// Core's picks, compared field by field: same ranks and frames, values
// within 1e-6 relative.
void ExpectPicksEqualCore(const std::vector<v1::Pick>& picks,
                          const std::vector<selection::Pick>& core,
                          const std::string& sequence) {
  ASSERT_EQ(picks.size(), core.size());
  for (size_t k = 0; k < picks.size(); ++k) {
    EXPECT_EQ(picks[k].rank(), static_cast<int>(k));
    EXPECT_EQ(picks[k].sequence_id(), sequence) << k;
    EXPECT_EQ(picks[k].index(), core[k].index) << k;
    EXPECT_NEAR(picks[k].diversity(), core[k].diversity,
                1e-6 * (1 + core[k].diversity))
        << k;
    EXPECT_NEAR(picks[k].uncertainty(), core[k].uncertainty,
                1e-6 * (1 + core[k].uncertainty))
        << k;
    EXPECT_NEAR(picks[k].score(), core[k].score, 1e-6 * (1 + core[k].score))
        << k;
  }
}

class DepthSelectionTest : public SelectionServiceTest {
 protected:
  void SetUp() override {
    sde_json_ = WriteDepthModels(dir_.path() / "models");
    StartServerWithModels(dir_.path() / "models");
  }

  // The first `count` DAVIS frames of `name`, uploaded, and copied to a
  // folder for core's `transeg select --frames`.
  Uploaded UploadDavisAndCopy(const fs::path& data, const std::string& name,
                              int count) {
    frames_dir_ = dir_.path() / "frames" / name;
    fs::create_directories(frames_dir_);
    for (int i = 0; i < count; ++i) {
      const std::string file = absl::StrFormat("%05d.jpg", i);
      fs::copy_file(data / "davis2016/JPEGImages/480p" / name / file,
                    frames_dir_ / file);
    }
    return UploadDavis(data, name, count);
  }

  // Hoyer's depth student on core's side: the builtin extractor's patch
  // features, the tiny monodepth's pseudo-depth on the same grid, trained
  // on `labelled`.
  std::vector<float> CoreDepthStudentError(const Uploaded& seq,
                                           const std::vector<int>& labelled) {
    auto builtin = features::BuiltinFeatureExtractor::Create();
    auto teacher = sde::DepthNetwork::Load(sde_json_);
    EXPECT_TRUE(builtin.ok() && teacher.ok());
    std::vector<features::FeatureMap> maps;
    std::vector<nn::Vector> targets;
    for (const std::string& bytes : seq.bytes) {
      const cv::Mat bgr = *io::DecodeImage(bytes);
      maps.push_back(*(*builtin)->Extract(bgr));
      auto depth = (*teacher)->Run(bgr);
      EXPECT_TRUE(depth.ok()) << depth.status();
      targets.push_back(*selection::PseudoDepthTarget(
          depth->disparity, maps.back().grid_h, maps.back().grid_w));
    }
    auto student = selection::DepthStudent::Create(std::move(maps),
                                                   std::move(targets), {});
    EXPECT_TRUE(student.ok()) << student.status();
    auto e = (*student)->TrainAndScore(labelled);
    EXPECT_TRUE(e.ok()) << e.status();
    return *e;
  }

  // Core's `transeg select --features --uncertainty --lambda` on `phi`, `e`.
  std::vector<selection::Pick> CoreSelectWithUncertainty(
      const nn::RowMatrix& phi, const std::vector<float>& e, int budget) {
    const fs::path dir = dir_.path() / "core";
    fs::create_directories(dir);
    EXPECT_TRUE(
        io::WriteNpy(dir / "phi.npy", {phi.rows(), phi.cols()}, phi.data())
            .ok());
    EXPECT_TRUE(
        io::WriteNpy(dir / "e.npy", {static_cast<int64_t>(e.size())}, e.data())
            .ok());
    client::SelectCommandOptions options;
    options.features = dir / "phi.npy";
    options.uncertainty = dir / "e.npy";
    options.lambda = kDefaultSelectionLambda;
    options.budget = budget;
    options.json_out = dir / "picks.json";
    auto picks = client::RunSelectCommand(options);
    EXPECT_TRUE(picks.ok()) << picks.status();
    return picks.ok() ? *picks : std::vector<selection::Pick>{};
  }

  // Core's DEPTH descriptors of the uploaded bytes, standardised.
  nn::RowMatrix CoreDepthDescriptors(const Uploaded& seq) {
    auto depth = sde::DepthNetwork::Load(sde_json_);
    EXPECT_TRUE(depth.ok()) << depth.status();
    auto describer = selection::CreateFrameDescriber(
        {selection::DescriptorKind::kDepthFeatures, 4, 8}, depth->get(),
        nullptr);
    std::vector<cv::Mat> frames;
    for (const std::string& b : seq.bytes)
      frames.push_back(*io::DecodeImage(b));
    auto phi = selection::DescribeFrames(**describer, frames, 2);
    EXPECT_TRUE(phi.ok()) << phi.status();
    EXPECT_TRUE(selection::StandardisePerChannel(
                    (*describer)->cells_per_channel(), &*phi)
                    .ok());
    return *phi;
  }

  fs::path sde_json_;
  fs::path frames_dir_;
};

TEST_F(DepthSelectionTest, DepthDescriptorsEqualCoreSelectCommand) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const Uploaded seq = UploadDavisAndCopy(data, "blackswan", 20);
  v1::SelectRequest request = DiversityRequest({"blackswan"}, 6, 0);
  request.set_descriptor_source(v1::DESCRIPTOR_SOURCE_DEPTH);
  request.set_model("depth");
  std::vector<v1::Pick> picks;
  grpc::Status status = Select(request, &picks);
  ASSERT_TRUE(status.ok()) << status.error_message();

  // `transeg select --strategy diversity --model sde.json --frames DIR
  // --budget 6` on the files.
  client::SelectCommandOptions options;
  options.strategy = client::SelectStrategy::kDiversity;
  options.model = sde_json_.string();
  options.frames = frames_dir_;
  options.budget = 6;
  options.json_out = dir_.path() / "core.json";
  auto core = client::RunSelectCommand(options);
  ASSERT_TRUE(core.ok()) << core.status();
  ExpectPicksEqualCore(picks, *core, "blackswan");
  // Not the builtin descriptor's picks under another name.
  std::vector<v1::Pick> builtin;
  ASSERT_TRUE(Select(DiversityRequest({"blackswan"}, 6, 0), &builtin).ok());
  std::vector<int64_t> depth_indices, builtin_indices;
  for (const v1::Pick& p : picks) depth_indices.push_back(p.index());
  for (const v1::Pick& p : builtin) builtin_indices.push_back(p.index());
  EXPECT_NE(depth_indices, builtin_indices);
  // The default strategy: the DP on the same depth descriptors.
  request.set_strategy(v1::SELECTION_STRATEGY_UNSPECIFIED);
  std::vector<v1::Pick> dp;
  status = Select(request, &dp);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(dp.size(), 6u);
  ExpectDpPicks(dp, 0, "blackswan", CoreDp(CoreDepthDescriptors(seq), {}, 6));
}

TEST_F(DepthSelectionTest, DepthStudentRoundZeroEqualsCore) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const Uploaded seq = UploadDavis(data, "blackswan", 20);
  // R_A of round 0 is the first pick (frame 0): the student learns from it.
  const std::vector<float> e = CoreDepthStudentError(seq, {0});
  auto builtin = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(builtin.ok());
  struct Case {
    v1::DescriptorSource source;
    std::string model;
    std::string depth_model;
    nn::RowMatrix phi;
  };
  const Case cases[] = {
      {v1::DESCRIPTOR_SOURCE_BUILTIN, "", "depth",
       CoreDescriptors({seq}, **builtin,
                       {selection::DescriptorKind::kPooledPatches, 4, 8},
                       true)},
      // depth_model defaults to the DEPTH source's model.
      {v1::DESCRIPTOR_SOURCE_DEPTH, "depth", "", CoreDepthDescriptors(seq)},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(v1::DescriptorSource_Name(c.source));
    v1::SelectRequest request = Request({"blackswan"}, 5, 0);
    request.set_strategy(v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY);
    request.set_student(v1::STUDENT_DEPTH);
    request.set_descriptor_source(c.source);
    request.set_model(c.model);
    request.set_depth_model(c.depth_model);
    std::vector<v1::Pick> picks;
    grpc::Status status = Select(request, &picks);
    ASSERT_TRUE(status.ok()) << status.error_message();
    const std::vector<selection::Pick> core =
        CoreSelectWithUncertainty(c.phi, e, 5);
    ExpectPicksEqualCore(picks, core, "blackswan");
    // The student's error weighs in: picks after the first carry E > 0.
    ASSERT_GE(picks.size(), 2u);
    EXPECT_GT(picks[1].uncertainty(), 0.0);
  }

  // Round 1 needs no masks: the student learns from round 0's picks.
  std::vector<v1::Pick> round0;
  ASSERT_TRUE(Select(Request({"blackswan"}, 3, 0), &round0).ok());
  std::vector<int> seeds;
  for (const v1::Pick& p : round0) seeds.push_back(static_cast<int>(p.index()));
  v1::SelectRequest request = Request({"blackswan"}, 3, 0);
  request.set_round(1);
  request.set_strategy(v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY);
  request.set_student(v1::STUDENT_DEPTH);
  request.set_depth_model("depth");
  std::vector<v1::Pick> round1;
  grpc::Status status = Select(request, &round1);
  ASSERT_TRUE(status.ok()) << status.error_message();
  selection::FpsOptions fps;
  fps.selected = seeds;
  fps.lambda = kDefaultSelectionLambda;
  auto core = selection::FarthestPointSampling(
      cases[0].phi, CoreDepthStudentError(seq, seeds), 6, fps);
  ASSERT_TRUE(core.ok()) << core.status();
  ExpectPicksEqualCore(
      round1, std::vector<selection::Pick>(core->begin() + 3, core->end()),
      "blackswan");
}

TEST_F(DepthSelectionTest, ModelsOfTheWrongKindAreRefusedByName) {
  Uploaded seq{"noise", {}};
  for (int i = 0; i < 6; ++i) seq.bytes.push_back(testing::NoisePng(64, 48, i));
  Upload(seq);
  struct Case {
    const char* why;
    v1::SelectRequest request;
    grpc::StatusCode code;
    std::vector<std::string> message;
  };
  std::vector<Case> cases;
  v1::SelectRequest r = Request({"noise"}, 2, 0);
  r.set_descriptor_source(v1::DESCRIPTOR_SOURCE_DEPTH);
  r.set_model("mini");
  cases.push_back({"DEPTH with a ViT",
                   r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   {"\"mini\"", "kind \"vit\""}});
  r.set_model("");
  cases.push_back({"DEPTH without a model",
                   r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   {"set model", "sde models (depth)"}});
  r.set_model("ghost");
  cases.push_back({"DEPTH with an unknown model",
                   r,
                   grpc::StatusCode::NOT_FOUND,
                   {"\"ghost\"", "available: depth"}});
  r = Request({"noise"}, 2, 0);
  r.set_descriptor_source(v1::DESCRIPTOR_SOURCE_VIT_CLS);
  r.set_model("depth");
  cases.push_back({"VIT_CLS with an sde model",
                   r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   {"\"depth\"", "kind \"sde\""}});
  r = Request({"noise"}, 2, 0);
  r.set_strategy(v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY);
  r.set_student(v1::STUDENT_DEPTH);
  cases.push_back({"depth student without a teacher",
                   r,
                   grpc::StatusCode::FAILED_PRECONDITION,
                   {"set depth_model", "(depth)"}});
  r.set_depth_model("mini");
  cases.push_back({"ViT as the teacher",
                   r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   {"\"mini\"", "kind \"vit\""}});
  r.set_depth_model("ghost");
  cases.push_back({"unknown teacher",
                   r,
                   grpc::StatusCode::NOT_FOUND,
                   {"\"ghost\"", "available: depth"}});
  r = DiversityRequest({"noise"}, 2, 0);
  r.set_student(v1::STUDENT_DEPTH);
  r.set_depth_model("depth");
  cases.push_back({"student with DIVERSITY",
                   r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   {"only used by strategy"}});
  r = Request({"noise"}, 2, 0);
  r.set_strategy(v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY);
  r.set_depth_model("depth");
  cases.push_back({"depth_model without the depth student",
                   r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   {"only used by student STUDENT_DEPTH"}});
  r.set_depth_model("");
  r.set_student(static_cast<v1::Student>(9));
  cases.push_back({"unknown student",
                   r,
                   grpc::StatusCode::INVALID_ARGUMENT,
                   {"unknown student 9"}});
  r.set_student(v1::STUDENT_LABEL_ENTROPY);
  cases.push_back({"label entropy without masks",
                   r,
                   grpc::StatusCode::FAILED_PRECONDITION,
                   {"uncertainty needs annotated frames"}});
  for (const Case& c : cases) {
    std::vector<v1::Pick> picks;
    grpc::Status s = Select(c.request, &picks);
    EXPECT_EQ(s.error_code(), c.code) << c.why << ": " << s.error_message();
    for (const std::string& part : c.message)
      EXPECT_THAT(s.error_message(), HasSubstr(part)) << c.why;
    EXPECT_TRUE(picks.empty()) << c.why;
  }
  EXPECT_EQ(Status("noise").picked_size(), 0);
}

TEST_F(DepthSelectionTest, ListModelsGivesEachKind) {
  auto stub = v1::SegmentationService::NewStub(grpc::CreateChannel(
      server_->target(), grpc::InsecureChannelCredentials()));
  // The model directory loads in the background.
  v1::ModelList list;
  for (int attempt = 0; attempt < 200 && !list.loaded(); ++attempt) {
    grpc::ClientContext context;
    list.Clear();
    ASSERT_TRUE(stub->ListModels(&context, {}, &list).ok());
    if (!list.loaded())
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(list.loaded());
  ASSERT_EQ(list.models_size(), 3);
  EXPECT_EQ(list.models(0).kind(), "builtin");
  const v1::ModelInfo& depth = list.models(1);
  EXPECT_EQ(depth.name(), "depth");
  EXPECT_EQ(depth.kind(), "sde");
  EXPECT_EQ(depth.label(), "depth@1");
  EXPECT_EQ(depth.file(), sde_json_.string());
  EXPECT_EQ(depth.input_width(), 128);
  EXPECT_EQ(depth.input_height(), 64);
  EXPECT_EQ(depth.patch_size(), 0);
  const v1::ModelInfo& mini = list.models(2);
  EXPECT_EQ(mini.kind(), "vit");
  EXPECT_GT(mini.patch_size(), 0);
  EXPECT_EQ(mini.input_width(), 0);
}

}  // namespace
}  // namespace transeg::server
