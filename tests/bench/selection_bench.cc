// File: tests/bench/selection_bench.cc
//
// Farthest point sampling at pool scale (design.md §1.2: O(N*k*d) time,
// O(N*d) memory). Two kinds of pool:
//   gaussian  i.i.d. N(0, 1) descriptors: no structure, so the
//             triangle-inequality skip almost never applies (worst case).
//   video     descriptors of frames of many videos: each sequence is a random
//             walk (consecutive frames are similar) around its own centre, as
//             real frame descriptors are.
// Arguments: N, d, budget, threads. Counters: ns per (frame x pick), the
// pool's size and the process's peak resident memory (a running maximum over
// the process: run one benchmark alone to read its own peak).
//
// BM_KeyframesVsRandom/<clip>/<K> measures whether selection beats random
// keyframes downstream: K keyframes per sequence from FPS on builtin pooled
// patch descriptors (4 x 8, standardised per channel), from K evenly spaced
// frames, and from frame 0 plus K-1 random frames (seeds 1..5); each set
// gets its ground-truth labels, which DINO label propagation (core/
// propagation, builtin features) carries through every batch: forward from
// the keyframe to the next one, backward to the previous batch's end for
// frames before the first keyframe. Score over all frames (keyframes
// included, with their own labels): mIoU on synthetic off-road sequences
// (RELLIS-3D ids, void excluded), J&F mean (region J, boundary F) on DAVIS.
//
//   build-sel/tests/bench/selection_bench --benchmark_filter=Fps
//   build-sel/tests/bench/selection_bench --benchmark_filter=Keyframes
#include <sys/resource.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/types/span.h"
#include "benchmark/benchmark.h"
#include "core/data/synthetic.h"
#include "core/eval/confusion_matrix.h"
#include "core/eval/davis.h"
#include "core/features/feature_extractor.h"
#include "core/propagation/label_propagator.h"
#include "core/selection/descriptors.h"
#include "core/selection/fps.h"
#include "core/selection/propagation_keyframes.h"
#include "core/selection/sequence_selection.h"
#include "core/selection/students.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace transeg::selection {
namespace {

nn::RowMatrix GaussianPool(int64_t n, int d) {
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.0f, 1.0f);
  nn::RowMatrix x(n, d);
  for (int64_t i = 0; i < n * d; ++i) x.data()[i] = g(rng);
  return x;
}

// Sequences of 500 frames: centre ~ N(0, 4 I), then a random walk of step
// N(0, 0.05^2 I) per frame.
nn::RowMatrix VideoPool(int64_t n, int d) {
  std::mt19937 rng(8);
  std::normal_distribution<float> g(0.0f, 1.0f);
  nn::RowMatrix x(n, d);
  Eigen::VectorXf cur(d);
  for (int64_t i = 0; i < n; ++i) {
    if (i % 500 == 0) {
      for (int j = 0; j < d; ++j) cur(j) = 2.0f * g(rng);
    } else {
      for (int j = 0; j < d; ++j) cur(j) += 0.05f * g(rng);
    }
    x.row(i) = cur.transpose();
  }
  return x;
}

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // KiB on Linux.
}

template <bool kVideo>
void BM_Fps(benchmark::State& state) {
  const int64_t n = state.range(0);
  const int d = static_cast<int>(state.range(1));
  const int budget = static_cast<int>(state.range(2));
  FpsOptions options;
  options.num_threads = static_cast<int>(state.range(3));
  const nn::RowMatrix x = kVideo ? VideoPool(n, d) : GaussianPool(n, d);
  for (auto _ : state) {
    auto picks = FarthestPointSampling(x, {}, budget, options);
    if (!picks.ok()) {
      state.SkipWithError(std::string(picks.status().message()).c_str());
      return;
    }
    benchmark::DoNotOptimize(picks->back().score);
  }
  state.counters["ns_per_frame_pick"] =
      benchmark::Counter(static_cast<double>(n) * budget,
                         benchmark::Counter::kIsIterationInvariantRate |
                             benchmark::Counter::kInvert);
  state.counters["pool_MiB"] =
      static_cast<double>(n) * d * sizeof(float) / (1024.0 * 1024.0);
  state.counters["peak_rss_MiB"] = PeakRssMiB();
}

void Args(benchmark::internal::Benchmark* b) {
  // The two targets, 1 and 2 threads.
  for (int t : {1, 2}) b->Args({100000, 384, 744, t});
  b->Args({1000000, 384, 100, 2});
  // Scaling: N, d and budget each varied around 10k x 384 x 100.
  for (int n : {10000, 30000, 100000, 300000}) b->Args({n, 384, 100, 2});
  for (int d : {64, 192, 768}) b->Args({100000, d, 100, 2});
  for (int k : {25, 200, 400}) b->Args({100000, 384, k, 2});
  b->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
}

BENCHMARK(BM_Fps<false>)->Name("BM_FpsGaussian")->Apply(Args);
BENCHMARK(BM_Fps<true>)->Name("BM_FpsVideo")->Apply(Args);

// One video with per-frame ground truth.
struct Clip {
  std::vector<cv::Mat> images;  // BGR.
  std::vector<cv::Mat> labels;  // CV_8UC1 ids.
  std::vector<cv::Mat> depth;   // CV_32FC1 metres (synthetic only; 0 = sky).
  bool davis = false;           // Binary object masks: score J&F.
};

absl::StatusOr<Clip> SyntheticClip(uint64_t seed) {
  data::SyntheticOptions o;
  o.num_frames = 120;
  o.width = 320;
  o.height = 192;
  o.difficulty = 0.5;
  o.seed = seed;
  auto seq = data::SyntheticSequence::Create(o);
  if (!seq.ok()) return seq.status();
  Clip clip;
  for (int i = 0; i < o.num_frames; ++i) {
    auto f = seq->Frame(i);
    if (!f.ok()) return f.status();
    clip.images.push_back(f->image);
    clip.labels.push_back(f->labels);
    clip.depth.push_back(f->depth);
  }
  return clip;
}

// A DAVIS-2016 sequence at half resolution (427 x 240), masks 255 -> 1.
absl::StatusOr<Clip> DavisClip(const std::string& name) {
  const char* env = std::getenv("TRANSEG_SAMPLE_DATA");
  const std::filesystem::path root =
      std::filesystem::path(env ? env : "../shared/data") / "davis2016";
  Clip clip;
  clip.davis = true;
  for (int i = 0;; ++i) {
    char stem[16];
    std::snprintf(stem, sizeof(stem), "%05d", i);
    const auto jpg =
        root / "JPEGImages/480p" / name / (std::string(stem) + ".jpg");
    if (!std::filesystem::exists(jpg)) break;
    cv::Mat img = cv::imread(jpg.string(), cv::IMREAD_COLOR);
    cv::Mat mask = cv::imread(
        (root / "Annotations/480p" / name / (std::string(stem) + ".png"))
            .string(),
        cv::IMREAD_GRAYSCALE);
    if (img.empty() || mask.empty()) {
      return absl::NotFoundError("unreadable DAVIS frame " + jpg.string());
    }
    cv::resize(img, img, cv::Size(427, 240), 0, 0, cv::INTER_AREA);
    cv::resize(mask, mask, cv::Size(427, 240), 0, 0, cv::INTER_NEAREST);
    clip.images.push_back(img);
    clip.labels.push_back(mask > 127);
    clip.labels.back() /= 255;
  }
  if (clip.images.empty()) {
    return absl::NotFoundError("DAVIS sequence not found: " + name +
                               " (set TRANSEG_SAMPLE_DATA)");
  }
  return clip;
}

// Propagated labels of every frame and their soft maps ([positions,
// classes]; a keyframe's is one certain row: it carries its annotation).
struct Propagated {
  std::vector<cv::Mat> labels;
  std::vector<nn::RowMatrix> soft;
};

// Propagates the keyframes' ground truth through their batches.
absl::StatusOr<Propagated> PropagateKeyframes(
    const Clip& clip, const std::vector<features::FeatureMap>& feats,
    absl::Span<const int> keyframes) {
  const int n = static_cast<int>(clip.images.size());
  auto batches =
      SplitIntoBatches(n, std::vector<int>(keyframes.begin(), keyframes.end()));
  if (!batches.ok()) return batches.status();
  std::vector<int> ids;
  std::vector<bool> seen(256, false);
  for (const cv::Mat& l : clip.labels) {
    for (auto it = l.begin<uint8_t>(); it != l.end<uint8_t>(); ++it) {
      if (!seen[*it] && (clip.davis || *it != 0)) ids.push_back(*it);
      seen[*it] = true;
    }
  }
  std::sort(ids.begin(), ids.end());
  propagation::PropagationOptions po;
  po.num_threads = 2;
  auto prop = propagation::LabelPropagator::Create(po, ids);
  if (!prop.ok()) return prop.status();
  Propagated out;
  out.labels.resize(n);
  out.soft.resize(n);
  for (const Batch& b : *batches) {
    out.labels[b.keyframe] = clip.labels[b.keyframe];
    out.soft[b.keyframe] = nn::RowMatrix::Zero(1, 1);
    out.soft[b.keyframe](0, 0) = 1.0f;
    for (int dir : {+1, -1}) {
      auto st =
          (*prop)->SetKeyframe(feats[b.keyframe], clip.labels[b.keyframe]);
      if (!st.ok()) return st;
      for (int t = b.keyframe + dir; t >= b.begin && t < b.end; t += dir) {
        auto f = (*prop)->Push(feats[t], clip.labels[t].size());
        if (!f.ok()) return f.status();
        out.labels[t] = f->labels;
        out.soft[t] = std::move(f->soft);
      }
    }
  }
  return out;
}

// Propagates the keyframes' ground truth and scores every frame: mIoU
// (synthetic) or J&F mean (DAVIS).
absl::StatusOr<double> PropagateAndScore(
    const Clip& clip, const std::vector<features::FeatureMap>& feats,
    const std::vector<int>& keyframes) {
  const int n = static_cast<int>(clip.images.size());
  auto propagated = PropagateKeyframes(clip, feats, keyframes);
  if (!propagated.ok()) return propagated.status();
  const std::vector<cv::Mat>& pred = propagated->labels;
  if (clip.davis) {
    double j = 0, f = 0;
    for (int t = 0; t < n; ++t) {
      j += eval::RegionSimilarity(clip.labels[t], pred[t]);
      f += eval::BoundaryMeasure(clip.labels[t], pred[t]);
    }
    return (j + f) / (2.0 * n);
  }
  eval::ConfusionMatrix cm(35, {0});
  for (int t = 0; t < n; ++t) {
    auto st = cm.Add(clip.labels[t], pred[t]);
    if (!st.ok()) return st;
  }
  return eval::ComputeScores(cm).mean_iou;
}

const Clip* GetClip(int id) {
  // 0..2: synthetic seeds 1..3; 3..5: DAVIS blackswan, car-shadow, cows.
  static std::map<int, Clip>* cache = new std::map<int, Clip>();
  auto it = cache->find(id);
  if (it != cache->end()) return &it->second;
  static const char* kDavis[] = {"blackswan", "car-shadow", "cows"};
  absl::StatusOr<Clip> clip = id < 3
                                  ? SyntheticClip(static_cast<uint64_t>(id + 1))
                                  : DavisClip(kDavis[id - 3]);
  if (!clip.ok()) return nullptr;
  return &cache->emplace(id, std::move(*clip)).first->second;
}

void BM_KeyframesVsRandom(benchmark::State& state) {
  const Clip* clip = GetClip(static_cast<int>(state.range(0)));
  const int k = static_cast<int>(state.range(1));
  if (clip == nullptr) {
    state.SkipWithError("clip unavailable (DAVIS needs ../shared/data)");
    return;
  }
  auto extractor = features::CreateFeatureExtractor("builtin");
  if (!extractor.ok()) {
    state.SkipWithError("no builtin extractor");
    return;
  }
  const int n = static_cast<int>(clip->images.size());
  std::vector<features::FeatureMap> feats;
  for (const cv::Mat& img : clip->images)
    feats.push_back(*(*extractor)->Extract(img));
  auto describer = CreateFrameDescriber({DescriptorKind::kPooledPatches, 4, 8},
                                        nullptr, extractor->get());
  auto phi = DescribeFrames(**describer, clip->images, 2);
  if (!describer.ok() || !phi.ok() ||
      !StandardisePerChannel((*describer)->cells_per_channel(), &*phi).ok()) {
    state.SkipWithError("descriptors failed");
    return;
  }
  for (auto _ : state) {
    auto picks = FarthestPointSampling(*phi, {}, k, {});
    std::vector<int> selected;
    for (const Pick& p : *picks) selected.push_back(p.index);
    const std::vector<int> uniform = UniformKeyframes(n, k);
    const double s_sel = *PropagateAndScore(*clip, feats, selected);
    const double s_uni = *PropagateAndScore(*clip, feats, uniform);
    // Not in the paper: FPS on [Phi, c * t / n], time as one more dimension
    // whose range c = sqrt(2 * d) is the typical distance of standardised
    // descriptors, so temporal gaps count as much as appearance.
    nn::RowMatrix timed(n, phi->cols() + 1);
    timed.leftCols(phi->cols()) = *phi;
    const float c = std::sqrt(2.0f * static_cast<float>(phi->cols()));
    for (int t = 0; t < n; ++t) timed(t, phi->cols()) = c * t / n;
    auto timed_picks = FarthestPointSampling(timed, {}, k, {});
    std::vector<int> timed_keys;
    for (const Pick& p : *timed_picks) timed_keys.push_back(p.index);
    state.counters["selected_with_time"] =
        *PropagateAndScore(*clip, feats, timed_keys);
    {
      // Eq. 3 in two rounds (ceil(K/2), K) with the segmentation student:
      // the annotator labels R_A (here: its ground truth), propagation
      // carries the labels, E(i) = mean entropy of frame i's soft labels.
      // lambda 30: entropies are O(0.1..1), distances O(10..40); untuned.
      LabelEntropyStudent student(
          [&](absl::Span<const int> keys)
              -> absl::StatusOr<std::vector<nn::RowMatrix>> {
            auto p = PropagateKeyframes(*clip, feats, keys);
            if (!p.ok()) return p.status();
            return std::move(p->soft);
          },
          LabelUncertaintyMeasure::kEntropy);
      RoundsOptions rounds;
      rounds.schedule = {(k + 1) / 2, k};
      rounds.lambda = 30.0;
      auto r = SelectInRounds(*phi, &student, rounds);
      if (!r.ok()) {
        state.SkipWithError(std::string(r.status().message()).c_str());
        return;
      }
      std::vector<int> keys;
      for (const Pick& p : r->picks) keys.push_back(p.index);
      state.counters["selected_label_entropy"] =
          *PropagateAndScore(*clip, feats, keys);
    }
    std::vector<double> rnd;
    for (unsigned seed = 1; seed <= 5; ++seed) {
      std::mt19937 rng(seed);
      std::vector<int> rest(n - 1);
      for (int i = 1; i < n; ++i) rest[i - 1] = i;
      std::shuffle(rest.begin(), rest.end(), rng);
      std::vector<int> keys = {0};
      keys.insert(keys.end(), rest.begin(), rest.begin() + (k - 1));
      rnd.push_back(*PropagateAndScore(*clip, feats, keys));
    }
    if (!clip->depth.empty()) {
      // Eq. 3 in two rounds (ceil(K/2), K): a ridge depth student on the
      // builtin patch features, trained on R_A, against a stand-in teacher:
      // the synthetic ground-truth disparity 1/z (0 on sky), as no trained
      // SDE weights exist here. lambda 300 = Hoyer's 1000 scaled by
      // sqrt(768 / 8192), the ratio of descriptor norms; not tuned.
      std::vector<nn::Vector> targets;
      for (int t = 0; t < n; ++t) {
        cv::Mat disparity(clip->depth[t].size(), CV_32FC1);
        for (int y = 0; y < disparity.rows; ++y) {
          for (int x = 0; x < disparity.cols; ++x) {
            const float z = clip->depth[t].at<float>(y, x);
            disparity.at<float>(y, x) = z > 0 ? 1.0f / z : 0.0f;
          }
        }
        targets.push_back(
            *PseudoDepthTarget(disparity, feats[t].grid_h, feats[t].grid_w));
      }
      auto student = DepthStudent::Create(feats, targets, {});
      RoundsOptions rounds;
      rounds.schedule = {(k + 1) / 2, k};
      rounds.lambda = 300.0;
      auto r = SelectInRounds(*phi, student->get(), rounds);
      if (!student.ok() || !r.ok()) {
        state.SkipWithError("depth-student rounds failed");
        return;
      }
      std::vector<int> keys;
      for (const Pick& p : r->picks) keys.push_back(p.index);
      state.counters["selected_depth_student"] =
          *PropagateAndScore(*clip, feats, keys);
    }
    double mean = 0;
    for (double r : rnd) mean += r / rnd.size();
    double var = 0;
    for (double r : rnd) var += (r - mean) * (r - mean) / (rnd.size() - 1);
    std::vector<int> sorted = selected;
    std::sort(sorted.begin(), sorted.end());
    state.SetLabel(absl::StrCat("fps_picks ", absl::StrJoin(sorted, ",")));
    state.counters["selected"] = s_sel;
    state.counters["uniform"] = s_uni;
    state.counters["random_mean"] = mean;
    state.counters["random_sd"] = std::sqrt(var);
    state.counters["random_min"] = *std::min_element(rnd.begin(), rnd.end());
    state.counters["random_max"] = *std::max_element(rnd.begin(), rnd.end());
    state.counters["frames"] = n;
  }
}
BENCHMARK(BM_KeyframesVsRandom)
    ->ArgsProduct({{0, 1, 2, 3, 4, 5}, {3, 6, 10}})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

// DAVIS blackswan, car-shadow and cows as one pool with a global budget of
// 3K (SelectGlobal: frame 0 of each sequence, then FPS over the union on
// descriptors standardised over the pool), against 3K random frames (frame 0
// of each sequence plus 3K-3 drawn over the pool, seeds 1..5) and K evenly
// spaced per sequence. Score: mean over the three sequences of J&F.
void BM_DavisPoolVsRandom(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  std::vector<const Clip*> clips;
  for (int id : {3, 4, 5}) clips.push_back(GetClip(id));
  for (const Clip* c : clips) {
    if (c == nullptr) {
      state.SkipWithError("DAVIS unavailable (needs ../shared/data)");
      return;
    }
  }
  auto extractor = features::CreateFeatureExtractor("builtin");
  if (!extractor.ok()) {
    state.SkipWithError("no builtin extractor");
    return;
  }
  auto describer = CreateFrameDescriber({DescriptorKind::kPooledPatches, 4, 8},
                                        nullptr, extractor->get());
  std::vector<std::vector<features::FeatureMap>> feats(clips.size());
  std::vector<cv::Mat> all;
  std::vector<int> lengths;
  for (size_t s = 0; s < clips.size(); ++s) {
    for (const cv::Mat& img : clips[s]->images) {
      feats[s].push_back(*(*extractor)->Extract(img));
      all.push_back(img);
    }
    lengths.push_back(static_cast<int>(clips[s]->images.size()));
  }
  auto phi = DescribeFrames(**describer, all, 2);
  if (!phi.ok() ||
      !StandardisePerChannel((*describer)->cells_per_channel(), &*phi).ok()) {
    state.SkipWithError("descriptors failed");
    return;
  }
  const int budget = 3 * k;
  // Mean J&F over sequences of per-sequence keyframe lists.
  auto score = [&](const std::vector<std::vector<int>>& keys) {
    double sum = 0;
    for (size_t s = 0; s < clips.size(); ++s) {
      sum += *PropagateAndScore(*clips[s], feats[s], keys[s]);
    }
    return sum / static_cast<double>(clips.size());
  };
  for (auto _ : state) {
    auto sel = SelectGlobal(*phi, {}, lengths, budget, {});
    if (!sel.ok()) {
      state.SkipWithError("SelectGlobal failed");
      return;
    }
    std::vector<std::vector<int>> keys(clips.size());
    std::string label = "per_sequence";
    for (const SequenceSelection& q : *sel) {
      for (const Pick& p : q.picks) keys[q.sequence].push_back(p.index);
      absl::StrAppend(&label, " ", q.picks.size());
    }
    state.SetLabel(label);
    state.counters["selected_global"] = score(keys);
    std::vector<std::vector<int>> uniform(clips.size());
    for (size_t s = 0; s < clips.size(); ++s) {
      for (int i = 0; i < k; ++i) uniform[s].push_back(i * lengths[s] / k);
    }
    state.counters["uniform"] = score(uniform);
    std::vector<double> rnd;
    for (unsigned seed = 1; seed <= 5; ++seed) {
      std::mt19937 rng(seed);
      std::vector<std::pair<int, int>> rest;  // (sequence, frame), frame > 0.
      for (size_t s = 0; s < clips.size(); ++s) {
        for (int i = 1; i < lengths[s]; ++i) rest.emplace_back(s, i);
      }
      std::shuffle(rest.begin(), rest.end(), rng);
      std::vector<std::vector<int>> r(clips.size(), std::vector<int>{0});
      for (int j = 0; j < budget - 3; ++j) {
        r[rest[j].first].push_back(rest[j].second);
      }
      rnd.push_back(score(r));
    }
    double mean = 0;
    for (double r : rnd) mean += r / rnd.size();
    double var = 0;
    for (double r : rnd) var += (r - mean) * (r - mean) / (rnd.size() - 1);
    state.counters["random_mean"] = mean;
    state.counters["random_sd"] = std::sqrt(var);
  }
}
BENCHMARK(BM_DavisPoolVsRandom)
    ->Arg(3)
    ->Arg(6)
    ->Arg(10)
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

}  // namespace
}  // namespace transeg::selection

BENCHMARK_MAIN();
