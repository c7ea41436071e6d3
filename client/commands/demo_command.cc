// `transeg demo`: the main job, end to end, through the real gRPC services
// (embedded by default, or --server). For a synthetic off-road sequence
// (seeded, core/data) and, when the sample data is present, the DAVIS
// blackswan sequence and the RUGD creek clip (24 annotated frames of an
// off-road drive), it:
//   1. uploads the frames (resumable: a re-run sends nothing),
//   2. picks keyframes with automatic data selection (SelectFrames, the
//      service's default strategy: least predicted propagation error); a
//      store whose sequence holds annotations that are not picks (an
//      earlier demo's, whose picks a later version replaced) seeds that
//      selection, which the demo prints and the report says,
//   3. annotates them from ground truth, as a simulated annotator would
//      (SubmitMasks), and uploads the ground truth of every frame for
//      scoring (SubmitMasks, kind GROUND_TRUTH, what CI does),
//   4. propagates the masks to every frame (Propagate, bidirectional, the
//      model's default method),
//   5. scores the stored results against the ground truth (Score),
//   6. for comparison, runs 3-5 from evenly spaced keyframes (frame
//      i * n / K, the same K) on a copy of the sequence named
//      "<sequence>-uniform" (its own annotations, so the picked sequence's
//      next rounds are not seeded by them),
// then downloads the stored results (GetSegmentation) and, when --model
// names a ViT of the server's model directory (--model-dir for the
// embedded server), fetches the attention figures of the first keyframe
// (ExtractFeatures, attention_maps), and writes an HTML report
// (client/io/demo_report.h), printing where it is.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <iterator>
#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "client/io/demo_report.h"
#include "client/io/progress_bar.h"
#include "client/rpc/uploader.h"
#include "core/data/datasets.h"
#include "core/data/ontology.h"
#include "core/data/synthetic.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/selection/propagation_keyframes.h"
#include "core/util/elapsed.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"

namespace transeg::client {
namespace {

// One sequence the demo runs the loop on: its frames and ground-truth label
// files, in index order.
struct DemoInput {
  std::string sequence_id;
  std::string source;
  const data::Ontology* ontology = nullptr;
  std::vector<std::filesystem::path> frames;
  std::vector<std::filesystem::path> labels;
  bool score_jf = false;
};

std::vector<std::filesystem::path> SortedFiles(const std::filesystem::path& dir,
                                               const std::string& extension) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.path().extension() == extension) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

// A sample-data folder to use: --`flag` DIR, else
// $TRANSEG_SAMPLE_DATA/`name`, else ../shared/data/`name`, the first that
// holds `marker`; nullopt when none does or --no-`flag` is given.
std::optional<std::filesystem::path> SampleRoot(const CommandLine& line,
                                                const std::string& flag,
                                                const std::string& name,
                                                const std::string& marker) {
  if (line.Has("no-" + flag)) return std::nullopt;
  std::vector<std::filesystem::path> candidates;
  if (line.Has(flag)) {
    candidates.push_back(line.Get(flag));
  } else {
    if (const char* env = std::getenv("TRANSEG_SAMPLE_DATA")) {
      candidates.push_back(std::filesystem::path(env) / name);
    }
    candidates.push_back(std::filesystem::path("../shared/data") / name);
  }
  for (const auto& dir : candidates) {
    if (std::filesystem::is_directory(dir / marker)) return dir;
  }
  return std::nullopt;
}

// " 0 16 33", for the progress lines.
std::string JoinIndices(const std::vector<int64_t>& indices) {
  return indices.empty() ? "" : absl::StrCat(" ", absl::StrJoin(indices, " "));
}

// Times `stage` into `timings`.
absl::Status Timed(const std::string& stage, std::vector<StageTiming>& timings,
                   const std::function<absl::Status()>& body) {
  const auto start = std::chrono::steady_clock::now();
  absl::Status status = body();
  timings.push_back({stage, SecondsSince(start)});
  return status;
}

// Submits the ground-truth ids (`labels`, one per frame) of `indices` as
// masks of `kind`.
absl::Status SubmitLabels(Client& client, const DemoInput& input,
                          const std::vector<cv::Mat>& labels,
                          const std::vector<int64_t>& indices,
                          v1::MaskKind kind, const std::string& author,
                          bool show_progress) {
  std::unique_ptr<Client::MaskStream> stream = client.StartSubmitMasks();
  ProgressBar progress(
      absl::StrCat(
          kind == v1::MASK_KIND_GROUND_TRUTH ? "ground truth " : "annotate ",
          input.sequence_id),
      static_cast<int64_t>(indices.size()));
  for (int64_t index : indices) {
    const cv::Mat& ids = labels[index];
    std::vector<uchar> png;
    if (!cv::imencode(".png", ids, png)) {
      return absl::InternalError("PNG encoding of a label map failed");
    }
    v1::Mask mask;
    mask.set_sequence_id(input.sequence_id);
    mask.set_index(index);
    mask.mutable_labels()->set_width(ids.cols);
    mask.mutable_labels()->set_height(ids.rows);
    mask.mutable_labels()->set_png(png.data(), png.size());
    mask.set_ontology(input.ontology->name());
    mask.set_annotator(author);
    mask.set_kind(kind);
    if (!stream->Write(mask)) break;  // Finish says why.
    if (show_progress) progress.Advance(1, static_cast<int64_t>(png.size()));
  }
  TRANSEG_RETURN_IF_ERROR(stream->Finish().status());
  if (show_progress) progress.Finish();
  return absl::OkStatus();
}

// Whether the server serves `model` as a ViT (ListModels' kind "vit").
// Errors: those of ListModels; NOT_FOUND when the server has no model of
// that name (the message lists the ones it has).
absl::StatusOr<bool> ServesVit(Client& client, const std::string& model) {
  TRANSEG_ASSIGN_OR_RETURN(const v1::ModelList list, client.ListModels());
  std::string names;
  for (const v1::ModelInfo& info : list.models()) {
    if (info.name() == model) return info.kind() == "vit";
    absl::StrAppend(&names, names.empty() ? "" : ", ", info.name());
  }
  return absl::NotFoundError(
      absl::StrCat("the server has no model \"", model, "\"; it has: ", names));
}

// The mean attention figures of frame `index` of `input` from `model`
// (ExtractFeatures with attention_maps, the frame at its own size).
absl::StatusOr<DemoAttentionFigures> FetchAttention(Client& client,
                                                    const DemoInput& input,
                                                    int64_t index,
                                                    const std::string& model) {
  v1::ExtractFeaturesRequest request;
  TRANSEG_ASSIGN_OR_RETURN(*request.mutable_image(),
                           io::ReadFileBytes(input.frames[index]));
  request.set_model(model);
  request.set_attention_maps(true);
  TRANSEG_ASSIGN_OR_RETURN(v1::ExtractFeaturesResponse response,
                           client.ExtractFeatures(request));
  for (v1::AttentionMap& map : *response.mutable_attention_maps()) {
    if (map.name() != "mean") continue;
    return DemoAttentionFigures{
        .frame = index,
        .model = response.model(),
        .heatmap_png = std::move(*map.mutable_heatmap_png()),
        .mask_png = std::move(*map.mutable_mask_png())};
  }
  return absl::DataLossError(
      absl::StrCat("ExtractFeatures of ", input.sequence_id, "/", index,
                   " returned no \"mean\" attention map"));
}

// Uploads `input`'s frames under input.sequence_id (resumable).
absl::Status UploadInput(Client& client, const DemoInput& input,
                         bool show_progress) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<FrameSource> source,
                           OpenFrameSource(input.frames.front().parent_path()));
  UploadOptions upload;
  upload.sequence_id = input.sequence_id;
  upload.camera_id = "demo";
  upload.show_progress = show_progress;
  TRANSEG_ASSIGN_OR_RETURN(const UploadReport report,
                           UploadFrames(client, *source, upload));
  std::printf("      sent %lld frames (%.1f MB), %lld already stored\n",
              static_cast<long long>(report.frames_sent),
              report.bytes_sent / 1e6,
              static_cast<long long>(report.frames_skipped));
  return absl::OkStatus();
}

// Annotates `keyframes` from `ground_truth` (the simulated annotator),
// uploads the ground truth of every frame, propagates bidirectionally from
// exactly those keyframes with `model` and its default method, and scores
// the stored results. Returns the Score reply; `served_model` gets the name
// the server reports.
absl::StatusOr<v1::ScoreReport> PropagateAndScore(
    Client& client, const DemoInput& input,
    const std::vector<cv::Mat>& ground_truth,
    const std::vector<int64_t>& keyframes, const std::string& model,
    bool show_progress, const std::string& stage,
    std::vector<StageTiming>& timings, std::string* served_model) {
  const std::string& id = input.sequence_id;
  const int64_t n = static_cast<int64_t>(input.frames.size());
  std::vector<int64_t> all(n);
  for (int64_t i = 0; i < n; ++i) all[i] = i;
  TRANSEG_RETURN_IF_ERROR(Timed(
      absl::StrCat(stage, ": annotate keyframes (simulated)"), timings, [&] {
        return SubmitLabels(client, input, ground_truth, keyframes,
                            v1::MASK_KIND_ANNOTATION, "demo-annotator",
                            show_progress);
      }));
  TRANSEG_RETURN_IF_ERROR(
      Timed(absl::StrCat(stage, ": upload ground truth"), timings, [&] {
        return SubmitLabels(client, input, ground_truth, all,
                            v1::MASK_KIND_GROUND_TRUTH, "demo-ci",
                            show_progress);
      }));
  std::printf("[%s] propagate (bidirectional) from keyframes%s\n", id.c_str(),
              JoinIndices(keyframes).c_str());
  TRANSEG_RETURN_IF_ERROR(
      Timed(absl::StrCat(stage, ": propagate"), timings, [&] {
        v1::PropagateRequest request;
        request.set_sequence_id(id);
        request.set_model(model);
        request.set_mode(v1::PROPAGATION_MODE_BIDIRECTIONAL);
        // Exactly these keyframes, whatever else an earlier run annotated.
        for (int64_t k : keyframes) request.add_keyframes(k);
        ProgressBar progress(absl::StrCat("propagate ", id), n);
        TRANSEG_RETURN_IF_ERROR(
            client.Propagate(request, [&](v1::FrameSegmentation& frame) {
              *served_model = frame.model();
              if (show_progress)
                progress.Advance(1, frame.labels().png().size());
              return true;
            }));
        if (show_progress) progress.Finish();
        return absl::OkStatus();
      }));
  v1::ScoreReport score;
  TRANSEG_RETURN_IF_ERROR(Timed(absl::StrCat(stage, ": score"), timings, [&] {
    v1::ScoreRequest request;
    request.set_sequence_id(id);
    request.set_metric(input.score_jf ? v1::METRIC_JF : v1::METRIC_MIOU);
    request.set_ontology(input.ontology->name());
    TRANSEG_ASSIGN_OR_RETURN(score, client.Score(request));
    return absl::OkStatus();
  }));
  if (input.score_jf) {
    std::printf("[%s] J&F %.3f (J %.3f, F %.3f) over %lld frames\n", id.c_str(),
                score.j_and_f(), score.j().mean(), score.f().mean(),
                static_cast<long long>(score.frames()));
  } else {
    std::printf("[%s] mIoU %.3f, pixel accuracy %.3f over %lld frames\n",
                id.c_str(), score.miou(), score.pixel_accuracy(),
                static_cast<long long>(score.frames()));
  }
  return score;
}

// Runs the whole loop on one sequence and gathers what the report shows.
// `model` propagates; when `model_is_vit` the report also shows its
// attention figures of the first keyframe.
absl::StatusOr<DemoSequenceResult> RunLoop(Client& client,
                                           const DemoInput& input, int budget,
                                           const std::string& model,
                                           bool model_is_vit,
                                           bool show_progress,
                                           std::vector<StageTiming>& timings) {
  const std::string& id = input.sequence_id;
  const int64_t n = static_cast<int64_t>(input.frames.size());
  DemoSequenceResult result;
  result.sequence_id = id;
  result.source = input.source;
  result.ontology = input.ontology;
  result.score_is_jf = input.score_jf;
  // The ground truth is read once: the simulated annotator, the scoring
  // upload and the report all use these ids.
  for (const std::filesystem::path& file : input.labels) {
    TRANSEG_ASSIGN_OR_RETURN(cv::Mat ids,
                             data::ReadLabelMap(file, *input.ontology));
    result.ground_truth.push_back(std::move(ids));
  }

  std::printf("[%s] upload %lld frames\n", id.c_str(),
              static_cast<long long>(n));
  TRANSEG_RETURN_IF_ERROR(Timed(absl::StrCat(id, ": upload"), timings, [&] {
    return UploadInput(client, input, show_progress);
  }));

  // Annotations that are not picks (of an earlier demo whose picks were
  // replaced, or pushed by hand) seed the selection: SelectFrames keeps them
  // as keyframes and picks around them (SelectRequest.round), so the picks
  // are then not a fresh choice of K, and the demo propagates them alone.
  TRANSEG_ASSIGN_OR_RETURN(const v1::AnnotationStatus status,
                           client.GetAnnotationStatus(id));
  std::set_difference(status.annotated().begin(), status.annotated().end(),
                      status.picked().begin(), status.picked().end(),
                      std::back_inserter(result.earlier_annotations));
  if (!result.earlier_annotations.empty()) {
    std::printf(
        "[%s] warning: annotated but not picked:%s; the selection keeps "
        "these as keyframes and picks around them, so the picks below are "
        "not a fresh choice and score low alone (a new --data-dir starts "
        "clean)\n",
        id.c_str(), JoinIndices(result.earlier_annotations).c_str());
  }
  TRANSEG_RETURN_IF_ERROR(
      Timed(absl::StrCat(id, ": select keyframes (ADS)"), timings, [&] {
        v1::SelectRequest request;
        request.add_sequence_ids(id);
        request.set_budget_per_sequence(budget);
        // The service's default strategy: least predicted propagation error.
        return client.SelectFrames(request, [&](v1::Pick& pick) {
          result.keyframes.push_back(pick.index());
          return true;
        });
      }));
  std::printf("[%s] ADS picked %zu keyframes:%s\n", id.c_str(),
              result.keyframes.size(), JoinIndices(result.keyframes).c_str());
  TRANSEG_ASSIGN_OR_RETURN(
      result.score,
      PropagateAndScore(client, input, result.ground_truth, result.keyframes,
                        model, show_progress, id, timings, &result.model));

  // The same K evenly spaced, on a copy of the sequence.
  DemoInput uniform = input;
  uniform.sequence_id = absl::StrCat(id, "-uniform");
  for (int k : selection::UniformKeyframes(
           static_cast<int>(n), static_cast<int>(result.keyframes.size()))) {
    result.uniform_keyframes.push_back(k);
  }
  std::printf("[%s] baseline: evenly spaced keyframes%s\n",
              uniform.sequence_id.c_str(),
              JoinIndices(result.uniform_keyframes).c_str());
  TRANSEG_RETURN_IF_ERROR(
      Timed(absl::StrCat(uniform.sequence_id, ": upload"), timings,
            [&] { return UploadInput(client, uniform, show_progress); }));
  std::string uniform_model;
  TRANSEG_ASSIGN_OR_RETURN(
      result.uniform_score,
      PropagateAndScore(client, uniform, result.ground_truth,
                        result.uniform_keyframes, model, show_progress,
                        uniform.sequence_id, timings, &uniform_model));

  if (model_is_vit) {
    const int64_t shown = result.keyframes.empty() ? 0 : result.keyframes[0];
    std::printf("[%s] attention maps of frame %lld (%s)\n", id.c_str(),
                static_cast<long long>(shown), model.c_str());
    TRANSEG_RETURN_IF_ERROR(
        Timed(absl::StrCat(id, ": attention maps"), timings, [&] {
          TRANSEG_ASSIGN_OR_RETURN(result.attention,
                                   FetchAttention(client, input, shown, model));
          return absl::OkStatus();
        }));
  }

  // The report shows the stored results as the server returns them.
  result.predictions.assign(n, cv::Mat());
  v1::GetSegmentationRequest request;
  request.set_sequence_id(id);
  absl::Status decode_error;
  TRANSEG_RETURN_IF_ERROR(
      client.GetSegmentation(request, [&](v1::FrameSegmentation& frame) {
        absl::StatusOr<cv::Mat> ids =
            data::DecodeLabelMap(frame.labels().png(), *input.ontology);
        if (!ids.ok() || frame.index() < 0 || frame.index() >= n) {
          decode_error = absl::DataLossError(
              absl::StrCat("stored result of frame ", id, "/", frame.index(),
                           " does not decode: ", ids.status().message()));
          return false;
        }
        result.predictions[frame.index()] = *ids;
        return true;
      }));
  TRANSEG_RETURN_IF_ERROR(decode_error);
  for (int64_t i = 0; i < n; ++i) {
    TRANSEG_ASSIGN_OR_RETURN(cv::Mat frame, io::ReadImageFile(input.frames[i]));
    if (result.predictions[i].empty()) {
      return absl::DataLossError(
          absl::StrCat("the server stored no result for frame ", id, "/", i));
    }
    result.frames.push_back(std::move(frame));
  }
  return result;
}

absl::Status Demo(const CommandLine& line) {
  data::SyntheticOptions synthetic;
  TRANSEG_ASSIGN_OR_RETURN(const int64_t frames, line.GetInt("frames", 30));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t width,
                           line.GetInt("width", synthetic.width));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t height,
                           line.GetInt("height", synthetic.height));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t seed, line.GetInt("seed", 1));
  TRANSEG_ASSIGN_OR_RETURN(const double difficulty,
                           line.GetDouble("difficulty", synthetic.difficulty));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t budget, line.GetInt("budget", 3));
  synthetic.num_frames = static_cast<int>(frames);
  synthetic.width = static_cast<int>(width);
  synthetic.height = static_cast<int>(height);
  synthetic.seed = static_cast<uint64_t>(seed);
  synthetic.difficulty = difficulty;
  TRANSEG_ASSIGN_OR_RETURN(const data::SyntheticSequence sequence,
                           data::SyntheticSequence::Create(synthetic));
  const bool show_progress = !line.Has("no-progress");

  // Rendered frames, labels and the report go under --out.
  const std::filesystem::path out = line.Get("out", "transeg-demo");
  const std::filesystem::path rendered = out / "synthetic";
  std::printf(
      "rendering %d synthetic off-road frames (%dx%d, difficulty %.2f, seed "
      "%llu) into %s\n",
      synthetic.num_frames, synthetic.width, synthetic.height,
      synthetic.difficulty, static_cast<unsigned long long>(synthetic.seed),
      rendered.c_str());
  // A clean folder: frames of an earlier run with more frames must not be
  // uploaded with this one.
  std::error_code ec;
  std::filesystem::remove_all(rendered, ec);
  TRANSEG_RETURN_IF_ERROR(data::WriteSyntheticSequence(sequence, rendered));

  std::vector<DemoInput> inputs;
  inputs.push_back(
      // Every rendering parameter is in the name: other parameters give
      // other frames, which must not meet under one sequence.
      {.sequence_id =
           absl::StrFormat("demo-offroad-seed%d-%dx%d-%df-d%.0f",
                           synthetic.seed, synthetic.width, synthetic.height,
                           synthetic.num_frames, 100 * synthetic.difficulty),
       .source = absl::StrFormat("synthetic off-road, seed %d, difficulty %.2f",
                                 synthetic.seed, synthetic.difficulty),
       .ontology = &data::Ontology::Rellis3d(),
       .frames = SortedFiles(rendered / "images", ".png"),
       .labels = SortedFiles(rendered / "labels", ".png"),
       .score_jf = false});
  if (const std::optional<std::filesystem::path> davis =
          SampleRoot(line, "davis", "davis2016", "JPEGImages/480p/blackswan")) {
    inputs.push_back(
        {.sequence_id = "demo-davis-blackswan",
         .source = absl::StrCat("DAVIS 2016 blackswan (", davis->string(), ")"),
         .ontology = &data::Ontology::Davis(),
         .frames = SortedFiles(*davis / "JPEGImages/480p/blackswan", ".jpg"),
         .labels = SortedFiles(*davis / "Annotations/480p/blackswan", ".png"),
         .score_jf = true});
  } else {
    std::printf("DAVIS sample data not found: no DAVIS sequence\n");
  }
  if (const std::optional<std::filesystem::path> rugd = SampleRoot(
          line, "rugd", "rugd-creek", "RUGD_frames-with-annotations/creek")) {
    // RUGD's own layout, read by core's dataset lister.
    TRANSEG_ASSIGN_OR_RETURN(const std::vector<data::Sample> samples,
                             data::ListRugd(*rugd, {"creek"}));
    DemoInput creek{.sequence_id = "demo-rugd-creek",
                    .source = absl::StrCat(
                        "RUGD creek, every 5th frame of an off-road drive (",
                        rugd->string(), ")"),
                    .ontology = &data::Ontology::Rugd(),
                    .frames = {},
                    .labels = {},
                    .score_jf = false};
    for (const data::Sample& sample : samples) {
      creek.frames.push_back(sample.image);
      creek.labels.push_back(sample.label);
    }
    inputs.push_back(std::move(creek));
  } else {
    std::printf("RUGD creek sample data not found: no RUGD sequence\n");
  }
  for (const DemoInput& input : inputs) {
    if (input.frames.empty() || input.frames.size() != input.labels.size()) {
      return absl::FailedPreconditionError(
          absl::StrCat(input.source, ": ", input.frames.size(), " frames but ",
                       input.labels.size(), " label files"));
    }
  }

  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  std::printf("server: %s\n", connection.embedded
                                  ? "embedded (this process, real gRPC)"
                                  : line.Get("server").c_str());
  const std::string model = line.Get("model", "builtin");
  bool model_is_vit = false;
  if (model != "builtin") {
    TRANSEG_ASSIGN_OR_RETURN(model_is_vit,
                             ServesVit(*connection.client, model));
  }
  std::vector<StageTiming> timings;
  std::vector<DemoSequenceResult> results;
  for (const DemoInput& input : inputs) {
    TRANSEG_ASSIGN_OR_RETURN(
        DemoSequenceResult result,
        RunLoop(*connection.client, input, static_cast<int>(budget), model,
                model_is_vit, show_progress, timings));
    results.push_back(std::move(result));
  }
  const std::filesystem::path report = out / "report";
  TRANSEG_RETURN_IF_ERROR(WriteDemoReport(results, timings, report));
  std::printf("report: %s\n",
              std::filesystem::absolute(report / "index.html").c_str());
  return absl::OkStatus();
}

}  // namespace

int RunDemo(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "demo",
      "[--out DIR] [--frames N] [--budget K] [--width W] [--height H] "
      "[--difficulty D] [--seed S] [--davis DIR | --no-davis] "
      "[--rugd DIR | --no-rugd] [--model NAME]",
      {
          {"out", "DIR",
           "rendered frames and the report go here (default ./transeg-demo)"},
          {"frames", "N", "synthetic frames to render (default 30)"},
          {"budget", "K",
           "keyframes ADS picks per sequence (default 3); the uniform "
           "baseline gets as many"},
          {"width", "W", "frame width in pixels (default 480)"},
          {"height", "H", "frame height in pixels (default 320)"},
          {"difficulty", "D",
           "0 easy .. 1 hard: motion, occlusion, lighting (default 0.5)"},
          {"seed", "S",
           "world seed; equal seeds give identical frames (default 1)"},
          {"davis", "DIR",
           "DAVIS 2016 folder (default: $TRANSEG_SAMPLE_DATA/davis2016 or "
           "../shared/data/davis2016 when present)"},
          {"no-davis", "", "no DAVIS sequence"},
          {"rugd", "DIR",
           "RUGD creek folder, RUGD's layout (default: "
           "$TRANSEG_SAMPLE_DATA/rugd-creek or ../shared/data/rugd-creek "
           "when present)"},
          {"no-rugd", "", "no RUGD sequence"},
          {"model", "NAME",
           "server model that propagates (default builtin); a ViT also "
           "shows its attention maps of the first keyframe in the report "
           "(with the embedded server, serve it with --model-dir)"},
          {"no-progress", "", "do not draw progress bars"},
      }};
  return RunCommand(spec, args, Demo);
}

}  // namespace transeg::client
