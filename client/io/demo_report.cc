#include "client/io/demo_report.h"

#include <algorithm>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/eval/pictures.h"
#include "core/eval/score.h"
#include "core/io/file.h"
#include "core/util/status_macros.h"
#include "opencv2/imgproc.hpp"

namespace transeg::client {
namespace {

absl::Status CheckResult(const DemoSequenceResult& r) {
  auto invalid = [&r](absl::string_view why) {
    return absl::InvalidArgumentError(
        absl::StrCat("demo report of ", r.sequence_id, ": ", why));
  };
  if (r.ontology == nullptr) return invalid("no ontology");
  if (r.frames.empty()) return invalid("no frames");
  if (r.ground_truth.size() != r.frames.size() ||
      r.predictions.size() != r.frames.size()) {
    return invalid(absl::StrCat(r.frames.size(), " frames, ",
                                r.ground_truth.size(), " ground truths and ",
                                r.predictions.size(), " predictions"));
  }
  for (size_t i = 0; i < r.frames.size(); ++i) {
    if (r.ground_truth[i].size() != r.frames[i].size() ||
        r.predictions[i].size() != r.frames[i].size()) {
      return invalid(
          absl::StrCat("frame ", i, " and its labels differ in size"));
    }
  }
  return absl::OkStatus();
}

// The frames a contact sheet shows, in index order: the keyframes (up to
// `rows`), then evenly spaced frames, then the first free ones, until
// min(rows, frames).
std::vector<int64_t> ContactFrames(const DemoSequenceResult& r, int rows) {
  const int64_t n = static_cast<int64_t>(r.frames.size());
  const size_t wanted = static_cast<size_t>(std::min<int64_t>(rows, n));
  std::set<int64_t> chosen;
  for (int64_t k : r.keyframes) {
    if (k >= 0 && k < n && chosen.size() < wanted) chosen.insert(k);
  }
  for (int j = 0; j < rows && chosen.size() < wanted; ++j) {
    chosen.insert(rows == 1 ? 0 : j * (n - 1) / (rows - 1));
  }
  for (int64_t i = 0; i < n && chosen.size() < wanted; ++i) chosen.insert(i);
  return {chosen.begin(), chosen.end()};
}

absl::StatusOr<cv::Mat> ContactSheet(const DemoSequenceResult& r,
                                     const std::vector<int64_t>& shown,
                                     const DemoReportOptions& options) {
  const std::set<int64_t> keyframes(r.keyframes.begin(), r.keyframes.end());
  std::vector<cv::Mat> rows;
  for (int64_t i : shown) {
    TRANSEG_ASSIGN_OR_RETURN(cv::Mat row,
                             eval::SideBySide(r.frames[i], r.ground_truth[i],
                                              r.predictions[i], *r.ontology));
    cv::Mat header(28, row.cols, CV_8UC3, cv::Scalar(255, 255, 255));
    const std::string caption = absl::StrCat(
        "frame ", i,
        keyframes.count(i) ? "  (keyframe: annotated)" : "  (propagated)");
    cv::putText(
        header, caption, {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.55,
        keyframes.count(i) ? cv::Scalar(0, 0, 200) : cv::Scalar(0, 0, 0), 1,
        cv::LINE_AA);
    rows.push_back(header);
    rows.push_back(row);
  }
  cv::Mat sheet;
  cv::vconcat(rows, sheet);
  // Wide frames (DAVIS 854 px, three panels) would make a sheet of many
  // megabytes; a browser shows it scaled anyway.
  if (sheet.cols > options.max_contact_width) {
    const double scale =
        static_cast<double>(options.max_contact_width) / sheet.cols;
    cv::resize(sheet, sheet, cv::Size(), scale, scale, cv::INTER_AREA);
  }
  return sheet;
}

// The Score reply as the core report the chart functions draw.
eval::MiouReport ToMiouReport(const v1::ScoreReport& score,
                              const data::Ontology& ontology) {
  eval::MiouReport report{.ontology = ontology, .files = 0, .scores = {}};
  report.files = static_cast<int>(score.frames());
  report.scores.mean_iou = score.miou();
  report.scores.pixel_accuracy = score.pixel_accuracy();
  for (const v1::ClassScore& c : score.per_class()) {
    eval::ClassScore core;
    core.id = c.class_id();
    core.iou = c.iou();
    core.present = true;
    report.scores.classes.push_back(core);
    report.scores.present_ids.push_back(c.class_id());
  }
  return report;
}

std::string ScoreSummary(const v1::ScoreReport& score, bool jf) {
  if (jf) {
    return absl::StrFormat("J&amp;F %.3f (J %.3f, F %.3f)", score.j_and_f(),
                           score.j().mean(), score.f().mean());
  }
  return absl::StrFormat("mIoU %.3f, pixel accuracy %.3f", score.miou(),
                         score.pixel_accuracy());
}

std::string ScoreSummary(const DemoSequenceResult& r) {
  return ScoreSummary(r.score, r.score_is_jf);
}

// The headline number: J&F or mIoU.
double Headline(const v1::ScoreReport& score, bool jf) {
  return jf ? score.j_and_f() : score.miou();
}

// How far the picks' headline number is above the uniform baseline's.
double PicksOverUniform(const DemoSequenceResult& r) {
  return Headline(r.score, r.score_is_jf) -
         Headline(r.uniform_score, r.score_is_jf);
}

// The uniform baseline's cell of the summary table; "&ndash;" without one.
std::string UniformCell(const DemoSequenceResult& r) {
  if (r.uniform_keyframes.empty()) return "&ndash;";
  return absl::StrFormat("%s (picks %+.3f)",
                         ScoreSummary(r.uniform_score, r.score_is_jf),
                         PicksOverUniform(r));
}

std::string SequenceSection(const DemoSequenceResult& r,
                            const std::vector<int64_t>& shown) {
  std::string html = absl::StrFormat(
      "<h2>%s</h2>\n<p>%s &middot; %d frames &middot; model <code>%s</code> "
      "&middot; %s</p>\n",
      eval::XmlEscape(r.sequence_id), eval::XmlEscape(r.source),
      r.frames.size(), eval::XmlEscape(r.model), ScoreSummary(r));
  absl::StrAppend(&html, "<p>Keyframes picked by ADS (pick order): ",
                  absl::StrJoin(r.keyframes, ", "),
                  "; the simulated annotator labelled these from ground truth "
                  "and every other frame was propagated.</p>\n");
  if (!r.earlier_annotations.empty()) {
    absl::StrAppend(
        &html,
        "<p><strong>Not a fresh choice:</strong> annotated before this run "
        "but not picked: ",
        absl::StrJoin(r.earlier_annotations, ", "),
        ". The selection kept these as keyframes and picked around them, "
        "and the picks were propagated without them. Run the demo on a new "
        "store (--data-dir) to compare a fresh choice with the "
        "baseline.</p>\n");
  }
  if (!r.uniform_keyframes.empty()) {
    absl::StrAppend(
        &html,
        absl::StrFormat(
            "<p>Baseline, evenly spaced keyframes (frame i&middot;n/K): %s, "
            "propagated the same way: %s. The picks score %+.3f against "
            "it.</p>\n",
            absl::StrJoin(r.uniform_keyframes, ", "),
            ScoreSummary(r.uniform_score, r.score_is_jf), PicksOverUniform(r)));
  }
  if (r.score_is_jf) {
    absl::StrAppend(
        &html,
        absl::StrFormat(
            "<table><tr><th></th><th>mean</th><th>recall</th>"
            "<th>decay</th></tr>\n<tr><td>J</td><td>%.3f</td>"
            "<td>%.3f</td><td>%.3f</td></tr>\n<tr><td>F</td>"
            "<td>%.3f</td><td>%.3f</td><td>%.3f</td></tr></table>\n",
            r.score.j().mean(), r.score.j().recall(), r.score.j().decay(),
            r.score.f().mean(), r.score.f().recall(), r.score.f().decay()));
  } else {
    absl::StrAppend(&html,
                    "<table><tr><th>class</th><th>IoU</th><th>ground-truth "
                    "pixels</th></tr>\n");
    for (const v1::ClassScore& c : r.score.per_class()) {
      absl::StrAppend(
          &html,
          absl::StrFormat("<tr><td>%s</td><td>%.3f</td><td>%d</td></tr>\n",
                          eval::XmlEscape(c.name()), c.iou(), c.gt_pixels()));
    }
    absl::StrAppend(&html, "</table>\n<p><img src=\"",
                    eval::XmlEscape(r.sequence_id),
                    "_iou.png\" alt=\"per-class IoU\"></p>\n");
  }
  std::string rows;
  for (int64_t i : shown) absl::StrAppend(&rows, rows.empty() ? "" : ", ", i);
  absl::StrAppend(&html, "<p>Contact sheet (frames ", rows,
                  "): frame | ground truth | prediction.</p>\n<p><img src=\"",
                  eval::XmlEscape(r.sequence_id),
                  "_contact.png\" alt=\"contact sheet\"></p>\n");
  return html;
}

// The attention figures of `r`, when it has them: writes the two PNGs into
// `dir` and returns the page's section for them (empty without).
absl::StatusOr<std::string> AttentionSection(const DemoSequenceResult& r,
                                             const std::filesystem::path& dir) {
  if (!r.attention) return std::string();
  const DemoAttentionFigures& a = *r.attention;
  const std::string heatmap = absl::StrCat(r.sequence_id, "_attention.png");
  const std::string mask = absl::StrCat(r.sequence_id, "_attention_mask.png");
  TRANSEG_RETURN_IF_ERROR(io::WriteFileBytes(dir / heatmap, a.heatmap_png));
  TRANSEG_RETURN_IF_ERROR(io::WriteFileBytes(dir / mask, a.mask_png));
  return absl::StrFormat(
      "<h3>Attention of %s, frame %d</h3>\n<p>The last block's attention "
      "of the CLS token over the patches, averaged over the heads "
      "(ExtractFeatures, attention_maps), over the frame with its colour "
      "scale; and DINO's mask of the patches holding 60%% of it.</p>\n"
      "<p><img src=\"%s\" alt=\"mean CLS attention\"> <img src=\"%s\" "
      "alt=\"60%% attention mask\"></p>\n",
      eval::XmlEscape(a.model), a.frame, eval::XmlEscape(heatmap),
      eval::XmlEscape(mask));
}

}  // namespace

absl::Status WriteDemoReport(const std::vector<DemoSequenceResult>& results,
                             const std::vector<StageTiming>& timings,
                             const std::filesystem::path& dir,
                             const DemoReportOptions& options) {
  for (const DemoSequenceResult& r : results) {
    TRANSEG_RETURN_IF_ERROR(CheckResult(r));
  }
  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(dir));
  std::string html =
      "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">\n"
      "<title>transeg demo report</title>\n<style>body{font-family:sans-serif;"
      "max-width:1400px;margin:2em}table{border-collapse:collapse}td,th{border:"
      "1px solid #ccc;padding:2px 8px;text-align:right}img{max-width:100%}"
      "</style></head><body>\n<h1>transeg demo</h1>\n<p>Upload, automatic "
      "data selection (SelectFrames), simulated annotation (SubmitMasks), "
      "label propagation (Propagate) and scoring (Score), all through the "
      "gRPC services.</p>\n<table><tr><th>sequence</th><th>frames</th>"
      "<th>keyframes</th><th>score</th><th>evenly spaced keyframes</th>"
      "</tr>\n";
  for (const DemoSequenceResult& r : results) {
    absl::StrAppend(
        &html,
        absl::StrFormat("<tr><td>%s</td><td>%d</td><td>%d</td><td>%s</td>"
                        "<td>%s</td></tr>\n",
                        eval::XmlEscape(r.sequence_id), r.frames.size(),
                        r.keyframes.size(), ScoreSummary(r), UniformCell(r)));
  }
  absl::StrAppend(&html, "</table>\n");
  for (const DemoSequenceResult& r : results) {
    const std::vector<int64_t> shown = ContactFrames(r, options.contact_rows);
    TRANSEG_ASSIGN_OR_RETURN(const cv::Mat sheet,
                             ContactSheet(r, shown, options));
    TRANSEG_RETURN_IF_ERROR(eval::WritePng(
        dir / absl::StrCat(r.sequence_id, "_contact.png"), sheet));
    if (!r.score_is_jf) {
      TRANSEG_RETURN_IF_ERROR(eval::WriteIouBarChart(
          ToMiouReport(r.score, *r.ontology),
          dir / absl::StrCat(r.sequence_id, "_iou.png")));
    }
    absl::StrAppend(&html, SequenceSection(r, shown));
    TRANSEG_ASSIGN_OR_RETURN(const std::string attention,
                             AttentionSection(r, dir));
    absl::StrAppend(&html, attention);
  }
  absl::StrAppend(&html,
                  "<h2>Timings</h2>\n<table><tr><th>stage</th><th>seconds</th>"
                  "</tr>\n");
  double total = 0;
  for (const StageTiming& t : timings) {
    absl::StrAppend(&html,
                    absl::StrFormat("<tr><td>%s</td><td>%.2f</td></tr>\n",
                                    eval::XmlEscape(t.stage), t.seconds));
    total += t.seconds;
  }
  absl::StrAppend(
      &html, absl::StrFormat("<tr><th>total</th><th>%.2f</th></tr>\n", total),
      "</table>\n</body></html>\n");
  return io::WriteFileBytes(dir / "index.html", html);
}

}  // namespace transeg::client
