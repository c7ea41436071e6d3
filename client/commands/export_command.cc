// `transeg export --for dino|monodepth DIR`: the stored frames in the layout
// the official self-supervised trainers read (client/commands/training_export.h,
// docs/training.md).
#include <cstdio>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "client/commands/training_export.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

absl::Status Export(const CommandLine& line) {
  if (line.positional().size() != 1) {
    return absl::InvalidArgumentError("expects exactly one output DIR");
  }
  TrainingExportOptions options;
  TRANSEG_ASSIGN_OR_RETURN(const std::string trainer, line.Require("for"));
  if (trainer == "dino") {
    options.layout = TrainerLayout::kDino;
  } else if (trainer == "monodepth") {
    options.layout = TrainerLayout::kMonodepth;
  } else {
    return absl::InvalidArgumentError("--for must be dino or monodepth, not '" +
                                      trainer + "'");
  }
  if (line.Has("sequences")) {
    options.sequences =
        absl::StrSplit(line.Get("sequences"), ',', absl::SkipEmpty());
  }
  TRANSEG_ASSIGN_OR_RETURN(options.stride, Int32Flag(line, "stride", 1));
  TRANSEG_ASSIGN_OR_RETURN(options.val_every,
                           Int32Flag(line, "val-every", options.val_every));
  // --batch-size is the trainer's own: DINO's per GPU, monodepth2's total.
  int& batch_size = options.layout == TrainerLayout::kDino
                        ? options.dino_batch_size_per_gpu
                        : options.batch_size;
  TRANSEG_ASSIGN_OR_RETURN(batch_size,
                           Int32Flag(line, "batch-size", batch_size));
  TRANSEG_ASSIGN_OR_RETURN(options.dino_gpus,
                           Int32Flag(line, "gpus", options.dino_gpus));
  options.show_progress = !line.Has("no-progress");
  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  const std::filesystem::path dir = line.positional().front();
  TRANSEG_ASSIGN_OR_RETURN(const TrainingExportSummary summary,
                           ExportForTraining(*connection.client, options, dir));
  for (const std::string& warning : summary.warnings) {
    std::fprintf(stderr, "transeg export: warning: %s\n", warning.c_str());
  }
  std::printf("exported %lld frames of %lld sequences (%.1f MB) to %s\n",
              static_cast<long long>(summary.frames_written),
              static_cast<long long>(summary.sequences),
              summary.bytes_written / 1e6, dir.c_str());
  if (options.layout == TrainerLayout::kDino) {
    std::printf(
        "main_dino.py: %lld iterations per epoch at --batch_size_per_gpu %d "
        "on %d GPUs\n",
        static_cast<long long>(summary.dino_iterations_per_epoch),
        options.dino_batch_size_per_gpu, options.dino_gpus);
  } else {
    std::printf(
        "splits/%s: %lld train and %lld val triplets; frames are %s%s\n",
        kMonodepthSplit, static_cast<long long>(summary.train_triplets),
        static_cast<long long>(summary.val_triplets),
        summary.image_extension.c_str(),
        summary.image_extension == ".png" ? " (pass --png to monodepth2)" : "");
  }
  return absl::OkStatus();
}

}  // namespace

int RunExport(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "export",
      "--for dino|monodepth DIR [--sequences A,B] [--stride N] "
      "[--val-every N] [--batch-size N] [--gpus N]",
      {
          {"for", "TRAINER",
           "dino: one ImageFolder class; monodepth: KITTI raw layout with "
           "triplet split files"},
          {"sequences", "A,B", "sequences to export (default: all)"},
          {"stride", "N", "dino: every N-th stored frame (default 1)"},
          {"val-every", "N",
           "monodepth: one triplet in N goes to val_files.txt (default 10; "
           "never fewer than --batch-size)"},
          {"batch-size", "N",
           "the trainer's batch size, checked against the export: dino "
           "--batch_size_per_gpu (default 64), monodepth2 --batch_size "
           "(default 12)"},
          {"gpus", "N",
           "dino: the GPUs main_dino.py runs on (default 8, as "
           "docs/training.md)"},
          {"no-progress", "", "do not draw the progress bar"},
      }};
  return RunCommand(spec, args, Export);
}

}  // namespace transeg::client
