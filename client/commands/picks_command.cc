// `transeg picks`: runs SelectFrames and writes the frames to annotate into
// a folder an annotation tool opens (client/io/annotation_formats.h), or into
// a ZIP archive of that folder when --out ends in ".zip" (what CVAT takes):
//   --format ids (default) or colour:
//     DIR/<sequence>/<index, 6 digits>.<jpg|png>  the stored bytes as they are
//     DIR/colours.txt            colour only: the ontology's colours to paint
//   --format cvat-mask, a CVAT "Segmentation mask 1.1" task:
//     DIR/JPEGImages/<sequence>_<index, 6 digits>.<jpg|png>
//     DIR/labelmap.txt, DIR/ImageSets/Segmentation/default.txt
//   DIR/manifest.json                            the round and every pick
// The files hold nothing run-dependent (no times, no paths outside DIR), so
// a remote and an embedded run over the same store write identical bytes.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/io/annotation_formats.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "client/io/file_tree.h"
#include "client/io/progress_bar.h"
#include "core/data/ontology.h"
#include "core/util/sha256.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;

// --strategy: propagation (the default), diversity, diversity_uncertainty
// (or its older name uncertainty).
absl::StatusOr<v1::SelectionStrategy> ParseStrategy(const std::string& text) {
  if (text.empty() || text == "propagation")
    return v1::SELECTION_STRATEGY_PROPAGATION;
  if (text == "diversity") return v1::SELECTION_STRATEGY_DIVERSITY;
  if (text == "diversity_uncertainty" || text == "uncertainty")
    return v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY;
  return absl::InvalidArgumentError(
      absl::StrCat("--strategy must be propagation, diversity or "
                   "diversity_uncertainty, got '",
                   text, "'"));
}

// The manifest's name of a strategy (the store's PickRecord::strategy).
const char* StrategyName(v1::SelectionStrategy strategy) {
  switch (strategy) {
    case v1::SELECTION_STRATEGY_DIVERSITY:
      return "diversity";
    case v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY:
      return "diversity+uncertainty";
    default:
      return "propagation";
  }
}

absl::StatusOr<v1::DescriptorSource> ParseDescriptor(const std::string& text) {
  if (text.empty() || text == "builtin") return v1::DESCRIPTOR_SOURCE_BUILTIN;
  if (text == "vit-cls") return v1::DESCRIPTOR_SOURCE_VIT_CLS;
  if (text == "vit-patch-mean") return v1::DESCRIPTOR_SOURCE_VIT_PATCH_MEAN;
  if (text == "depth") return v1::DESCRIPTOR_SOURCE_DEPTH;
  return absl::InvalidArgumentError(
      absl::StrCat("--descriptor must be builtin, vit-cls, vit-patch-mean or "
                   "depth, got '",
                   text, "'"));
}

absl::StatusOr<v1::Student> ParseStudent(const std::string& text) {
  if (text.empty()) return v1::STUDENT_UNSPECIFIED;
  if (text == "label-entropy") return v1::STUDENT_LABEL_ENTROPY;
  if (text == "depth") return v1::STUDENT_DEPTH;
  return absl::InvalidArgumentError(absl::StrCat(
      "--student must be label-entropy or depth, got '", text, "'"));
}

// The file extension of stored frame bytes (JPEG or PNG, as the store
// accepts).
absl::StatusOr<std::string> Extension(const std::string& bytes,
                                      const std::string& name) {
  if (bytes.rfind("\x89PNG", 0) == 0) return std::string("png");
  if (bytes.rfind("\xFF\xD8", 0) == 0) return std::string("jpg");
  return absl::DataLossError(
      absl::StrCat("frame ", name, " is neither JPEG nor PNG"));
}

absl::Status Picks(const CommandLine& line) {
  v1::SelectRequest request;
  const std::vector<std::string> sequences = line.GetAll("sequence");
  if (sequences.empty())
    return absl::InvalidArgumentError("--sequence is required");
  for (const std::string& s : sequences) request.add_sequence_ids(s);
  TRANSEG_ASSIGN_OR_RETURN(int budget, Int32Flag(line, "budget", 0));
  TRANSEG_ASSIGN_OR_RETURN(int global, Int32Flag(line, "global-budget", 0));
  if ((budget > 0) == (global > 0)) {
    return absl::InvalidArgumentError(
        "give exactly one of --budget K and --global-budget K (K > 0)");
  }
  request.set_budget_per_sequence(budget);
  request.set_global_budget(global);
  TRANSEG_ASSIGN_OR_RETURN(v1::SelectionStrategy strategy,
                           ParseStrategy(line.Get("strategy")));
  request.set_strategy(strategy);
  TRANSEG_ASSIGN_OR_RETURN(double lambda, line.GetDouble("lambda", 0.0));
  request.set_lambda(lambda);
  TRANSEG_ASSIGN_OR_RETURN(int round, Int32Flag(line, "round", 0));
  request.set_round(round);
  TRANSEG_ASSIGN_OR_RETURN(int64_t first, line.GetInt("first-index", 0));
  request.set_first_index(first);
  TRANSEG_ASSIGN_OR_RETURN(v1::DescriptorSource source,
                           ParseDescriptor(line.Get("descriptor")));
  request.set_descriptor_source(source);
  request.set_model(line.Get("model"));
  TRANSEG_ASSIGN_OR_RETURN(v1::Student student,
                           ParseStudent(line.Get("student")));
  request.set_student(student);
  request.set_depth_model(line.Get("depth-model"));
  request.set_include_images(true);
  TRANSEG_ASSIGN_OR_RETURN(MaskFormat format,
                           ParseMaskFormat(line.Get("format")));
  const std::string ontology_name = line.Get("ontology");
  const data::Ontology* ontology = nullptr;
  if (format != MaskFormat::kIds) {
    ontology = data::Ontology::FindBuiltin(ontology_name);
    if (ontology == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--format ", line.Get("format"),
          " needs --ontology davis, rellis, rellis-train or rugd, got '",
          ontology_name, "'"));
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(std::string out_flag, line.Require("out"));
  const fs::path out_dir(out_flag);
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<FileTreeWriter> out,
                           FileTreeWriter::Create(out_dir));

  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  const int64_t total =
      budget > 0 ? int64_t{budget} * static_cast<int64_t>(sequences.size())
                 : global;
  ProgressBar progress(absl::StrCat("picks round ", round), total);
  const bool show_progress = !line.Has("no-progress");
  nlohmann::json picks = nlohmann::json::array();
  std::vector<std::string> stems;  // cvat-mask: the task's images in order.
  std::map<std::string, int> per_sequence;
  absl::Status write_status;
  const absl::Status status =
      connection.client->SelectFrames(request, [&](v1::Pick& pick) {
        const std::string name =
            absl::StrCat(pick.sequence_id(), "/", pick.index());
        // The id names a folder under DIR: never one outside it.
        if (pick.sequence_id().empty() || pick.sequence_id() == "." ||
            pick.sequence_id() == ".." ||
            pick.sequence_id().find('/') != std::string::npos) {
          write_status = absl::InvalidArgumentError(
              absl::StrCat("the server sent sequence id '", pick.sequence_id(),
                           "', which is no folder name"));
          return false;
        }
        const std::string& bytes = pick.frame().image();
        if (Sha256Hex(bytes) != pick.frame().sha256()) {
          write_status = absl::DataLossError(absl::StrCat(
              "frame ", name, ": received bytes do not match their sha256"));
          return false;
        }
        absl::StatusOr<std::string> ext = Extension(bytes, name);
        if (!ext.ok()) {
          write_status = ext.status();
          return false;
        }
        const std::string stem =
            format == MaskFormat::kCvatMask
                ? CvatStem({pick.sequence_id(), pick.index()})
                : absl::StrFormat("%06d", pick.index());
        const fs::path folder = format == MaskFormat::kCvatMask
                                    ? fs::path("JPEGImages")
                                    : fs::path(pick.sequence_id());
        const fs::path relative = folder / absl::StrCat(stem, ".", *ext);
        write_status = out->Write(relative.generic_string(), bytes);
        if (!write_status.ok()) return false;
        picks.push_back(
            {{"sequence", pick.sequence_id()},
             {"index", pick.index()},
             {"rank", pick.rank()},
             {"file", relative.generic_string()},
             {"sha256", pick.frame().sha256()},
             {"diversity", pick.diversity()},
             {"uncertainty", pick.uncertainty()},
             {"score", pick.score()},
             {"batch", {pick.batch().begin(), pick.batch().end()}}});
        if (format == MaskFormat::kCvatMask) {
          picks.back()["stem"] = stem;
          stems.push_back(stem);
        }
        ++per_sequence[pick.sequence_id()];
        if (show_progress)
          progress.Advance(1, static_cast<int64_t>(bytes.size()));
        return true;
      });
  if (show_progress) progress.Finish();
  TRANSEG_RETURN_IF_ERROR(write_status);
  TRANSEG_RETURN_IF_ERROR(status);
  const std::string strategy_name = StrategyName(strategy);
  nlohmann::json manifest = {
      {"round", round}, {"strategy", strategy_name}, {"picks", picks}};
  if (format == MaskFormat::kCvatMask) {
    TRANSEG_ASSIGN_OR_RETURN(std::string labelmap,
                             FormatCvatLabelmap(*ontology));
    TRANSEG_RETURN_IF_ERROR(out->Write("labelmap.txt", labelmap));
    TRANSEG_RETURN_IF_ERROR(out->Write("ImageSets/Segmentation/default.txt",
                                       FormatCvatImageSet(stems)));
  } else if (format == MaskFormat::kColour) {
    TRANSEG_RETURN_IF_ERROR(
        out->Write("colours.txt", FormatColourLegend(*ontology)));
  }
  if (format != MaskFormat::kIds) {
    // ids folders keep the manifest they always had.
    manifest["format"] = line.Get("format");
    manifest["ontology"] = ontology_name;
  }
  TRANSEG_RETURN_IF_ERROR(out->Write("manifest.json", manifest.dump(2) + "\n"));
  TRANSEG_RETURN_IF_ERROR(out->Finish());
  std::string counts;
  for (const auto& [id, n] : per_sequence)
    absl::StrAppend(&counts, counts.empty() ? "" : ", ", id, " ", n);
  std::printf("round %d (%s): %zu picks (%s) written to %s\n", round,
              strategy_name.c_str(), picks.size(), counts.c_str(),
              out_dir.string().c_str());
  return absl::OkStatus();
}

}  // namespace

int RunPicks(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "picks",
      "--sequence S [--sequence T ...] (--budget K | --global-budget K) "
      "[--strategy propagation|diversity|diversity_uncertainty] [--lambda L] "
      "[--round R] "
      "[--descriptor builtin|vit-cls|vit-patch-mean|depth] [--model NAME] "
      "[--student label-entropy|depth] [--depth-model NAME] "
      "[--format ids|cvat-mask|colour --ontology davis|rellis|rellis-train|"
      "rugd] --out DIR|FILE.zip",
      {
          {"sequence", "NAME",
           "sequence to pick from (repeat, or separate with commas)"},
          {"budget", "K", "new frames to pick in each sequence"},
          {"global-budget", "K", "new frames to pick over all sequences"},
          {"strategy", "NAME",
           "propagation (default: least predicted propagation error, "
           "earlier keyframes kept), diversity (eq. 2) or "
           "diversity_uncertainty (eq. 3, also 'uncertainty'; the "
           "label-entropy student needs masks from an earlier round)"},
          {"lambda", "L",
           "weight of the uncertainty (default 1000; diversity_uncertainty "
           "only)"},
          {"round", "R", "selection round, 0-based (default 0)"},
          {"first-index", "I",
           "first pick of a sequence without earlier picks (default: its "
           "first frame; propagation: a pick the others are chosen around, "
           "default none)"},
          {"descriptor", "NAME",
           "builtin (default), vit-cls, vit-patch-mean or depth"},
          {"model", "NAME",
           "the server's ViT for the vit-* descriptors, its sde model for "
           "depth"},
          {"student", "NAME",
           "uncertainty's student: label-entropy (default) or depth (Hoyer's "
           "depth student; needs no masks)"},
          {"depth-model", "NAME",
           "the sde model the depth student learns from (default: --model "
           "with --descriptor depth)"},
          {"out", "DIR",
           "folder for the frames and manifest.json, or FILE.zip for the "
           "same files in a ZIP archive (CVAT imports ZIPs)"},
          {"format", "NAME",
           "ids (default: DIR/<sequence>/<index>.<ext>), cvat-mask (a CVAT "
           "Segmentation mask 1.1 task) or colour (ids layout plus "
           "colours.txt)"},
          {"ontology", "NAME",
           "davis, rellis, rellis-train or rugd: the labelmap / colours "
           "(needed by cvat-mask and colour)"},
          {"no-progress", "", "do not draw the progress bar"},
      }};
  return RunCommand(spec, args, Picks);
}

}  // namespace transeg::client
