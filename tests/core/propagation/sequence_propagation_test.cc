// File: tests/core/propagation/sequence_propagation_test.cc
#include "core/propagation/sequence_propagation.h"

#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/data/ontology.h"
#include "core/data/synthetic.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/propagation/flow_guided_pass.h"
#include "core/propagation/label_propagator.h"
#include "core/vit/preprocess.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::propagation {
namespace {

using ::testing::HasSubstr;

// Frames held in memory.
class MemoryFrames final : public FrameSource {
 public:
  explicit MemoryFrames(std::vector<cv::Mat> frames)
      : frames_(std::move(frames)) {}
  int size() const override { return static_cast<int>(frames_.size()); }
  absl::StatusOr<cv::Mat> Read(int t) const override { return frames_[t]; }
  std::string Name(int t) const override { return absl::StrCat("mem/", t); }

 private:
  std::vector<cv::Mat> frames_;
};

// Records every frame; BeforeFrame fails once `budget` frames were begun.
class RecordingSink final : public SequenceSink {
 public:
  absl::Status BeforeFrame() override {
    if (begun_ == budget) return absl::CancelledError("stopped by the test");
    ++begun_;
    return absl::OkStatus();
  }
  absl::Status Write(SequenceFrame frame) override {
    frames.push_back(std::move(frame));
    return absl::OkStatus();
  }

  int budget = 1 << 30;
  std::vector<SequenceFrame> frames;

 private:
  int begun_ = 0;
};

class PropagateSequenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    data::SyntheticOptions options;
    options.num_frames = 8;
    options.width = 96;
    options.height = 64;
    options.difficulty = 0.2;
    auto seq = data::SyntheticSequence::Create(options);
    ASSERT_TRUE(seq.ok());
    std::vector<cv::Mat> images;
    for (int t = 0; t < options.num_frames; ++t) {
      auto frame = seq->Frame(t);
      ASSERT_TRUE(frame.ok());
      images.push_back(frame->image);
      labels_.push_back(frame->labels);
    }
    frames_ = std::make_unique<MemoryFrames>(std::move(images));
    auto extractor = features::BuiltinFeatureExtractor::Create();
    ASSERT_TRUE(extractor.ok());
    extractor_ = std::move(*extractor);
    options_.short_side = 64;
  }

  std::vector<KeyframeLabels> Keyframes(const std::vector<int>& positions) {
    std::vector<KeyframeLabels> out;
    for (int k : positions) {
      out.push_back({k, labels_[k], absl::StrCat("masks/", k)});
    }
    return out;
  }

  absl::StatusOr<PropagateSequenceSummary> Run(
      const std::vector<KeyframeLabels>& keyframes, SequenceSink& sink) {
    return PropagateSequence(*frames_, keyframes, data::Ontology::Rellis3d(),
                             *extractor_, options_, sink);
  }

  // Frame t at the DAVIS resize, as PropagateSequence resizes it.
  cv::Mat Resized(int t) {
    cv::Mat bgr = *frames_->Read(t);
    cv::Mat resized;
    cv::resize(bgr, resized,
               vit::DavisResizeTarget(bgr.rows, bgr.cols, options_.short_side),
               0, 0, cv::INTER_LINEAR);
    return resized;
  }

  // Features of frame t, as PropagateSequence computes them.
  features::FeatureMap Features(int t) {
    return *extractor_->Extract(Resized(t));
  }

  // Runs the flow method forward from keyframe k into `sink`, then sets up
  // the same by hand: DINO's propagator (its keyframe not yet set) and the
  // flow pass started at k, with the run's classes.
  struct FlowByHand {
    std::vector<int> class_ids;
    std::unique_ptr<LabelPropagator> propagator;
    std::unique_ptr<FlowGuidedPass> pass;
    cv::Size fine;
    cv::Mat Guide(PropagateSequenceTest& test, int t) const {
      return FrameGuide(test.Resized(t), fine, test.options_.flow.flow_scale);
    }
  };
  void RunFlowByHand(int k, RecordingSink& sink, FlowByHand& hand) {
    options_.method = PropagationMethod::kFlowGuided;
    auto summary = Run(Keyframes({k}), sink);
    ASSERT_TRUE(summary.ok()) << summary.status();
    ASSERT_EQ(sink.frames.size(), labels_.size());
    hand.class_ids = summary->class_ids;
    auto propagator =
        LabelPropagator::Create(options_.propagation, hand.class_ids);
    auto pass = FlowGuidedPass::Create(options_.flow,
                                       static_cast<int>(hand.class_ids.size()));
    ASSERT_TRUE(propagator.ok() && pass.ok());
    hand.propagator = std::move(*propagator);
    hand.pass = std::move(*pass);
    const features::FeatureMap key = Features(k);
    hand.fine = FineGridSize(key.grid_h, key.grid_w, key.patch_size,
                             options_.flow.stride);
    ASSERT_TRUE(hand.pass
                    ->Start(hand.Guide(*this, k),
                            OneHot(ResizeLabelsNearest(labels_[k], hand.fine),
                                   hand.class_ids))
                    .ok());
  }

  // Pixels whose labels differ between `sink` and a run from `keyframes`
  // with the current options, over the propagated frames after `from`.
  int LabelsThatDifferFrom(const RecordingSink& sink,
                           const std::vector<int>& keyframes, int from) {
    RecordingSink other;
    EXPECT_TRUE(Run(Keyframes(keyframes), other).ok());
    int differ = 0;
    for (size_t t = from + 1; t < other.frames.size(); ++t) {
      differ +=
          cv::countNonZero(other.frames[t].labels != sink.frames[t].labels);
    }
    return differ;
  }

  std::vector<cv::Mat> labels_;
  std::unique_ptr<MemoryFrames> frames_;
  std::unique_ptr<features::FeatureExtractor> extractor_;
  PropagateSequenceOptions options_;
};

TEST_F(PropagateSequenceTest, EmitsEveryFrameInPositionOrder) {
  for (PropagationMode mode :
       {PropagationMode::kForward, PropagationMode::kBidirectional}) {
    options_.mode = mode;
    RecordingSink sink;
    // Keyframes out of order, none at 0: frames 0-1 are propagated backward
    // yet emitted first.
    auto summary = Run(Keyframes({5, 2}), sink);
    ASSERT_TRUE(summary.ok()) << summary.status();
    EXPECT_EQ(summary->keyframes, (std::vector<int>{2, 5}));
    ASSERT_EQ(sink.frames.size(), 8u);
    for (int t = 0; t < 8; ++t) {
      const SequenceFrame& f = sink.frames[t];
      EXPECT_EQ(f.position, t);
      EXPECT_EQ(f.keyframe, t == 2 || t == 5);
      EXPECT_EQ(f.labels.size(), labels_[t].size());
      EXPECT_GE(f.confidence, 0.0f);
      EXPECT_LE(f.confidence, 1.0f);
      EXPECT_GE(f.seconds, 0.0);
      if (f.keyframe) {
        EXPECT_EQ(cv::countNonZero(f.labels != labels_[t]), 0);
        EXPECT_EQ(f.confidence, 1.0f);
      }
    }
  }
}

// Frame 3 between keyframes 2 and 5, built by hand from LabelPropagator:
// forward from 2 (push 3), backward from 5 (push 4, then 3), fused with
// weight (5 - 3) / 3. PropagateSequence runs the backward pass first and
// holds its map (rounded to half precision under kHalf, as by hand here);
// the result must be the same to the bit.
TEST_F(PropagateSequenceTest, BidirectionalMatchesTheTwoPassesByHand) {
  for (HeldMapPrecision held :
       {HeldMapPrecision::kFloat, HeldMapPrecision::kHalf}) {
    options_.mode = PropagationMode::kBidirectional;
    options_.held_maps = held;
    RecordingSink sink;
    auto summary = Run(Keyframes({2, 5}), sink);
    ASSERT_TRUE(summary.ok()) << summary.status();

    auto propagator =
        LabelPropagator::Create(options_.propagation, summary->class_ids);
    ASSERT_TRUE(propagator.ok());
    ASSERT_TRUE((*propagator)->SetKeyframe(Features(2), labels_[2]).ok());
    auto forward = (*propagator)->PushSoft(Features(3));
    ASSERT_TRUE(forward.ok());
    ASSERT_TRUE((*propagator)->SetKeyframe(Features(5), labels_[5]).ok());
    ASSERT_TRUE((*propagator)->PushSoft(Features(4)).ok());
    auto backward = (*propagator)->PushSoft(Features(3));
    ASSERT_TRUE(backward.ok());
    const nn::RowMatrix held_backward =
        held == HeldMapPrecision::kHalf
            ? nn::RowMatrix(backward->cast<Eigen::half>().cast<float>())
            : *backward;
    const nn::RowMatrix fused = FuseSoftLabels(
        *forward, held_backward, FusionRule::kTemporalDistance, 2.0f / 3.0f);
    const cv::Mat expected = (*propagator)->Decode(fused, labels_[3].size());
    EXPECT_EQ(cv::countNonZero(sink.frames[3].labels != expected), 0);
    EXPECT_EQ(sink.frames[3].confidence, MeanMaxProbability(fused));
    // The two passes' disagreement, measured before fusion; frames 3 and 4
    // alone lie between two keyframes.
    EXPECT_EQ(sink.frames[3].disagreement,
              PassDisagreement(*forward, held_backward));
    for (int t = 0; t < 8; ++t) {
      EXPECT_EQ(sink.frames[t].disagreement.has_value(), t == 3 || t == 4)
          << "frame " << t;
    }
  }
}

// The flow method's fused context (FlowGuidedOptions::fused_context_share)
// by hand: keyframe 2, forward; after each frame's Step, the FIFO entry
// DINO's propagator just pushed is relabelled with FusedContextLabels, so
// frame 4's vote reads frame 3's fused labels. Without the fused context
// the labels differ (the option is not a no-op here).
TEST_F(PropagateSequenceTest, FusedContextMatchesTheStepsByHand) {
  options_.flow.fused_context_share = 0.6f;
  options_.flow.motion_weight = 0.0f;  // MotionChannelsMatchTheStepsByHand
  RecordingSink sink;
  FlowByHand hand;
  ASSERT_NO_FATAL_FAILURE(RunFlowByHand(2, sink, hand));
  ASSERT_TRUE(hand.propagator->SetKeyframe(Features(2), labels_[2]).ok());
  for (int t = 3; t <= 4; ++t) {
    const features::FeatureMap f = Features(t);
    auto vote = hand.propagator->PushSoft(f);
    ASSERT_TRUE(vote.ok()) << vote.status();
    auto step =
        hand.pass->Step(hand.Guide(*this, t), *vote, f.grid_h, f.grid_w);
    ASSERT_TRUE(step.ok()) << step.status();
    if (t == 4) {
      const cv::Mat expected =
          DecodeFineLabels(*step, hand.fine, hand.class_ids, labels_[4].size());
      EXPECT_EQ(cv::countNonZero(sink.frames[4].labels != expected), 0);
      EXPECT_EQ(sink.frames[4].confidence, MeanMaxProbability(*step));
    }
    auto context = FusedContextLabels(
        *step, hand.fine, *hand.propagator->newest_context_labels(), f.grid_h,
        f.grid_w, f.patch_size, options_.flow.stride,
        options_.flow.fused_context_share);
    ASSERT_TRUE(context.ok()) << context.status();
    ASSERT_TRUE(hand.propagator->SetNewestContextLabels(*context).ok());
  }

  options_.flow.fused_context_share = 0.0f;
  EXPECT_GT(LabelsThatDifferFrom(sink, {2}, 2), 0);
}

// The flow method's motion channels (FlowGuidedOptions::motion_weight, on
// by default) by hand: keyframe 2, forward; each frame's features get the
// channels of its flow to the previous frame, and the keyframe, set again
// on the first frame, that frame's. Without them the labels differ (the
// option is not a no-op here).
TEST_F(PropagateSequenceTest, MotionChannelsMatchTheStepsByHand) {
  const float weight = options_.flow.motion_weight;
  ASSERT_GT(weight, 0.0f);
  // Also with track_keyframe: the track restarts from the keyframe set
  // again with the first frame's motion.
  for (bool track : {false, true}) {
    SCOPED_TRACE(track ? "track_keyframe" : "no tracking");
    options_.flow.track_keyframe = track;
    options_.flow.motion_weight = weight;
    RecordingSink sink;
    FlowByHand hand;
    ASSERT_NO_FATAL_FAILURE(RunFlowByHand(2, sink, hand));
    auto with_motion = [&](features::FeatureMap f, const cv::Mat& flow) {
      auto patches =
          WithMotionChannels(f.patches, f.grid_h, f.grid_w, f.patch_size,
                             options_.flow.stride, flow, weight);
      EXPECT_TRUE(patches.ok()) << patches.status();
      f.patches = *patches;
      return f;
    };
    for (int t = 3; t <= 4; ++t) {
      const cv::Mat guide = hand.Guide(*this, t);
      auto flow = hand.pass->FlowToPrevious(guide);
      ASSERT_TRUE(flow.ok()) << flow.status();
      const features::FeatureMap f = with_motion(Features(t), *flow);
      if (t == 3) {
        ASSERT_TRUE(
            hand.propagator
                ->SetKeyframe(with_motion(Features(2), *flow), labels_[2])
                .ok());
        ASSERT_TRUE(hand.pass
                        ->StartTracking(hand.propagator->keyframe_context(),
                                        f.grid_h, f.grid_w, f.patch_size)
                        .ok());
      }
      auto tracked = hand.pass->Track(guide);
      ASSERT_TRUE(tracked.ok()) << tracked.status();
      EXPECT_EQ(*tracked != nullptr, track);
      auto vote = hand.propagator->PushSoft(f, *tracked);
      ASSERT_TRUE(vote.ok()) << vote.status();
      auto step = hand.pass->Step(guide, *vote, f.grid_h, f.grid_w);
      ASSERT_TRUE(step.ok()) << step.status();
      const cv::Mat expected =
          DecodeFineLabels(*step, hand.fine, hand.class_ids, labels_[t].size());
      EXPECT_EQ(cv::countNonZero(sink.frames[t].labels != expected), 0)
          << "frame " << t;
      EXPECT_EQ(sink.frames[t].confidence, MeanMaxProbability(*step));
    }

    options_.flow.motion_weight = 0.0f;
    EXPECT_GT(LabelsThatDifferFrom(sink, {2}, 2), 0);
  }
}

// What holding the maps in half precision changes on a real clip: DAVIS
// blackswan frames 0-19 at 854 x 480, keyframes 0 and 19 (18 held maps),
// bidirectional, for both methods. A label can only change where the two
// largest fused scores lie within the rounding of the backward map
// (relative 2^-11) of each other. Measured: DINO 5 and flow-guided 0 of the
// 18 x 409,920 propagated pixels. The bound, 41 pixels a frame (1 in
// 10,000), caps what the change may cost a J score: 41 pixels of the
// object's union, under 0.001 for any object above 41,000 pixels.
TEST(HeldMapPrecisionTest, HalfPrecisionChangesAlmostNoLabelOnDavis) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::filesystem::path clip =
      data / "davis2016" / "JPEGImages" / "480p" / "blackswan";
  const std::filesystem::path masks =
      data / "davis2016" / "Annotations" / "480p" / "blackswan";
  constexpr int kFrames = 20;
  std::vector<cv::Mat> images;
  for (int t = 0; t < kFrames; ++t) {
    images.push_back(cv::imread(
        (clip / absl::StrFormat("%05d.jpg", t)).string(), cv::IMREAD_COLOR));
    ASSERT_FALSE(images.back().empty()) << "frame " << t;
  }
  std::vector<KeyframeLabels> keyframes;
  for (int k : {0, kFrames - 1}) {
    absl::StatusOr<cv::Mat> labels = data::ReadLabelMap(
        masks / absl::StrFormat("%05d.png", k), data::Ontology::Davis());
    ASSERT_TRUE(labels.ok()) << labels.status();
    keyframes.push_back({k, *labels, absl::StrCat("masks/", k)});
  }
  const MemoryFrames frames(std::move(images));
  auto extractor = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  for (PropagationMethod method :
       {PropagationMethod::kDino, PropagationMethod::kFlowGuided}) {
    std::vector<cv::Mat> labels[2];
    for (HeldMapPrecision held :
         {HeldMapPrecision::kFloat, HeldMapPrecision::kHalf}) {
      PropagateSequenceOptions options;
      options.mode = PropagationMode::kBidirectional;
      options.method = method;
      options.held_maps = held;
      RecordingSink sink;
      auto summary =
          PropagateSequence(frames, keyframes, data::Ontology::Davis(),
                            **extractor, options, sink);
      ASSERT_TRUE(summary.ok()) << summary.status();
      ASSERT_EQ(sink.frames.size(), static_cast<size_t>(kFrames));
      for (SequenceFrame& f : sink.frames) {
        labels[held == HeldMapPrecision::kHalf].push_back(f.labels);
      }
    }
    int changed = 0;
    for (int t = 0; t < kFrames; ++t) {
      const int frame_changed = cv::countNonZero(labels[0][t] != labels[1][t]);
      EXPECT_LE(frame_changed, 41) << "frame " << t;
      changed += frame_changed;
    }
    std::printf("%s: %d of %d pixels changed by half-precision held maps\n",
                PropagationMethodName(method), changed,
                (kFrames - 2) * 854 * 480);
  }
}

TEST_F(PropagateSequenceTest, SinkStopsTheRunBeforeTheNextFrame) {
  RecordingSink sink;
  sink.budget = 3;  // The keyframe and two propagated frames.
  auto summary = Run(Keyframes({0}), sink);
  EXPECT_EQ(summary.status().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(sink.frames.size(), 3u);
}

TEST_F(PropagateSequenceTest, BadKeyframes) {
  RecordingSink sink;
  EXPECT_THAT(Run({}, sink).status().message(), HasSubstr("no keyframes"));
  auto twice = Run(Keyframes({3, 3}), sink);
  EXPECT_EQ(twice.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(twice.status().message(), HasSubstr("keyframe 3"));
  std::vector<KeyframeLabels> outside_labels = Keyframes({0});
  outside_labels[0].position = 8;
  auto outside = Run(outside_labels, sink);
  EXPECT_EQ(outside.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(outside.status().message(), HasSubstr("8 frames"));
  std::vector<KeyframeLabels> small = Keyframes({1});
  cv::resize(small[0].labels, small[0].labels, cv::Size(48, 32), 0, 0,
             cv::INTER_NEAREST);
  auto size = Run(small, sink);
  EXPECT_EQ(size.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(size.status().message(), HasSubstr("masks/1 is 48x32"));
  std::vector<KeyframeLabels> empty = Keyframes({1});
  empty[0].labels.setTo(0);  // Void only.
  EXPECT_THAT(Run(empty, sink).status().message(),
              HasSubstr("no non-void class"));
  EXPECT_TRUE(sink.frames.empty());
}

TEST(PassDisagreementTest, OneMinusTheMeanIouOfTheArgmaxRegions) {
  // Argmaxes a = 0 0 0 1 1 2 and b = 0 0 1 1 1 1 (rows of 3 channels).
  nn::RowMatrix a(6, 3), b(6, 3);
  a << 1, 0, 0, 1, 0, 0, 0.6f, 0.4f, 0, 0, 1, 0, 0, 1, 0, 0, 0.2f, 0.8f;
  b << 1, 0, 0, 1, 0, 0, 0.4f, 0.6f, 0, 0, 1, 0, 0, 1, 0, 0, 0.9f, 0.1f;
  // IoU: class 0 2/3, class 1 2/4, class 2 0/1.
  EXPECT_FLOAT_EQ(PassDisagreement(a, b), 1.0f - (2.0f / 3 + 0.5f + 0) / 3);
  EXPECT_FLOAT_EQ(PassDisagreement(b, a), PassDisagreement(a, b));
  EXPECT_EQ(PassDisagreement(a, a), 0.0f);
  // A class neither argmax holds does not count: one channel of two.
  nn::RowMatrix c(2, 2), d(2, 2);
  c << 1, 0, 1, 0;
  d << 1, 0, 0.2f, 0.1f;
  EXPECT_EQ(PassDisagreement(c, d), 0.0f);
  EXPECT_EQ(PassDisagreement(nn::RowMatrix(0, 2), nn::RowMatrix(0, 2)), 0.0f);
}

TEST(FuseSoftLabelsTest, TemporalDistanceAndConfidence) {
  nn::RowMatrix f(2, 2), b(2, 2);
  f << 0.9f, 0.1f, 0.0f, 0.0f;
  b << 0.4f, 0.6f, 0.0f, 0.0f;
  const nn::RowMatrix d =
      FuseSoftLabels(f, b, FusionRule::kTemporalDistance, 0.25f);
  EXPECT_NEAR(d(0, 0), 0.25f * 0.9f + 0.75f * 0.4f, 1e-6f);
  EXPECT_NEAR(d(0, 1), 0.25f * 0.1f + 0.75f * 0.6f, 1e-6f);
  // Confidence: weights 0.9 and 0.6 (each map's max), whatever the time.
  const nn::RowMatrix c = FuseSoftLabels(f, b, FusionRule::kConfidence, 0.25f);
  EXPECT_NEAR(c(0, 0), (0.9f * 0.9f + 0.6f * 0.4f) / 1.5f, 1e-6f);
  EXPECT_NEAR(c(0, 1), (0.9f * 0.1f + 0.6f * 0.6f) / 1.5f, 1e-6f);
  EXPECT_EQ(c.row(1).sum(), 0.0f);
}

TEST(ParseTest, ModesFusionKeyframes) {
  EXPECT_EQ(*ParsePropagationMode("forward"), PropagationMode::kForward);
  EXPECT_EQ(*ParsePropagationMode("bidirectional"),
            PropagationMode::kBidirectional);
  EXPECT_FALSE(ParsePropagationMode("both").ok());
  EXPECT_EQ(*ParseFusionRule("distance"), FusionRule::kTemporalDistance);
  EXPECT_FALSE(ParseFusionRule("x").ok());
  EXPECT_EQ(*ParsePropagationMethod("dino"), PropagationMethod::kDino);
  EXPECT_EQ(*ParsePropagationMethod("flow"), PropagationMethod::kFlowGuided);
  EXPECT_FALSE(ParsePropagationMethod("optical").ok());
  EXPECT_STREQ(PropagationMethodName(PropagationMethod::kFlowGuided), "flow");
  EXPECT_EQ(*ParseKeyframes("0,12,40"), (std::vector<int>{0, 12, 40}));
  EXPECT_FALSE(ParseKeyframes("0,-1").ok());
  EXPECT_FALSE(ParseKeyframes("a").ok());
}

}  // namespace
}  // namespace transeg::propagation
