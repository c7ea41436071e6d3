// `transeg score`: per-class IoU / mIoU or DAVIS J&F of a prediction folder
// against a ground-truth folder (docs/cli-contract.md). A readable table goes
// to stdout and, with --json, the contract's JSON to a file.
//
// The scoring runs in this process through core/eval, the engine the Score
// RPC also serves; --server is accepted for the contract's uniformity and is
// not needed (both folders are local).
#include <cstdio>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "client/command_support.h"
#include "client/commands.h"
#include "core/data/ontology.h"
#include "core/eval/score.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

absl::Status WriteText(const std::filesystem::path& path,
                       const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out)
    return absl::InternalError(absl::StrCat("cannot write ", path.string()));
  return absl::OkStatus();
}

absl::Status Score(const CommandLine& line) {
  TRANSEG_ASSIGN_OR_RETURN(const std::string pred, line.Require("pred"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string gt, line.Require("gt"));
  const std::string metric = line.Get("metric", "miou");
  const eval::ScoreOptions options;
  std::string table;
  std::string json;
  if (metric == "miou") {
    TRANSEG_ASSIGN_OR_RETURN(
        const data::Ontology ontology,
        data::Ontology::FromNameOrFile(line.Get("ontology", "rellis")));
    TRANSEG_ASSIGN_OR_RETURN(
        const eval::MiouReport report,
        eval::ScoreSegmentation(pred, gt, ontology, options));
    table = eval::FormatTable(report);
    json = eval::ToJson(report);
  } else if (metric == "jf") {
    TRANSEG_ASSIGN_OR_RETURN(const eval::JfReport report,
                             eval::ScoreVideoObjects(pred, gt, options));
    table = eval::FormatTable(report);
    json = eval::ToJson(report);
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("--metric must be miou or jf, got '", metric, "'"));
  }
  std::fputs(table.c_str(), stdout);
  if (line.Has("json")) return WriteText(line.Get("json"), json + "\n");
  return absl::OkStatus();
}

}  // namespace

int RunScore(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "score",
      "--pred DIR --gt DIR --metric miou|jf [--ontology "
      "rellis|rugd|davis|FILE] [--json OUT]",
      {
          {"pred", "DIR", "predicted label PNGs"},
          {"gt", "DIR",
           "ground-truth label PNGs (matched by relative path or name)"},
          {"metric", "miou|jf",
           "per-class IoU / mIoU, or DAVIS J&F (default miou)"},
          {"ontology", "NAME|FILE",
           "rellis (default), rugd, davis or an ontology JSON file"},
          {"json", "OUT", "also write the report as JSON"},
      }};
  return RunCommand(spec, args, Score);
}

}  // namespace transeg::client
