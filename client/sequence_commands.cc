// `transeg upload` and `transeg sequences`.
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/command_support.h"
#include "client/commands.h"
#include "client/connection.h"
#include "client/uploader.h"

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
  int exit_code = 0;
  std::optional<CommandLine> line = ParseCommand(spec, args, &exit_code);
  if (!line) return exit_code;
  if (line->positional().size() != 1) {
    return ReportError(spec.name,
                       absl::InvalidArgumentError(
                           "expects exactly one DIR or VIDEO argument"));
  }
  absl::StatusOr<std::string> sequence = line->Require("sequence");
  if (!sequence.ok()) return ReportError(spec.name, sequence.status());
  absl::StatusOr<std::unique_ptr<FrameSource>> source =
      OpenFrameSource(line->positional().front());
  if (!source.ok()) return ReportError(spec.name, source.status());
  absl::StatusOr<Connection> connection = OpenConnection(*line);
  if (!connection.ok()) return ReportError(spec.name, connection.status());

  UploadOptions options;
  options.sequence_id = *sequence;
  options.camera_id = line->Get("camera");
  options.robot_id = line->Get("robot");
  options.show_progress = !line->Has("no-progress");
  absl::StatusOr<UploadReport> report =
      UploadFrames(*connection->client, **source, options);
  if (!report.ok()) return ReportError(spec.name, report.status());
  std::printf(
      "sequence %s: %lld frames stored, %dx%d; this run sent %lld frames (%.1f "
      "MB), "
      "%lld newly stored, %lld already there\n",
      options.sequence_id.c_str(),
      static_cast<long long>(report->sequence.frame_count()),
      report->sequence.width(), report->sequence.height(),
      static_cast<long long>(report->frames_sent), report->bytes_sent / 1e6,
      static_cast<long long>(report->frames_stored),
      static_cast<long long>(report->frames_skipped));
  return 0;
}

int RunSequences(const std::vector<std::string>& args) {
  const CommandSpec spec{"sequences", "[--server HOST:PORT]", {}};
  int exit_code = 0;
  std::optional<CommandLine> line = ParseCommand(spec, args, &exit_code);
  if (!line) return exit_code;
  absl::StatusOr<Connection> connection = OpenConnection(*line);
  if (!connection.ok()) return ReportError(spec.name, connection.status());
  absl::StatusOr<std::vector<v1::SequenceInfo>> sequences =
      connection->client->ListSequences();
  if (!sequences.ok()) return ReportError(spec.name, sequences.status());
  std::printf("%-32s %8s %11s %10s  %s\n", "SEQUENCE", "FRAMES", "SIZE", "MB",
              "INDICES");
  for (const v1::SequenceInfo& info : *sequences) {
    std::printf("%-32s %8lld %11s %10.1f  %s\n", info.sequence_id().c_str(),
                static_cast<long long>(info.frame_count()),
                absl::StrFormat("%dx%d", info.width(), info.height()).c_str(),
                info.total_bytes() / 1e6, FormatRanges(info).c_str());
  }
  return 0;
}

}  // namespace transeg::client
