// `transeg upload` and `transeg sequences`.
#include <cstdio>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "client/rpc/uploader.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

std::string FormatRanges(const v1::SequenceInfo& info) {
  std::vector<std::string> parts;
  for (const v1::IndexRange& r : info.stored_ranges()) {
    parts.push_back(r.end() - r.begin() == 1
                        ? absl::StrCat(r.begin())
                        : absl::StrCat(r.begin(), "-", r.end() - 1));
  }
  return parts.empty() ? "-" : absl::StrJoin(parts, ",");
}

// "fx,fy,cx,cy" in pixels; the server checks the values themselves.
absl::StatusOr<v1::CameraIntrinsics> ParseIntrinsics(const std::string& text) {
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  double values[4];
  bool ok = parts.size() == 4;
  for (size_t i = 0; ok && i < parts.size(); ++i) {
    ok = absl::SimpleAtod(parts[i], &values[i]);
  }
  if (!ok) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--intrinsics expects four numbers fx,fy,cx,cy (pixels), got '", text,
        "'"));
  }
  v1::CameraIntrinsics k;
  k.set_fx(values[0]);
  k.set_fy(values[1]);
  k.set_cx(values[2]);
  k.set_cy(values[3]);
  return k;
}

// "fx,fy,cx,cy" of the sequence, or "-" when it has none.
std::string FormatIntrinsics(const v1::SequenceInfo& info) {
  if (!info.has_intrinsics()) return "-";
  const v1::CameraIntrinsics& k = info.intrinsics();
  return absl::StrFormat("%.10g,%.10g,%.10g,%.10g", k.fx(), k.fy(), k.cx(),
                         k.cy());
}

absl::Status Upload(const CommandLine& line) {
  if (line.positional().size() != 1) {
    return absl::InvalidArgumentError(
        "expects exactly one DIR or VIDEO argument");
  }
  UploadOptions options;
  TRANSEG_ASSIGN_OR_RETURN(options.sequence_id, line.Require("sequence"));
  options.camera_id = line.Get("camera");
  options.robot_id = line.Get("robot");
  if (line.Has("intrinsics")) {
    TRANSEG_ASSIGN_OR_RETURN(options.intrinsics,
                             ParseIntrinsics(line.Get("intrinsics")));
  }
  options.show_progress = !line.Has("no-progress");
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<FrameSource> source,
                           OpenFrameSource(line.positional().front()));
  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  TRANSEG_ASSIGN_OR_RETURN(UploadReport report,
                           UploadFrames(*connection.client, *source, options));
  std::printf(
      "sequence %s: %lld frames stored, %dx%d; this run sent %lld frames "
      "(%.1f MB), %lld newly stored, %lld already there\n",
      options.sequence_id.c_str(),
      static_cast<long long>(report.sequence.frame_count()),
      report.sequence.width(), report.sequence.height(),
      static_cast<long long>(report.frames_sent), report.bytes_sent / 1e6,
      static_cast<long long>(report.frames_stored),
      static_cast<long long>(report.frames_skipped));
  return absl::OkStatus();
}

absl::Status ListSequences(const CommandLine& line) {
  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  TRANSEG_ASSIGN_OR_RETURN(std::vector<v1::SequenceInfo> sequences,
                           connection.client->ListSequences());
  std::printf("%-32s %8s %11s %10s  %-31s  %s\n", "SEQUENCE", "FRAMES", "SIZE",
              "MB", "INTRINSICS fx,fy,cx,cy", "INDICES");
  for (const v1::SequenceInfo& info : sequences) {
    std::printf("%-32s %8lld %11s %10.1f  %-31s  %s\n",
                info.sequence_id().c_str(),
                static_cast<long long>(info.frame_count()),
                absl::StrFormat("%dx%d", info.width(), info.height()).c_str(),
                info.total_bytes() / 1e6, FormatIntrinsics(info).c_str(),
                FormatRanges(info).c_str());
  }
  return absl::OkStatus();
}

}  // namespace

int RunUpload(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "upload",
      "DIR|VIDEO --sequence NAME [--camera ID] [--robot ID] "
      "[--intrinsics FX,FY,CX,CY] [--no-progress]",
      {
          {"sequence", "NAME",
           "sequence to upload into (created by its first frame)"},
          {"camera", "ID", "camera identity stored with every frame"},
          {"robot", "ID", "robot identity stored with every frame"},
          {"intrinsics", "FX,FY,CX,CY",
           "pinhole camera intrinsics in pixels of the frames as uploaded; "
           "the sequence keeps the first ones sent, different ones are "
           "refused"},
          {"no-progress", "", "do not draw the progress bar"},
      }};
  return RunCommand(spec, args, Upload);
}

int RunSequences(const std::vector<std::string>& args) {
  const CommandSpec spec{"sequences", "[--server HOST:PORT]", {}};
  return RunCommand(spec, args, ListSequences);
}

}  // namespace transeg::client
