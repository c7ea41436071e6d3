// `transeg score`: per-class IoU / mIoU or DAVIS J&F of a prediction folder
// against a ground-truth folder (docs/cli-contract.md). A readable table goes
// to stdout and, with --json, the contract's JSON to a file.
//
// The folder form (--pred/--gt) runs in this process through core/eval, the
// engine the Score RPC also serves; --server is not needed for it (both
// folders are local). The --sequence form asks the server (--server, or the
// embedded one) to score a stored sequence's propagation results against
// its uploaded ground truth (Score with sequence_id).
#include <cstdio>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "core/data/ontology.h"
#include "core/eval/score.h"
#include "core/io/file.h"
#include "core/util/status_macros.h"
#include "google/protobuf/util/json_util.h"

namespace transeg::client {
namespace {

// The stored form: the server's ScoreReport as a table (and JSON).
absl::Status ScoreSequence(const CommandLine& line) {
  if (line.Has("pred") || line.Has("gt")) {
    return absl::InvalidArgumentError(
        "--sequence scores stored results; --pred/--gt are the folder form");
  }
  const std::string metric = line.Get("metric", "miou");
  v1::ScoreRequest request;
  request.set_sequence_id(line.Get("sequence"));
  if (metric == "miou") {
    request.set_metric(v1::METRIC_MIOU);
  } else if (metric == "jf") {
    request.set_metric(v1::METRIC_JF);
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("--metric must be miou or jf, got '", metric, "'"));
  }
  request.set_ontology(line.Get("ontology"));
  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  TRANSEG_ASSIGN_OR_RETURN(const v1::ScoreReport report,
                           connection.client->Score(request));
  // The folder form's layout (core/eval FormatTable): the summary lines
  // start with "mIoU" / "J&F" as there.
  std::string table;
  if (metric == "miou") {
    table = absl::StrFormat(
        "sequence %s: mIoU over %d frame(s) (void/ignore excluded)\n"
        "%-4s %-26s %8s %14s\n",
        request.sequence_id(), report.frames(), "id", "class", "IoU",
        "gt_pixels");
    for (const v1::ClassScore& c : report.per_class()) {
      absl::StrAppendFormat(&table, "%-4d %-26s %8.2f %14d\n", c.class_id(),
                            c.name(), 100 * c.iou(), c.gt_pixels());
    }
    absl::StrAppendFormat(&table,
                          "mIoU %.2f over %d present class(es)\n"
                          "pixel accuracy %.2f\n",
                          100 * report.miou(), report.per_class_size(),
                          100 * report.pixel_accuracy());
  } else {
    table = absl::StrFormat(
        "sequence %s: DAVIS semi-supervised, %d frame(s) scored (first and "
        "last excluded)\n"
        "%-3s %7s %7s %7s\n%-3s %7.3f %7.3f %7.3f\n%-3s %7.3f %7.3f %7.3f\n"
        "J&F %.3f\n",
        request.sequence_id(), report.frames(), "", "mean", "recall", "decay",
        "J", report.j().mean(), report.j().recall(), report.j().decay(), "F",
        report.f().mean(), report.f().recall(), report.f().decay(),
        report.j_and_f());
  }
  std::fputs(table.c_str(), stdout);
  if (!line.Has("json")) return absl::OkStatus();
  std::string json;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  if (!google::protobuf::util::MessageToJsonString(report, &json, options)
           .ok()) {
    return absl::InternalError("cannot print the report as JSON");
  }
  return io::WriteFileBytes(line.Get("json"), json);
}

absl::Status Score(const CommandLine& line) {
  if (line.Has("sequence")) return ScoreSequence(line);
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
  if (line.Has("json"))
    return io::WriteFileBytes(line.Get("json"), json + "\n");
  return absl::OkStatus();
}

}  // namespace

int RunScore(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "score",
      "--pred DIR --gt DIR --metric miou|jf [--ontology "
      "rellis|rugd|davis|FILE] [--json OUT]\n"
      "       transeg score --sequence NAME --metric miou|jf [--ontology "
      "NAME] [--json OUT]",
      {
          {"pred", "DIR", "predicted label PNGs"},
          {"gt", "DIR",
           "ground-truth label PNGs (matched by relative path or name)"},
          {"metric", "miou|jf",
           "per-class IoU / mIoU, or DAVIS J&F (default miou)"},
          {"ontology", "NAME|FILE",
           "rellis (default), rugd, davis or an ontology JSON file"},
          {"json", "OUT", "also write the report as JSON"},
          {"sequence", "NAME",
           "score a stored sequence's propagation results against its "
           "uploaded ground truth, on the server"},
      }};
  return RunCommand(spec, args, Score);
}

}  // namespace transeg::client
