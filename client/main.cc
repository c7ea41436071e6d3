// transeg: the command-line client (contract: docs/cli-contract.md).
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "client/commands/commands.h"
#include "client/rpc/embedded_server.h"

namespace {

struct Command {
  const char* name;
  int (*run)(const std::vector<std::string>&);
  const char* summary;
};

constexpr Command kCommands[] = {
    {"demo", transeg::client::RunDemo,
     "run the whole pipeline on a synthetic sequence"},
    {"upload", transeg::client::RunUpload,
     "upload a folder of frames or a video (resumable)"},
    {"sequences", transeg::client::RunSequences, "list stored sequences"},
    {"features", transeg::client::RunFeatures,
     "DINO ViT features of an image as .npy"},
    {"attention", transeg::client::RunAttention,
     "a ViT's CLS attention over an image as heatmaps and masks"},
    {"propagate", transeg::client::RunPropagate,
     "propagate keyframe masks to every frame"},
    {"live", transeg::client::RunLive,
     "segment a video, folder or camera live from a stored reference"},
    {"select", transeg::client::RunSelect,
     "pick the frames worth annotating (ADS)"},
    {"picks", transeg::client::RunPicks,
     "pick stored frames to annotate into a folder (SelectFrames)"},
    {"push-masks", transeg::client::RunPushMasks,
     "upload a folder of annotated label PNGs (SubmitMasks)"},
    {"score", transeg::client::RunScore,
     "score predictions: per-class IoU, mIoU or J&F"},
    {"models", transeg::client::RunModels,
     "the server's models and versions; --reload for a hot reload"},
    {"export", transeg::client::RunExport,
     "stored frames for the DINO or monodepth2 trainers"},
};

void PrintUsage(std::FILE* out) {
  std::fprintf(
      out,
      "usage: transeg COMMAND [--server HOST:PORT] [flags]\n\ncommands:\n");
  for (const Command& c : kCommands)
    std::fprintf(out, "  %-12s %s\n", c.name, c.summary);
  std::fprintf(out, "\n'transeg COMMAND --help' lists a command's flags.\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 ||
      std::strcmp(argv[1], "help") == 0) {
    PrintUsage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::vector<std::string> args(argv + 2, argv + argc);
  for (const Command& c : kCommands) {
    if (std::strcmp(argv[1], c.name) != 0) continue;
    const int code = c.run(args);
    // A drained embedded server failed the command's calls: the exit code
    // says why, as the default action of the signal would have.
    const int signal = transeg::client::StopSignal();
    if (signal == 0) return code;
    std::fprintf(stderr,
                 "transeg: stopped by signal %d; the embedded server drained "
                 "first, so everything it acknowledged is stored\n",
                 signal);
    return 128 + signal;
  }
  std::fprintf(stderr, "transeg: unknown command '%s'\n", argv[1]);
  PrintUsage(stderr);
  return 2;
}
