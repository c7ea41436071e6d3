// File: client/training_export.h
//
// Hands the stored frames to the existing self-supervised trainers in the
// layouts they read (docs/training.md has the trainer commands):
//   kDino       DINO's main_dino.py reads a torchvision ImageFolder:
//               DIR/<class>/<image>. All frames go to one pseudo-class
//               folder, DIR/transeg/<sequence>_<index, 6 digits>.<ext>.
//   kMonodepth  monodepth2's KITTI raw loader: DIR/<sequence>/image_02/data/
//               <index, 10 digits>.<ext>, and DIR/splits/transeg/
//               {train,val}_files.txt with one line "<sequence> <index> l"
//               per frame t whose neighbours t-1 and t+1 are stored (the
//               [0, -1, 1] frame triplets its pose network trains on).
//               A sequence uploaded with camera intrinsics also gets
//               DIR/<sequence>/intrinsics.json: {"fx", "fy", "cx", "cy"}
//               in pixels, "width", "height" of the frames, and
//               "K_normalized", the 4x4 matrix monodepth2's KITTIDataset
//               holds in self.K: [[fx/w, 0, cx/w, 0], [0, fy/h, cy/h, 0],
//               [0, 0, 1, 0], [0, 0, 0, 1]].
// Both write DIR/manifest.csv: "file,sequence,index,sha256" per exported
// frame, so a trained model's outputs can be traced back to stored frames.
// Frames are written byte for byte as stored (JPEG or PNG); their SHA-256
// is checked against the server's.
#ifndef TRANSEG_CLIENT_TRAINING_EXPORT_H_
#define TRANSEG_CLIENT_TRAINING_EXPORT_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/client.h"

namespace transeg::client {

enum class TrainerLayout { kDino, kMonodepth };

struct TrainingExportOptions {
  TrainerLayout layout = TrainerLayout::kDino;
  // Sequences to export; empty: every stored sequence.
  std::vector<std::string> sequences;
  // kDino: export every stride-th stored frame of each sequence (>= 1).
  // Neighbouring video frames are near duplicates for self-distillation.
  int stride = 1;
  // kMonodepth: every val_every-th triplet goes to val_files.txt, the
  // others to train_files.txt (>= 2).
  int val_every = 10;
  // Draw a progress bar on stderr.
  bool show_progress = false;
};

struct TrainingExportSummary {
  int64_t sequences = 0;
  int64_t frames_written = 0;
  int64_t bytes_written = 0;
  // kMonodepth only.
  int64_t train_triplets = 0;
  int64_t val_triplets = 0;
  // kMonodepth only: sequences exported with an intrinsics.json.
  int64_t sequences_with_intrinsics = 0;
  // kMonodepth only: the frames' extension, ".jpg" or ".png" (monodepth2
  // needs --png for the latter).
  std::string image_extension;
};

// Exports into `dir` (created; existing files of the same names are
// overwritten).
// Errors: INVALID_ARGUMENT for a stride < 1 or val_every < 2; NOT_FOUND for
// an unknown sequence; FAILED_PRECONDITION when a monodepth export would mix
// JPEG and PNG frames (monodepth2 reads one extension) or has no triplet;
// DATA_LOSS when a frame's bytes do not match its SHA-256; INTERNAL when a
// file cannot be written; the server's errors otherwise.
absl::StatusOr<TrainingExportSummary> ExportForTraining(
    Client& client, const TrainingExportOptions& options,
    const std::filesystem::path& dir);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_TRAINING_EXPORT_H_
