// `transeg demo`: the main job, end to end on the embedded default.
#include "client/command_support.h"
#include "client/commands.h"

namespace transeg::client {

int RunDemo(const std::vector<std::string>& args) {
  const CommandSpec spec{"demo", "[--frames DIR]", {}};
  int exit_code = 0;
  std::optional<CommandLine> line = ParseCommand(spec, args, &exit_code);
  if (!line) return exit_code;
  return ReportError(spec.name,
                     absl::UnimplementedError("demo is being written"));
}

}  // namespace transeg::client
