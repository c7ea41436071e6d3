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
#include "core/util/temp_dir.h"

namespace transeg::client {
namespace {

absl::Status Demo(const CommandLine& line) {
  data::SyntheticOptions synthetic;
  absl::StatusOr<int64_t> frames = line.GetInt("frames", 30);
  absl::StatusOr<int64_t> width = line.GetInt("width", synthetic.width);
  absl::StatusOr<int64_t> height = line.GetInt("height", synthetic.height);
  absl::StatusOr<int64_t> seed = line.GetInt("seed", 1);
  absl::StatusOr<double> difficulty =
      line.GetDouble("difficulty", synthetic.difficulty);
  for (const absl::Status& s :
       {frames.status(), width.status(), height.status(), seed.status(),
        difficulty.status()}) {
    if (!s.ok()) return s;
  }
  synthetic.num_frames = static_cast<int>(*frames);
  synthetic.width = static_cast<int>(*width);
  synthetic.height = static_cast<int>(*height);
  synthetic.seed = static_cast<uint64_t>(*seed);
  synthetic.difficulty = *difficulty;
  absl::StatusOr<data::SyntheticSequence> sequence =
      data::SyntheticSequence::Create(synthetic);
  if (!sequence.ok()) return sequence.status();

  // The rendered frames, ground truth and depth go to --out (kept) or to a
  // temporary folder removed at the end.
  std::unique_ptr<TempDir> scratch;
  std::filesystem::path out = line.Get("out");
  if (out.empty()) {
    absl::StatusOr<std::unique_ptr<TempDir>> made =
        TempDir::Create("transeg-demo-");
    if (!made.ok()) return made.status();
    scratch = std::move(*made);
    out = scratch->path();
  }
  std::printf(
      "[1/3] rendering %d synthetic off-road frames (%dx%d, difficulty %.2f, "
      "seed %llu)"
      " into %s\n",
      synthetic.num_frames, synthetic.width, synthetic.height,
      synthetic.difficulty, static_cast<unsigned long long>(synthetic.seed),
      out.c_str());
  if (absl::Status s = data::WriteSyntheticSequence(*sequence, out); !s.ok())
    return s;

  absl::StatusOr<Connection> connection = OpenConnection(line);
  if (!connection.ok()) return connection.status();
  const std::string sequence_id =
      absl::StrCat("demo-offroad-seed", synthetic.seed);
  std::printf("[2/3] uploading to sequence %s (%s server)\n",
              sequence_id.c_str(),
              connection->embedded ? "embedded" : "remote");
  absl::StatusOr<std::unique_ptr<FrameSource>> source =
      OpenFrameSource(out / "images");
  if (!source.ok()) return source.status();
  UploadOptions upload;
  upload.sequence_id = sequence_id;
  upload.camera_id = "synthetic";
  upload.show_progress = !line.Has("no-progress");
  absl::StatusOr<UploadReport> report =
      UploadFrames(*connection->client, **source, upload);
  if (!report.ok()) return report.status();
  std::printf("      sent %lld frames (%.1f MB), %lld already stored\n",
              static_cast<long long>(report->frames_sent),
              report->bytes_sent / 1e6,
              static_cast<long long>(report->frames_skipped));

  std::printf("[3/3] sequences on the server:\n");
  absl::StatusOr<std::vector<v1::SequenceInfo>> all =
      connection->client->ListSequences();
  if (!all.ok()) return all.status();
  for (const v1::SequenceInfo& info : *all) {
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
  int exit_code = 0;
  std::optional<CommandLine> line = ParseCommand(spec, args, &exit_code);
  if (!line) return exit_code;
  absl::Status status = Demo(*line);
  return status.ok() ? 0 : ReportError(spec.name, status);
}

}  // namespace transeg::client
