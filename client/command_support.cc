#include "client/command_support.h"

#include <cstdio>

#include "client/connection.h"

namespace transeg::client {

std::optional<CommandLine> ParseCommand(const CommandSpec& spec,
                                        const std::vector<std::string>& args,
                                        int* exit_code) {
  std::vector<FlagSpec> flags = spec.flags;
  for (FlagSpec& f : ConnectionFlags()) flags.push_back(std::move(f));
  flags.push_back({"help", "", "show this help"});
  const std::string usage = "usage: transeg " + spec.name + " " +
                            spec.synopsis + "\n" + CommandLine::Usage(flags);
  absl::StatusOr<CommandLine> line = CommandLine::Parse(args, flags);
  if (!line.ok()) {
    std::fprintf(stderr, "transeg %s: %s\n%s", spec.name.c_str(),
                 std::string(line.status().message()).c_str(), usage.c_str());
    *exit_code = 2;
    return std::nullopt;
  }
  if (line->Has("help")) {
    std::printf("%s", usage.c_str());
    *exit_code = 0;
    return std::nullopt;
  }
  return std::move(*line);
}

int ReportError(const std::string& command, const absl::Status& status) {
  std::fprintf(stderr, "transeg %s: %s: %s\n", command.c_str(),
               absl::StatusCodeToString(status.code()).c_str(),
               std::string(status.message()).c_str());
  return 1;
}

}  // namespace transeg::client
