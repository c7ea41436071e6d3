// `transeg demo`: the main job, end to end on the embedded default. It
// renders a seeded synthetic off-road sequence (core/data), uploads it
// through the real gRPC API (resumable: a second run sends nothing), and
// lists what the server stores. Later stages (selection, propagation,
// scoring) join the pipeline as their issues land.
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "client/command_support.h"
#include "client/commands.h"
#include "client/connection.h"
#include "client/uploader.h"
#include "core/data/synthetic.h"
#include "core/util/status_macros.h"
#include "core/util/temp_dir.h"

namespace transeg::client {
namespace {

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
  synthetic.num_frames = static_cast<int>(frames);
  synthetic.width = static_cast<int>(width);
  synthetic.height = static_cast<int>(height);
  synthetic.seed = static_cast<uint64_t>(seed);
  synthetic.difficulty = difficulty;
  TRANSEG_ASSIGN_OR_RETURN(const data::SyntheticSequence sequence,
                           data::SyntheticSequence::Create(synthetic));

  // The rendered frames, ground truth and depth go to --out (kept) or to a
  // temporary folder removed at the end.
  std::unique_ptr<TempDir> scratch;
  std::filesystem::path out = line.Get("out");
  if (out.empty()) {
    TRANSEG_ASSIGN_OR_RETURN(scratch, TempDir::Create("transeg-demo-"));
    out = scratch->path();
  }
  std::printf(
      "[1/3] rendering %d synthetic off-road frames (%dx%d, difficulty %.2f, "
      "seed %llu) into %s\n",
      synthetic.num_frames, synthetic.width, synthetic.height,
      synthetic.difficulty, static_cast<unsigned long long>(synthetic.seed),
      out.c_str());
  TRANSEG_RETURN_IF_ERROR(data::WriteSyntheticSequence(sequence, out));

  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  const std::string sequence_id =
      absl::StrCat("demo-offroad-seed", synthetic.seed);
  std::printf("[2/3] uploading to sequence %s (%s server)\n",
              sequence_id.c_str(), connection.embedded ? "embedded" : "remote");
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<FrameSource> source,
                           OpenFrameSource(out / "images"));
  UploadOptions upload;
  upload.sequence_id = sequence_id;
  upload.camera_id = "synthetic";
  upload.show_progress = !line.Has("no-progress");
  TRANSEG_ASSIGN_OR_RETURN(const UploadReport report,
                           UploadFrames(*connection.client, *source, upload));
  std::printf("      sent %lld frames (%.1f MB), %lld already stored\n",
              static_cast<long long>(report.frames_sent),
              report.bytes_sent / 1e6,
              static_cast<long long>(report.frames_skipped));

  std::printf("[3/3] sequences on the server:\n");
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<v1::SequenceInfo> all,
                           connection.client->ListSequences());
  for (const v1::SequenceInfo& info : all) {
    std::printf("      %-32s %6lld frames  %dx%d\n", info.sequence_id().c_str(),
                static_cast<long long>(info.frame_count()), info.width(),
                info.height());
  }
  return absl::OkStatus();
}

}  // namespace

int RunDemo(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "demo",
      "[--frames N] [--width W] [--height H] [--difficulty D] [--seed S] "
      "[--out DIR]",
      {
          {"frames", "N", "frames to render (default 30)"},
          {"width", "W", "frame width in pixels (default 480)"},
          {"height", "H", "frame height in pixels (default 320)"},
          {"difficulty", "D",
           "0 easy .. 1 hard: motion, occlusion, lighting (default 0.5)"},
          {"seed", "S",
           "world seed; equal seeds give identical frames (default 1)"},
          {"out", "DIR", "keep the rendered frames, labels and depth here"},
          {"no-progress", "", "do not draw the progress bar"},
      }};
  return RunCommand(spec, args, Demo);
}

}  // namespace transeg::client
