// File: client/commands/command_support.h
//
// What every subcommand does the same way: parse its flags (adding the
// connection flags and --help), and report errors as one line on stderr.
#ifndef TRANSEG_CLIENT_COMMANDS_COMMAND_SUPPORT_H_
#define TRANSEG_CLIENT_COMMANDS_COMMAND_SUPPORT_H_

#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/commands/command_line.h"

namespace transeg::client {

struct CommandSpec {
  // "upload".
  std::string name;
  // Synopsis after the name: "DIR|VIDEO --sequence NAME [...]".
  std::string synopsis;
  // The command's own flags (connection flags and --help are added).
  std::vector<FlagSpec> flags;
};

// Parses `args` against the spec and runs `body`. Returns the exit code:
// 0 on success or --help (usage on stdout); 2 on a usage error (the error and
// the usage on stderr); 1 when `body` fails ("transeg <command>: CODE:
// message" on stderr, one line).
int RunCommand(const CommandSpec& spec, const std::vector<std::string>& args,
               const std::function<absl::Status(const CommandLine&)>& body);

// The int flag `name` of `line` (`fallback` when absent), which must lie in
// [0, 2^30] to fit the int options it sets.
// Errors: GetInt's; INVALID_ARGUMENT "--<name> must be between 0 and 2^30,
// got <value>".
absl::StatusOr<int> Int32Flag(const CommandLine& line, const std::string& name,
                              int fallback);

// The --threads N flag of the commands that compute locally; `what` starts
// its help line ("worker threads" gives "worker threads (default: all
// cores)").
FlagSpec ThreadsFlagSpec(const std::string& what);

// The value of --threads, by default all cores (at least 1).
// Errors: GetInt's.
absl::StatusOr<int> ThreadsFlag(const CommandLine& line);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_COMMAND_SUPPORT_H_
