#include "client/commands/training_export.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/io/progress_bar.h"
#include "core/io/file.h"
#include "core/util/sha256.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace transeg::client {
namespace {

// The pseudo-class folder of the DINO layout.
constexpr char kDinoClass[] = "transeg";

// The layouts nest folders per sequence: create them as files arrive.
absl::Status WriteFile(const std::filesystem::path& path,
                       const std::string& bytes) {
  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(path.parent_path()));
  return io::WriteFileBytes(path, bytes);
}

// ".jpg" or ".png" from the encoded bytes' signature (the store accepts
// only these two).
std::string ExtensionOf(const std::string& encoded) {
  return encoded.rfind("\x89PNG", 0) == 0 ? ".png" : ".jpg";
}

absl::StatusOr<std::vector<v1::SequenceInfo>> ChosenSequences(
    Client& client, const std::vector<std::string>& names) {
  if (names.empty()) return client.ListSequences();
  std::vector<v1::SequenceInfo> infos;
  for (const std::string& name : names) {
    TRANSEG_ASSIGN_OR_RETURN(v1::SequenceInfo info, client.GetSequence(name));
    infos.push_back(std::move(info));
  }
  return infos;
}

std::vector<int64_t> StoredIndices(const v1::SequenceInfo& info) {
  std::vector<int64_t> indices;
  for (const v1::IndexRange& r : info.stored_ranges()) {
    for (int64_t i = r.begin(); i < r.end(); ++i) indices.push_back(i);
  }
  return indices;
}

// Where one frame goes, relative to the export folder.
std::filesystem::path FramePath(TrainerLayout layout,
                                const std::string& sequence, int64_t index,
                                const std::string& extension) {
  if (layout == TrainerLayout::kDino) {
    return std::filesystem::path(kDinoClass) /
           absl::StrFormat("%s_%06d%s", sequence, index, extension);
  }
  return std::filesystem::path(sequence) / "image_02" / "data" /
         absl::StrFormat("%010d%s", index, extension);
}

// DIR/<sequence>/intrinsics.json of the monodepth layout. monodepth2 keeps
// K normalised by the image size (its KITTIDataset's self.K) and scales it
// by each pyramid level's width and height, so the file carries both forms.
std::string IntrinsicsJson(const v1::SequenceInfo& info) {
  const v1::CameraIntrinsics& k = info.intrinsics();
  const double w = info.width();
  const double h = info.height();
  const nlohmann::json json = {
      {"fx", k.fx()},
      {"fy", k.fy()},
      {"cx", k.cx()},
      {"cy", k.cy()},
      {"width", info.width()},
      {"height", info.height()},
      {"K_normalized",
       {{k.fx() / w, 0.0, k.cx() / w, 0.0},
        {0.0, k.fy() / h, k.cy() / h, 0.0},
        {0.0, 0.0, 1.0, 0.0},
        {0.0, 0.0, 0.0, 1.0}}},
  };
  return json.dump(2) + "\n";
}

// The warning for a sequence whose principal point is far enough from the
// centre that monodepth2's flip augmentation misplaces it, or "".
std::string OffCentreWarning(const v1::SequenceInfo& info) {
  const double offset = info.intrinsics().cx() / info.width() - 0.5;
  if (std::abs(offset) <= kMaxPrincipalPointOffset) return "";
  return absl::StrFormat(
      "sequence %s: cx = %g px is %.1f%% of the width from the centre (%g "
      "px); "
      "monodepth2's horizontal flip assumes a centred principal point, so "
      "flipped frames would see it at %g px: turn the flip off "
      "(docs/training.md)",
      info.sequence_id(), info.intrinsics().cx(), 100 * std::abs(offset),
      info.width() / 2.0, info.width() - info.intrinsics().cx());
}

// Splits the triplet lines into train and val: val takes
// max(n / val_every, batch_size) of them spread evenly (line k when
// floor((k + 1) * v / n) steps up, i.e. every val_every-th when n is a
// multiple), train the rest.
absl::Status SplitTriplets(const std::vector<std::string>& triplets,
                           const TrainingExportOptions& options,
                           TrainingExportSummary* summary, std::string* train,
                           std::string* val) {
  const int64_t n = static_cast<int64_t>(triplets.size());
  const int64_t b = options.batch_size;
  const int64_t v = std::max<int64_t>(n / options.val_every, b);
  if (n - v < b) {
    return absl::FailedPreconditionError(absl::StrCat(
        "monodepth2 drops incomplete batches (drop_last), so its train and "
        "val splits need ",
        b, " triplets each at --batch_size ", b, ": this export has ", n,
        " triplets (frames whose neighbours t-1 and t+1 are both stored) and "
        "needs at least ",
        2 * b, ", e.g. ", 2 * b + 2,
        " consecutive frames of one sequence; export more frames or train "
        "with a smaller --batch_size (--batch-size here)"));
  }
  for (int64_t k = 0; k < n; ++k) {
    if ((k + 1) * v / n > k * v / n) {
      *val += triplets[k];
      ++summary->val_triplets;
    } else {
      *train += triplets[k];
      ++summary->train_triplets;
    }
  }
  return absl::OkStatus();
}

}  // namespace

int64_t DinoIterationsPerEpoch(int64_t frames, int gpus,
                               int batch_size_per_gpu) {
  const int64_t per_gpu = (frames + gpus - 1) / gpus;
  return per_gpu / batch_size_per_gpu;
}

absl::StatusOr<TrainingExportSummary> ExportForTraining(
    Client& client, const TrainingExportOptions& options,
    const std::filesystem::path& dir) {
  if (options.stride < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("stride must be >= 1, not ", options.stride));
  }
  if (options.val_every < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("val_every must be >= 2, not ", options.val_every));
  }
  if (options.batch_size < 1 || options.dino_batch_size_per_gpu < 1 ||
      options.dino_gpus < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "batch sizes and the GPU count must be >= 1, not batch_size ",
        options.batch_size, ", dino_batch_size_per_gpu ",
        options.dino_batch_size_per_gpu, ", dino_gpus ", options.dino_gpus));
  }
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<v1::SequenceInfo> sequences,
                           ChosenSequences(client, options.sequences));

  // Which frames of which sequence: every stride-th for DINO, all for
  // monodepth (its triplets need the neighbours).
  std::vector<std::vector<int64_t>> chosen;
  int64_t total = 0;
  for (const v1::SequenceInfo& info : sequences) {
    const std::vector<int64_t> stored = StoredIndices(info);
    std::vector<int64_t> picked;
    const size_t step =
        options.layout == TrainerLayout::kDino ? options.stride : 1;
    for (size_t k = 0; k < stored.size(); k += step)
      picked.push_back(stored[k]);
    total += static_cast<int64_t>(picked.size());
    chosen.push_back(std::move(picked));
  }

  TrainingExportSummary summary;
  summary.sequences = static_cast<int64_t>(sequences.size());
  // The split files come from the stored indices alone, so an export too
  // short for monodepth2 is refused before any frame is fetched.
  std::string train_lines;
  std::string val_lines;
  if (options.layout == TrainerLayout::kMonodepth) {
    std::vector<std::string> triplets;  // "<sequence> <t> l", export order.
    for (size_t s = 0; s < sequences.size(); ++s) {
      const std::set<int64_t> stored(chosen[s].begin(), chosen[s].end());
      for (int64_t t : chosen[s]) {
        if (stored.count(t - 1) && stored.count(t + 1)) {
          triplets.push_back(
              absl::StrCat(sequences[s].sequence_id(), " ", t, " l\n"));
        }
      }
    }
    TRANSEG_RETURN_IF_ERROR(
        SplitTriplets(triplets, options, &summary, &train_lines, &val_lines));
  }
  std::string manifest = "file,sequence,index,sha256\n";
  ProgressBar progress("export", total);
  for (size_t s = 0; s < sequences.size(); ++s) {
    const std::string& name = sequences[s].sequence_id();
    if (chosen[s].empty()) continue;
    v1::GetFramesRequest request;
    request.set_sequence_id(name);
    for (int64_t index : chosen[s]) request.add_indices(index);
    absl::Status frame_error;
    const absl::Status streamed = client.GetFrames(request, [&](v1::Frame&
                                                                    frame) {
      const std::string frame_name = absl::StrCat(name, "/", frame.index());
      if (Sha256Hex(frame.image()) != frame.sha256()) {
        frame_error = absl::DataLossError(absl::StrCat(
            "frame ", frame_name, ": received bytes do not match its SHA-256"));
        return false;
      }
      const std::string extension = ExtensionOf(frame.image());
      if (options.layout == TrainerLayout::kMonodepth) {
        if (summary.image_extension.empty()) {
          summary.image_extension = extension;
        } else if (summary.image_extension != extension) {
          frame_error = absl::FailedPreconditionError(absl::StrCat(
              "frame ", frame_name, " is ", extension,
              " but earlier frames are ", summary.image_extension,
              "; monodepth2 reads one extension: export the sequences apart"));
          return false;
        }
      }
      const std::filesystem::path relative =
          FramePath(options.layout, name, frame.index(), extension);
      frame_error = WriteFile(dir / relative, frame.image());
      if (!frame_error.ok()) return false;
      absl::StrAppend(&manifest, relative.generic_string(), ",", name, ",",
                      frame.index(), ",", frame.sha256(), "\n");
      ++summary.frames_written;
      summary.bytes_written += static_cast<int64_t>(frame.image().size());
      if (options.show_progress) {
        progress.Advance(1, static_cast<int64_t>(frame.image().size()));
      }
      return true;
    });
    // A refused frame stops the stream (CANCELLED); its reason comes first.
    TRANSEG_RETURN_IF_ERROR(frame_error);
    TRANSEG_RETURN_IF_ERROR(streamed);

    if (options.layout == TrainerLayout::kMonodepth) {
      if (sequences[s].has_intrinsics()) {
        TRANSEG_RETURN_IF_ERROR(WriteFile(dir / name / "intrinsics.json",
                                          IntrinsicsJson(sequences[s])));
        ++summary.sequences_with_intrinsics;
        std::string warning = OffCentreWarning(sequences[s]);
        if (!warning.empty()) summary.warnings.push_back(std::move(warning));
      }
    }
  }
  if (options.show_progress) progress.Finish();

  if (options.layout == TrainerLayout::kMonodepth) {
    const std::filesystem::path splits = dir / "splits" / kMonodepthSplit;
    TRANSEG_RETURN_IF_ERROR(WriteFile(splits / "train_files.txt", train_lines));
    TRANSEG_RETURN_IF_ERROR(WriteFile(splits / "val_files.txt", val_lines));
  } else {
    summary.dino_iterations_per_epoch =
        DinoIterationsPerEpoch(summary.frames_written, options.dino_gpus,
                               options.dino_batch_size_per_gpu);
    if (summary.dino_iterations_per_epoch == 0) {
      const int64_t needed =
          int64_t{options.dino_gpus} * (options.dino_batch_size_per_gpu - 1) +
          1;
      summary.warnings.push_back(absl::StrCat(
          summary.frames_written,
          " frames give main_dino.py 0 iterations per "
          "epoch at --batch_size_per_gpu ",
          options.dino_batch_size_per_gpu, " on ", options.dino_gpus,
          " GPUs (drop_last; its logger then "
          "divides by zero): it needs at least ",
          needed,
          " frames; export "
          "more (a smaller --stride) or train with fewer GPUs or a smaller "
          "--batch_size_per_gpu (docs/training.md)"));
    }
  }
  TRANSEG_RETURN_IF_ERROR(WriteFile(dir / "manifest.csv", manifest));
  return summary;
}

}  // namespace transeg::client
