#include "client/command_support.h"

#include <cstdio>

#include "client/connection.h"

namespace transeg::client {

int RunCommand(const CommandSpec& spec, const std::vector<std::string>& args,
               const std::function<absl::Status(const CommandLine&)>& body) {
  std::vector<FlagSpec> flags = spec.flags;
  for (FlagSpec& f : ConnectionFlags()) flags.push_back(std::move(f));
  flags.push_back({"help", "", "show this help"});
  const std::string usage = "usage: transeg " + spec.name + " " +
                            spec.synopsis + "\n" + CommandLine::Usage(flags);
  absl::StatusOr<CommandLine> line = CommandLine::Parse(args, flags);
  if (!line.ok()) {
    std::fprintf(stderr, "transeg %s: %s\n%s", spec.name.c_str(),
                 std::string(line.status().message()).c_str(), usage.c_str());
    return 2;
  }
  if (line->Has("help")) {
    std::printf("%s", usage.c_str());
    return 0;
  }
  const absl::Status status = body(*line);
  if (status.ok()) return 0;
  std::fprintf(stderr, "transeg %s: %s: %s\n", spec.name.c_str(),
               absl::StatusCodeToString(status.code()).c_str(),
               std::string(status.message()).c_str());
  return 1;
}

}  // namespace transeg::client
