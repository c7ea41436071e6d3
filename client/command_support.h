// File: client/command_support.h
//
// What every subcommand does the same way: parse its flags (adding the
// connection flags and --help), and report errors as one line on stderr.
#ifndef TRANSEG_CLIENT_COMMAND_SUPPORT_H_
#define TRANSEG_CLIENT_COMMAND_SUPPORT_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/command_line.h"

namespace transeg::client {

struct CommandSpec {
  // "upload".
  std::string name;
  // Synopsis after the name: "DIR|VIDEO --sequence NAME [...]".
  std::string synopsis;
  // The command's own flags (connection flags and --help are added).
  std::vector<FlagSpec> flags;
};

// Parses `args`. On --help prints usage and sets *exit_code to 0; on a parse
// error prints it with the usage and sets *exit_code to 2. Returns the parsed
// line only when the command should run.
std::optional<CommandLine> ParseCommand(const CommandSpec& spec,
                                        const std::vector<std::string>& args,
                                        int* exit_code);

// Prints "transeg <command>: <message>" on stderr and returns 1.
int ReportError(const std::string& command, const absl::Status& status);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMAND_SUPPORT_H_
