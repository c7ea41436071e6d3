// `transeg upload` and `transeg sequences`.
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/command_support.h"
#include "client/commands.h"
#include "client/connection.h"
#include "client/uploader.h"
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

absl::Status Upload(const CommandLine& line) {
  if (line.positional().size() != 1) {
    return absl::InvalidArgumentError(
        "expects exactly one DIR or VIDEO argument");
  }
  UploadOptions options;
  TRANSEG_ASSIGN_OR_RETURN(options.sequence_id, line.Require("sequence"));
  options.camera_id = line.Get("camera");
  options.robot_id = line.Get("robot");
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
  std::printf("%-32s %8s %11s %10s  %s\n", "SEQUENCE", "FRAMES", "SIZE", "MB",
              "INDICES");
  for (const v1::SequenceInfo& info : sequences) {
    std::printf("%-32s %8lld %11s %10.1f  %s\n", info.sequence_id().c_str(),
                static_cast<long long>(info.frame_count()),
                absl::StrFormat("%dx%d", info.width(), info.height()).c_str(),
                info.total_bytes() / 1e6, FormatRanges(info).c_str());
  }
  return absl::OkStatus();
}

}  // namespace

int RunUpload(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "upload",
      "DIR|VIDEO --sequence NAME [--camera ID] [--robot ID] [--no-progress]",
      {
          {"sequence", "NAME",
           "sequence to upload into (created by its first frame)"},
          {"camera", "ID", "camera identity stored with every frame"},
          {"robot", "ID", "robot identity stored with every frame"},
          {"no-progress", "", "do not draw the progress bar"},
      }};
  return RunCommand(spec, args, Upload);
}

int RunSequences(const std::vector<std::string>& args) {
  const CommandSpec spec{"sequences", "[--server HOST:PORT]", {}};
  return RunCommand(spec, args, ListSequences);
}

}  // namespace transeg::client
