#include "client/commands/command_support.h"

#include <algorithm>
#include <cstdio>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/commands/connection.h"
#include "core/util/status_macros.h"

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

absl::StatusOr<int> Int32Flag(const CommandLine& line, const std::string& name,
                              int fallback) {
  TRANSEG_ASSIGN_OR_RETURN(const int64_t value, line.GetInt(name, fallback));
  if (value < 0 || value > (int64_t{1} << 30)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--", name, " must be between 0 and 2^30, got ", value));
  }
  return static_cast<int>(value);
}

FlagSpec ThreadsFlagSpec(const std::string& what) {
  return {"threads", "N", what + " (default: all cores)"};
}

absl::StatusOr<int> ThreadsFlag(const CommandLine& line) {
  TRANSEG_ASSIGN_OR_RETURN(
      const int64_t threads,
      line.GetInt("threads",
                  std::max(1u, std::thread::hardware_concurrency())));
  return static_cast<int>(threads);
}

}  // namespace transeg::client
