// `transeg propagate`: DINO label propagation of keyframe masks to every
// frame (docs/cli-contract.md, docs/cli.md). Two forms, one engine
// (core/propagation PropagateSequence):
//   --frames DIR --masks DIR --out DIR   a local folder, in this process;
//   --sequence S --out DIR               a stored sequence, on the server
//     (--server, or the embedded one): the Propagate RPC, or with
//     --download-only the stored results of the latest run (GetSegmentation).
// The stored form writes DIR/labels/<index, 6 digits>.png byte for byte as
// the server sent them, with --overlays DIR/overlays/<index>.png (class
// colours over the frame) and with --video FILE the overlays as a video.
// Every output is a function of the server's answers only, so remote and
// embedded runs write identical files.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "client/commands/local_propagation.h"
#include "client/io/progress_bar.h"
#include "core/data/ontology.h"
#include "core/eval/pictures.h"
#include "core/features/feature_extractor.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;

// Colour overlays and the video of a stored sequence's results: streams the
// frames (GetFrames) and blends each one's labels over it.
class OverlayWriter {
 public:
  // Opens the video (mp4v; MJPG .avi where this OpenCV cannot write MP4).
  static absl::StatusOr<OverlayWriter> Create(const fs::path& overlays_dir,
                                              const fs::path& video, double fps,
                                              cv::Size size) {
    OverlayWriter writer;
    writer.overlays_dir_ = overlays_dir;
    if (!overlays_dir.empty()) {
      TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(overlays_dir));
    }
    if (!video.empty()) {
      writer.video_ = std::make_unique<cv::VideoWriter>();
      if (!writer.video_->open(video.string(),
                               cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps,
                               size)) {
        fs::path avi = video;
        avi.replace_extension(".avi");
        if (!writer.video_->open(avi.string(),
                                 cv::VideoWriter::fourcc('M', 'J', 'P', 'G'),
                                 fps, size)) {
          return absl::InternalError(
              absl::StrCat("cannot write the video ", video.string(),
                           " (neither mp4v nor MJPG .avi)"));
        }
        std::fprintf(stderr,
                     "transeg propagate: this OpenCV cannot write MP4 "
                     "(mp4v); wrote MJPG %s instead\n",
                     avi.c_str());
      }
    }
    return writer;
  }

  absl::Status Add(const v1::Frame& frame, const cv::Mat& ids,
                   const data::Ontology& ontology) {
    TRANSEG_ASSIGN_OR_RETURN(const cv::Mat bgr, io::DecodeImage(frame.image()));
    TRANSEG_ASSIGN_OR_RETURN(const cv::Mat overlay,
                             eval::ColourOverlay(bgr, ids, ontology));
    if (!overlays_dir_.empty()) {
      const fs::path path =
          overlays_dir_ / absl::StrFormat("%06d.png", frame.index());
      if (!cv::imwrite(path.string(), overlay)) {
        return absl::InternalError(
            absl::StrCat("cannot write ", path.string()));
      }
    }
    if (video_ != nullptr) video_->write(overlay);
    return absl::OkStatus();
  }

 private:
  OverlayWriter() = default;
  fs::path overlays_dir_;
  std::unique_ptr<cv::VideoWriter> video_;
};

// The stored form: results from the server into --out.
absl::Status PropagateStored(const CommandLine& line) {
  for (const char* local :
       {"frames", "masks", "fusion", "ontology", "threads"}) {
    if (line.Has(local)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--", local,
                       " belongs to the folder form (--frames/--masks), "
                       "not to --sequence"));
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(const std::string sequence,
                           line.Require("sequence"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string out_text, line.Require("out"));
  const fs::path out = out_text;
  const bool download_only = line.Has("download-only");
  v1::PropagateRequest request;
  request.set_sequence_id(sequence);
  request.set_model(line.Get("model", "builtin"));
  TRANSEG_ASSIGN_OR_RETURN(
      const propagation::PropagationMode mode,
      propagation::ParsePropagationMode(line.Get("mode", "forward")));
  request.set_mode(mode == propagation::PropagationMode::kForward
                       ? v1::PROPAGATION_MODE_FORWARD
                       : v1::PROPAGATION_MODE_BIDIRECTIONAL);
  TRANSEG_ASSIGN_OR_RETURN(
      const propagation::PropagationMethod method,
      propagation::ParsePropagationMethod(line.Get("method", "dino")));
  request.set_method(method == propagation::PropagationMethod::kFlowGuided
                         ? v1::PROPAGATION_METHOD_FLOW_GUIDED
                         : v1::PROPAGATION_METHOD_DINO);
  if (line.Has("keyframes")) {
    TRANSEG_ASSIGN_OR_RETURN(
        const std::vector<int> keyframes,
        propagation::ParseKeyframes(line.Get("keyframes")));
    for (int k : keyframes) request.add_keyframes(k);
  }
  // 0: the server's defaults.
  TRANSEG_ASSIGN_OR_RETURN(const int64_t short_side,
                           line.GetInt("short-side", 0));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t topk, line.GetInt("topk", 0));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t n_last,
                           line.GetInt("n-last-frames", 0));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t neighborhood,
                           line.GetInt("neighborhood", 0));
  TRANSEG_ASSIGN_OR_RETURN(const double temperature,
                           line.GetDouble("temperature", 0));
  request.set_short_side(static_cast<int32_t>(short_side));
  request.set_topk(static_cast<int32_t>(topk));
  request.set_n_last_frames(static_cast<int32_t>(n_last));
  request.set_neighborhood(static_cast<int32_t>(neighborhood));
  request.set_temperature(temperature);
  TRANSEG_ASSIGN_OR_RETURN(const double fps, line.GetDouble("fps", 10));
  if (fps <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("--fps ", fps, " must be positive"));
  }

  const fs::path labels_dir = out / "labels";
  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  const bool progress = !line.Has("no-progress");

  // Pass 1: the label maps, written as they arrive.
  std::unique_ptr<ProgressBar> bar;
  std::map<int64_t, std::string> labels;  // index -> PNG bytes
  std::string model, ontology_name;
  int keyframes = 0;
  double confidence = 0;
  absl::Status written;
  auto on_result = [&](v1::FrameSegmentation& result) {
    if (labels.empty()) {  // Created with the first result, not on errors.
      written = io::CreateDirectories(labels_dir);
      if (!written.ok()) return false;
    }
    if (bar == nullptr && progress) {
      bar = std::make_unique<ProgressBar>(
          absl::StrCat(download_only ? "download " : "propagate ", sequence),
          result.frames_total());
    }
    written = io::WriteFileBytes(
        labels_dir / absl::StrFormat("%06d.png", result.index()),
        result.labels().png());
    if (!written.ok()) return false;
    model = result.model();
    ontology_name = result.ontology();
    keyframes += result.keyframe() ? 1 : 0;
    confidence += result.confidence();
    if (bar != nullptr) {
      bar->Advance(1, static_cast<int64_t>(result.labels().png().size()));
    }
    labels[result.index()] = std::move(*result.mutable_labels()->mutable_png());
    return true;
  };
  absl::Status status;
  if (download_only) {
    v1::GetSegmentationRequest get;
    get.set_sequence_id(sequence);
    status = connection.client->GetSegmentation(get, on_result);
  } else {
    status = connection.client->Propagate(request, on_result);
  }
  if (bar != nullptr) bar->Finish();
  TRANSEG_RETURN_IF_ERROR(written);
  TRANSEG_RETURN_IF_ERROR(status);

  // Pass 2: overlays and video over the frames, in index order.
  if (line.Has("overlays") || line.Has("video")) {
    const data::Ontology* ontology = data::Ontology::FindBuiltin(ontology_name);
    if (ontology == nullptr) {
      return absl::InternalError(absl::StrCat(
          "the server named an unknown ontology '", ontology_name, "'"));
    }
    TRANSEG_ASSIGN_OR_RETURN(const v1::SequenceInfo info,
                             connection.client->GetSequence(sequence));
    TRANSEG_ASSIGN_OR_RETURN(
        OverlayWriter overlays,
        OverlayWriter::Create(
            line.Has("overlays") ? out / "overlays" : fs::path(),
            line.Has("video") ? fs::path(line.Get("video")) : fs::path(), fps,
            cv::Size(info.width(), info.height())));
    std::unique_ptr<ProgressBar> overlay_bar;
    if (progress) {
      overlay_bar =
          std::make_unique<ProgressBar>(absl::StrCat("overlays ", sequence),
                                        static_cast<int64_t>(labels.size()));
    }
    v1::GetFramesRequest frames;
    frames.set_sequence_id(sequence);
    for (const auto& [index, png] : labels) frames.add_indices(index);
    absl::Status drawn;
    status = connection.client->GetFrames(frames, [&](v1::Frame& frame) {
      absl::StatusOr<cv::Mat> ids =
          data::DecodeLabelMap(labels[frame.index()], *ontology);
      drawn = ids.ok() ? overlays.Add(frame, *ids, *ontology) : ids.status();
      if (overlay_bar != nullptr) {
        overlay_bar->Advance(1, static_cast<int64_t>(frame.image().size()));
      }
      return drawn.ok();
    });
    if (overlay_bar != nullptr) overlay_bar->Finish();
    TRANSEG_RETURN_IF_ERROR(drawn);
    TRANSEG_RETURN_IF_ERROR(status);
  }
  std::printf(
      "%zu label maps of %s written to %s (model %s, ontology %s, %d "
      "keyframes, mean confidence %.3f)\n",
      labels.size(), sequence.c_str(), labels_dir.c_str(), model.c_str(),
      ontology_name.c_str(), keyframes,
      labels.empty() ? 0.0 : confidence / labels.size());
  return absl::OkStatus();
}

absl::Status Propagate(const CommandLine& line) {
  if (line.Has("sequence")) return PropagateStored(line);
  TRANSEG_ASSIGN_OR_RETURN(const std::string frames, line.Require("frames"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string masks, line.Require("masks"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string out, line.Require("out"));
  PropagateFolderOptions options;
  if (line.Has("keyframes")) {
    TRANSEG_ASSIGN_OR_RETURN(
        options.keyframes, propagation::ParseKeyframes(line.Get("keyframes")));
  }
  TRANSEG_ASSIGN_OR_RETURN(options.mode, propagation::ParsePropagationMode(
                                             line.Get("mode", "forward")));
  TRANSEG_ASSIGN_OR_RETURN(options.method, propagation::ParsePropagationMethod(
                                               line.Get("method", "dino")));
  if (line.Has("fusion")) {
    TRANSEG_ASSIGN_OR_RETURN(options.fusion,
                             propagation::ParseFusionRule(line.Get("fusion")));
  }
  options.ontology = line.Get("ontology", options.ontology);
  propagation::PropagationOptions& p = options.propagation;
  TRANSEG_ASSIGN_OR_RETURN(const int64_t short_side,
                           line.GetInt("short-side", options.short_side));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t topk, line.GetInt("topk", p.topk));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t n_last,
                           line.GetInt("n-last-frames", p.n_last_frames));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t neighborhood,
                           line.GetInt("neighborhood", p.neighborhood));
  TRANSEG_ASSIGN_OR_RETURN(const double temperature,
                           line.GetDouble("temperature", p.temperature));
  options.short_side = static_cast<int>(short_side);
  p.topk = static_cast<int>(topk);
  p.n_last_frames = static_cast<int>(n_last);
  p.neighborhood = static_cast<int>(neighborhood);
  p.temperature = static_cast<float>(temperature);
  TRANSEG_ASSIGN_OR_RETURN(p.num_threads, ThreadsFlag(line));

  TRANSEG_ASSIGN_OR_RETURN(
      const std::unique_ptr<features::FeatureExtractor> extractor,
      features::CreateFeatureExtractor(line.Get("model", "builtin")));
  TRANSEG_ASSIGN_OR_RETURN(
      const PropagateFolderResult result,
      PropagateFolder(frames, masks, out, *extractor, options));
  double confidence = 0;
  for (float c : result.confidence) confidence += c;
  std::printf(
      "%zu label maps written to %s (model %s, %zu keyframes, %zu classes, "
      "mean confidence %.3f)\n",
      result.outputs.size(), out.c_str(), extractor->name().c_str(),
      result.keyframes.size(), result.class_ids.size(),
      result.confidence.empty() ? 0.0 : confidence / result.confidence.size());
  return absl::OkStatus();
}

}  // namespace

int RunPropagate(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "propagate",
      "--model FILE|builtin --frames DIR --masks DIR --out DIR [--keyframes "
      "0,12,40] [--mode forward|bidirectional] [--method dino|flow] [...]\n"
      "       transeg propagate --sequence NAME --out DIR [--model NAME] "
      "[--mode forward|bidirectional] [--method dino|flow] [--keyframes LIST] "
      "[--overlays] "
      "[--video OUT.mp4] [--download-only] [...]",
      {
          {"model", "FILE|NAME|builtin",
           "ViT weights (folder form) or a server model name (--sequence); "
           "default builtin"},
          {"frames", "DIR", "frames (*.jpg, *.png), sorted by name"},
          {"masks", "DIR",
           "label PNGs of the keyframes, named like their frames"},
          {"out", "DIR", "one label PNG per frame, at the frame's resolution"},
          {"keyframes", "LIST",
           "keyframe indices, e.g. 0,12,40 (folder default 0; --sequence "
           "default: every annotated frame)"},
          {"method", "dino|flow",
           "DINO's label propagation (default) or the flow-guided one "
           "(docs/propagation.md)"},
          {"mode", "forward|bidirectional",
           "propagation direction (default forward)"},
          {"fusion", "distance|confidence",
           "bidirectional fusion (default distance)"},
          {"ontology", "NAME|FILE",
           "ids of the masks: davis (default), rellis, rugd, JSON"},
          {"short-side", "S", "short side of the feature resize (default 480)"},
          {"topk", "K", "sources kept per position (default 5)"},
          {"n-last-frames", "N", "previous frames in the context (default 7)"},
          {"neighborhood", "R", "window radius in patches (default 12)"},
          {"temperature", "T", "affinity temperature (default 0.1)"},
          ThreadsFlagSpec("worker threads"),
          {"sequence", "NAME",
           "propagate a stored sequence on the server instead of a folder"},
          {"download-only", "",
           "with --sequence: fetch the latest stored results, no new run"},
          {"overlays", "", "with --sequence: also write DIR/overlays/*.png"},
          {"video", "FILE",
           "with --sequence: the overlays as an MP4 (mp4v) video"},
          {"fps", "F", "frame rate of --video (default 10)"},
          {"no-progress", "", "do not draw the progress bars"},
      }};
  return RunCommand(spec, args, Propagate);
}

}  // namespace transeg::client
