// File: client/commands/command_line.h
//
// Parsing of `transeg <command> [--flag value | --flag=value | --switch]
// [ARG...]` against the flags a command declares (the contract in
// docs/cli-contract.md). Unknown flags and missing values are errors.
#ifndef TRANSEG_CLIENT_COMMANDS_COMMAND_LINE_H_
#define TRANSEG_CLIENT_COMMANDS_COMMAND_LINE_H_

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace transeg::client {

struct FlagSpec {
  // Name without the leading dashes, e.g. "sequence".
  std::string name;
  // Placeholder of the value ("NAME"); empty for a switch without value.
  std::string value_name;
  // One-line description for --help.
  std::string help;
};

class CommandLine {
 public:
  // Parses `args` (the words after the command name).
  // Errors: INVALID_ARGUMENT for an unknown flag, a missing value, or a
  // value given to a switch.
  static absl::StatusOr<CommandLine> Parse(const std::vector<std::string>& args,
                                           const std::vector<FlagSpec>& specs);

  bool Has(const std::string& name) const { return values_.count(name) > 0; }
  // The flag's value, or `fallback` when absent.
  std::string Get(const std::string& name,
                  const std::string& fallback = "") const;
  // The value parsed as an integer / a float.
  // Errors: INVALID_ARGUMENT naming the flag when it does not parse.
  absl::StatusOr<int64_t> GetInt(const std::string& name,
                                 int64_t fallback) const;
  absl::StatusOr<double> GetDouble(const std::string& name,
                                   double fallback) const;
  // Every value of a repeatable flag in command-line order, each split at
  // commas ("--sequence a --sequence b,c" gives a, b, c); empty entries are
  // dropped. Empty when the flag is absent.
  std::vector<std::string> GetAll(const std::string& name) const;
  // The value of a flag that must be given.
  // Errors: INVALID_ARGUMENT "--name is required".
  absl::StatusOr<std::string> Require(const std::string& name) const;

  const std::vector<std::string>& positional() const { return positional_; }

  // "  --name VALUE   help" lines for usage messages.
  static std::string Usage(const std::vector<FlagSpec>& specs);

 private:
  // The last value of each flag, and all of them.
  std::map<std::string, std::string> values_;
  std::map<std::string, std::vector<std::string>> all_values_;
  std::vector<std::string> positional_;
};

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_COMMAND_LINE_H_
