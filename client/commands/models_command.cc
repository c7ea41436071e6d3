// `transeg models [--reload]`: the server's models with the version each
// serves (ListModels); --reload first asks the server to rescan its model
// directory (ReloadModels, admin role), so a new version serves without a
// restart.
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

absl::Status Models(const CommandLine& line) {
  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  absl::StatusOr<v1::ModelList> list = line.Has("reload")
                                           ? connection.client->ReloadModels()
                                           : connection.client->ListModels();
  // A refused version still leaves a list worth showing: fetch it.
  absl::Status refused;
  if (!list.ok() &&
      list.status().code() == absl::StatusCode::kFailedPrecondition) {
    refused = list.status();
    list = connection.client->ListModels();
  }
  TRANSEG_RETURN_IF_ERROR(list.status());
  if (!list->loaded()) std::printf("(the server is still loading models)\n");
  std::printf("%-20s %-8s %-24s %-14s %s\n", "NAME", "KIND", "SERVES", "ARCH",
              "FILE");
  for (const v1::ModelInfo& m : list->models()) {
    // A ViT's width/patch x depth; an sde network's input size.
    std::string arch = "-";
    if (m.patch_size() != 0) {
      arch = absl::StrCat("d", m.embed_dim(), "/p", m.patch_size(), "x",
                          m.depth());
    } else if (m.input_width() != 0) {
      arch = absl::StrCat("in", m.input_width(), "x", m.input_height());
    }
    std::printf("%-20s %-8s %-24s %-14s %s\n", m.name().c_str(),
                m.kind().empty() ? "-" : m.kind().c_str(),
                m.label().empty() ? "(none)" : m.label().c_str(), arch.c_str(),
                m.file().c_str());
    if (!m.refused_version().empty()) {
      std::printf("  refused version %s: %s\n", m.refused_version().c_str(),
                  m.refused_reason().c_str());
    }
  }
  return refused;
}

}  // namespace

int RunModels(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "models",
      "[--reload]",
      {{"reload", "",
        "rescan the server's model directory first (hot reload; admin)"}}};
  return RunCommand(spec, args, Models);
}

}  // namespace transeg::client
