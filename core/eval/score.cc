#include "core/eval/score.h"

#include <algorithm>
#include <atomic>
#include <functional>
#include <mutex>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace transeg::eval {
namespace {

namespace fs = std::filesystem;

int ThreadCount(const ScoreOptions& options, size_t jobs) {
  int threads = options.num_threads > 0
                    ? options.num_threads
                    : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::max(threads, 1);
  return static_cast<int>(std::min<size_t>(threads, std::max<size_t>(jobs, 1)));
}

// Runs job(worker, index) for index 0..count-1 on `threads` workers, each
// taking the next index; stops handing out work after the first error,
// which it returns (the lowest-index error among those seen).
absl::Status ParallelFor(size_t count, int threads,
                         const std::function<absl::Status(int, size_t)>& job) {
  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::mutex mu;
  size_t error_index = count;
  absl::Status error;
  auto work = [&](int worker) {
    for (size_t i = next++; i < count && !failed; i = next++) {
      absl::Status status = job(worker, i);
      if (!status.ok()) {
        std::lock_guard<std::mutex> lock(mu);
        failed = true;
        if (i < error_index) {
          error_index = i;
          error = std::move(status);
        }
      }
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < threads; ++w) pool.emplace_back(work, w);
  work(0);
  for (std::thread& t : pool) t.join();
  return error;
}

absl::Status CheckDirectory(const fs::path& dir, const char* what) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return absl::NotFoundError(
        absl::StrCat(what, " directory ", dir.string(), " does not exist"));
  }
  return absl::OkStatus();
}

bool IsPng(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".png";
}

// PNG files directly in `dir`, sorted by name.
std::vector<fs::path> PngFilesIn(const fs::path& dir) {
  std::vector<fs::path> files;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && IsPng(e.path())) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

// The prediction for `gt_file` (relative path `rel`): the same relative
// path with a .png extension, else the same file name at the top level.
absl::StatusOr<fs::path> FindPrediction(const fs::path& pred_dir,
                                        const fs::path& rel) {
  fs::path mirrored = pred_dir / rel;
  mirrored.replace_extension(".png");
  std::error_code ec;
  if (fs::is_regular_file(mirrored, ec)) return mirrored;
  fs::path flat = pred_dir / rel.filename();
  flat.replace_extension(".png");
  if (fs::is_regular_file(flat, ec)) return flat;
  return absl::NotFoundError(absl::StrCat("no prediction for ", rel.string(),
                                          " (looked for ", mirrored.string(),
                                          " and ", flat.string(), ")"));
}

std::string ClassName(const data::Ontology& ontology, int id) {
  const data::ClassInfo* c = ontology.Find(id);
  return c != nullptr ? c->name : absl::StrCat("id_", id);
}

nlohmann::json StatsJson(const Statistics& s) {
  return {{"mean", s.mean}, {"recall", s.recall}, {"decay", s.decay}};
}

}  // namespace

absl::StatusOr<MiouReport> ScoreSegmentation(const fs::path& pred_dir,
                                             const fs::path& gt_dir,
                                             const data::Ontology& ontology,
                                             const ScoreOptions& options) {
  TRANSEG_RETURN_IF_ERROR(CheckDirectory(pred_dir, "prediction"));
  TRANSEG_RETURN_IF_ERROR(CheckDirectory(gt_dir, "ground-truth"));
  std::vector<fs::path> gt_files;
  for (const fs::directory_entry& e :
       fs::recursive_directory_iterator(gt_dir)) {
    if (e.is_regular_file() && IsPng(e.path())) gt_files.push_back(e.path());
  }
  std::sort(gt_files.begin(), gt_files.end());
  if (gt_files.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("no PNG ground truth under ", gt_dir.string()));
  }
  // Pair everything before reading pixels so a missing file fails fast.
  std::vector<fs::path> pred_files;
  for (const fs::path& gt : gt_files) {
    TRANSEG_ASSIGN_OR_RETURN(
        fs::path pred, FindPrediction(pred_dir, fs::relative(gt, gt_dir)));
    pred_files.push_back(std::move(pred));
  }
  std::vector<int> ignore;
  for (const data::ClassInfo& c : ontology.classes()) {
    if (ontology.IsIgnored(c.id)) ignore.push_back(c.id);
  }
  const int threads = ThreadCount(options, gt_files.size());
  std::vector<ConfusionMatrix> matrices(
      threads, ConfusionMatrix(ontology.max_id() + 1, ignore));
  TRANSEG_RETURN_IF_ERROR(ParallelFor(
      gt_files.size(), threads, [&](int worker, size_t i) -> absl::Status {
        TRANSEG_ASSIGN_OR_RETURN(
            cv::Mat gt,
            data::ReadLabelMap(gt_files[i], ontology, options.label_options));
        TRANSEG_ASSIGN_OR_RETURN(
            cv::Mat pred,
            data::ReadLabelMap(pred_files[i], ontology, options.label_options));
        absl::Status added = matrices[worker].Add(gt, pred);
        if (!added.ok()) {
          return absl::Status(added.code(),
                              absl::StrCat(pred_files[i].string(), ": ",
                                           std::string(added.message())));
        }
        return absl::OkStatus();
      }));
  for (int w = 1; w < threads; ++w) matrices[0].Merge(matrices[w]);
  return MiouReport{ontology, static_cast<int>(gt_files.size()),
                    ComputeScores(matrices[0])};
}

absl::StatusOr<JfReport> ScoreVideoObjects(const fs::path& pred_dir,
                                           const fs::path& gt_dir,
                                           const ScoreOptions& options) {
  TRANSEG_RETURN_IF_ERROR(CheckDirectory(pred_dir, "prediction"));
  TRANSEG_RETURN_IF_ERROR(CheckDirectory(gt_dir, "ground-truth"));
  // A folder of PNGs is one sequence; otherwise each sub-folder is one.
  std::vector<std::pair<std::string, fs::path>> sequences;
  if (!PngFilesIn(gt_dir).empty()) {
    // "a/seq/" has an empty filename(); the sequence is its last component.
    const fs::path dir =
        gt_dir.filename().empty() ? gt_dir.parent_path() : gt_dir;
    sequences.emplace_back(dir.filename().string(), fs::path());
  } else {
    for (const fs::directory_entry& e : fs::directory_iterator(gt_dir)) {
      if (e.is_directory()) {
        sequences.emplace_back(e.path().filename().string(),
                               e.path().filename());
      }
    }
    std::sort(sequences.begin(), sequences.end());
  }
  if (sequences.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("no sequences under ", gt_dir.string()));
  }
  const data::Ontology& davis = data::Ontology::Davis();
  std::vector<std::vector<ObjectResult>> per_sequence(sequences.size());
  TRANSEG_RETURN_IF_ERROR(ParallelFor(
      sequences.size(), ThreadCount(options, sequences.size()),
      [&](int, size_t s) -> absl::Status {
        const auto& [name, rel] = sequences[s];
        const std::vector<fs::path> frames = PngFilesIn(gt_dir / rel);
        if (frames.size() < 3) {
          return absl::InvalidArgumentError(absl::StrCat(
              "sequence ", name, " has ", frames.size(),
              " frame(s); the semi-supervised protocol needs at least 3"));
        }
        TRANSEG_ASSIGN_OR_RETURN(
            cv::Mat first,
            data::ReadLabelMap(frames.front(), davis, options.label_options));
        TRANSEG_ASSIGN_OR_RETURN(SemiSupervisedSequence sequence,
                                 SemiSupervisedSequence::Create(name, first));
        // The protocol scores frames 1..N-2 (evaluation.py: [:, 1:-1]).
        for (size_t i = 1; i + 1 < frames.size(); ++i) {
          TRANSEG_ASSIGN_OR_RETURN(
              fs::path pred_file,
              FindPrediction(pred_dir / rel, frames[i].filename()));
          TRANSEG_ASSIGN_OR_RETURN(
              cv::Mat gt,
              data::ReadLabelMap(frames[i], davis, options.label_options));
          TRANSEG_ASSIGN_OR_RETURN(
              cv::Mat pred,
              data::ReadLabelMap(pred_file, davis, options.label_options));
          TRANSEG_RETURN_IF_ERROR(sequence.AddFrame(gt, pred));
        }
        TRANSEG_ASSIGN_OR_RETURN(per_sequence[s], sequence.Finish());
        return absl::OkStatus();
      }));
  JfReport report;
  report.sequences = static_cast<int>(sequences.size());
  for (std::vector<ObjectResult>& objects : per_sequence) {
    for (ObjectResult& o : objects) report.objects.push_back(std::move(o));
  }
  report.summary = Summarise(report.objects);
  return report;
}

std::string FormatTable(const MiouReport& report) {
  const SegmentationScores& s = report.scores;
  std::string out = absl::StrFormat(
      "mIoU over %d file(s), ontology '%s' (void/ignore excluded)\n",
      report.files, report.ontology.name());
  out += absl::StrFormat("%-4s %-26s %8s %14s %14s %14s\n", "id", "class",
                         "IoU", "tp", "fp", "fn");
  std::vector<std::string> absent;
  for (const ClassScore& c : s.classes) {
    if (!c.present) {
      if (report.ontology.Find(c.id) != nullptr) {
        absent.push_back(ClassName(report.ontology, c.id));
      }
      continue;
    }
    out += absl::StrFormat("%-4d %-26s %8.2f %14d %14d %14d\n", c.id,
                           ClassName(report.ontology, c.id), 100 * c.iou, c.tp,
                           c.fp, c.fn);
  }
  // Large ontologies (DAVIS has 255 ids) would drown the table in absent
  // classes, so only a short list is spelled out.
  if (!absent.empty() && absent.size() <= 30) {
    out +=
        absl::StrCat("absent from GT and prediction (left out of the mean): ",
                     absl::StrJoin(absent, ", "), "\n");
  } else if (!absent.empty()) {
    out += absl::StrFormat(
        "%d classes absent from GT and prediction (left out of the mean)\n",
        absent.size());
  }
  out += absl::StrFormat("mIoU %.2f over %d present class(es)\n",
                         100 * s.mean_iou, s.present_ids.size());
  out +=
      absl::StrFormat("pixel accuracy %.2f   frequency-weighted IoU %.2f\n",
                      100 * s.pixel_accuracy, 100 * s.frequency_weighted_iou);
  return out;
}

std::string FormatTable(const JfReport& report) {
  std::string out = absl::StrFormat(
      "DAVIS semi-supervised, %d sequence(s), %d object(s) (first and last "
      "frames excluded)\n",
      report.sequences, report.objects.size());
  out += absl::StrFormat("%-24s %7s %7s %7s %7s %7s %7s %7s\n", "object",
                         "frames", "J-M", "J-R", "J-D", "F-M", "F-R", "F-D");
  auto row = [&out](const std::string& name, const std::string& frames,
                    const Statistics& j, const Statistics& f) {
    out += absl::StrFormat("%-24s %7s %7.3f %7.3f %7.3f %7.3f %7.3f %7.3f\n",
                           name, frames, j.mean, j.recall, j.decay, f.mean,
                           f.recall, f.decay);
  };
  for (const ObjectResult& o : report.objects) {
    row(o.name, absl::StrCat(o.j.size()), o.j_stats, o.f_stats);
  }
  row("mean over objects", "", report.summary.j, report.summary.f);
  out += absl::StrFormat("J&F %.3f\n", report.summary.j_and_f);
  return out;
}

std::string ToJson(const MiouReport& report) {
  const SegmentationScores& s = report.scores;
  nlohmann::json doc;
  doc["metric"] = "miou";
  doc["ontology"] = report.ontology.name();
  doc["files"] = report.files;
  doc["miou"] = s.mean_iou;
  doc["pixel_accuracy"] = s.pixel_accuracy;
  doc["fw_iou"] = s.frequency_weighted_iou;
  doc["valid_pixels"] = s.valid_pixels;
  doc["per_class"] = nlohmann::json::object();
  doc["present"] = nlohmann::json::array();
  doc["classes"] = nlohmann::json::array();
  for (const ClassScore& c : s.classes) {
    if (report.ontology.Find(c.id) == nullptr && !c.present) continue;
    const std::string name = ClassName(report.ontology, c.id);
    if (c.present) {
      doc["per_class"][name] = c.iou;
      doc["present"].push_back(name);
    }
    doc["classes"].push_back(
        {{"id", c.id},
         {"name", name},
         {"iou", c.present ? nlohmann::json(c.iou) : nlohmann::json(nullptr)},
         {"tp", c.tp},
         {"fp", c.fp},
         {"fn", c.fn},
         {"present", c.present}});
  }
  return doc.dump(2);
}

std::string ToJson(const JfReport& report) {
  nlohmann::json doc;
  doc["metric"] = "jf";
  doc["sequences"] = report.sequences;
  doc["J&F"] = report.summary.j_and_f;
  doc["J"] = StatsJson(report.summary.j);
  doc["F"] = StatsJson(report.summary.f);
  doc["per_object"] = nlohmann::json::array();
  for (const ObjectResult& o : report.objects) {
    doc["per_object"].push_back({{"name", o.name},
                                 {"frames", o.j.size()},
                                 {"J", StatsJson(o.j_stats)},
                                 {"F", StatsJson(o.f_stats)},
                                 {"J_per_frame", o.j},
                                 {"F_per_frame", o.f}});
  }
  return doc.dump(2);
}

}  // namespace transeg::eval
