// File: client/commands/commands.h
//
// The `transeg` subcommands (docs/cli-contract.md). Each takes the words
// after its name and returns the process exit code, printing results on
// stdout and a one-line error on stderr.
#ifndef TRANSEG_CLIENT_COMMANDS_COMMANDS_H_
#define TRANSEG_CLIENT_COMMANDS_COMMANDS_H_

#include <string>
#include <vector>

namespace transeg::client {

int RunUpload(const std::vector<std::string>& args);
int RunSequences(const std::vector<std::string>& args);
int RunDemo(const std::vector<std::string>& args);
int RunScore(const std::vector<std::string>& args);
int RunFeatures(const std::vector<std::string>& args);
int RunAttention(const std::vector<std::string>& args);
int RunSelect(const std::vector<std::string>& args);
int RunPropagate(const std::vector<std::string>& args);
int RunPicks(const std::vector<std::string>& args);
int RunPushMasks(const std::vector<std::string>& args);
int RunLive(const std::vector<std::string>& args);
int RunExport(const std::vector<std::string>& args);
int RunModels(const std::vector<std::string>& args);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_COMMANDS_H_
