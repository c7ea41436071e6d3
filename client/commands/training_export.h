// File: client/commands/training_export.h
//
// Hands the stored frames to the existing self-supervised trainers in the
// layouts they read (docs/training.md has the trainer commands):
//   kDino       DINO's main_dino.py reads a torchvision ImageFolder:
//               DIR/<class>/<image>. All frames go to one pseudo-class
//               folder, DIR/transeg/<sequence>_<index, 6 digits>.<ext>.
//   kMonodepth  monodepth2's KITTI raw loader: DIR/<sequence>/image_02/data/
//               <index, 10 digits>.<ext>, and DIR/splits/<kMonodepthSplit>/
//               {train,val}_files.txt with one line "<sequence> <index> l"
//               per frame t whose neighbours t-1 and t+1 are stored (the
//               [0, -1, 1] frame triplets its pose network trains on). The
//               split is named after one monodepth2's --split accepts.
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
#ifndef TRANSEG_CLIENT_COMMANDS_TRAINING_EXPORT_H_
#define TRANSEG_CLIENT_COMMANDS_TRAINING_EXPORT_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/rpc/client.h"

namespace transeg::client {

enum class TrainerLayout { kDino, kMonodepth };

// The split folder of the monodepth layout. monodepth2's options.py limits
// --split to eigen_zhou, eigen_full, odom and benchmark and reads
// <monodepth2>/splits/<split>/{train,val}_files.txt, so the files take the
// name of its default split, copied over that one (docs/training.md).
inline constexpr char kMonodepthSplit[] = "eigen_zhou";

// The defaults of the documented trainer commands (docs/training.md):
// main_dino.py's --batch_size_per_gpu and the torchrun --nproc_per_node,
// and monodepth2's --batch_size.
inline constexpr int kDinoBatchSizePerGpu = 64;
inline constexpr int kDinoGpus = 8;
inline constexpr int kMonodepthBatchSize = 12;

// monodepth2's horizontal flip mirrors the image but not K, which is right
// only for a centred principal point (its kitti_dataset.py says so): the
// flipped frames' principal point is w - cx. A sequence whose |cx/w - 0.5|
// exceeds this gets a warning.
inline constexpr double kMaxPrincipalPointOffset = 0.02;

// Iterations one epoch of main_dino.py makes over `frames` images:
// DistributedSampler gives each of `gpus` processes ceil(frames / gpus)
// (padding by repetition) and the DataLoader drops the incomplete batch
// (drop_last), so ceil(frames / gpus) / batch_size_per_gpu, rounded down.
// REQUIRES: gpus >= 1, batch_size_per_gpu >= 1.
int64_t DinoIterationsPerEpoch(int64_t frames, int gpus,
                               int batch_size_per_gpu);

struct TrainingExportOptions {
  TrainerLayout layout = TrainerLayout::kDino;
  // Sequences to export; empty: every stored sequence.
  std::vector<std::string> sequences;
  // kDino: export every stride-th stored frame of each sequence (>= 1).
  // Neighbouring video frames are near duplicates for self-distillation.
  int stride = 1;
  // kMonodepth: one triplet in val_every goes to val_files.txt, the others
  // to train_files.txt (>= 2), but never fewer than batch_size: the val
  // split then takes batch_size triplets, spread evenly.
  int val_every = 10;
  // kMonodepth: the --batch_size monodepth2 will train with (>= 1). Its
  // train and val DataLoaders drop incomplete batches, so each split needs
  // at least this many triplets.
  int batch_size = kMonodepthBatchSize;
  // kDino: main_dino.py's --batch_size_per_gpu and the GPU count it will
  // run on (>= 1 each), for the iterations-per-epoch check.
  int dino_batch_size_per_gpu = kDinoBatchSizePerGpu;
  int dino_gpus = kDinoGpus;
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
  // kDino only: DinoIterationsPerEpoch of the frames written.
  int64_t dino_iterations_per_epoch = 0;
  // What the trainer will trip over although the export is valid, one
  // sentence each: a DINO export under one batch per GPU, a sequence whose
  // principal point is far from the centre.
  std::vector<std::string> warnings;
};

// Exports into `dir` (created; existing files of the same names are
// overwritten).
// Errors: INVALID_ARGUMENT for a stride < 1, val_every < 2 or a batch size
// or GPU count < 1; NOT_FOUND for an unknown sequence; FAILED_PRECONDITION
// when a monodepth export would mix JPEG and PNG frames (monodepth2 reads
// one extension) or has fewer than 2 x batch_size triplets (one train and
// one val batch; the message says how many frames that takes);
// DATA_LOSS when a frame's bytes do not match its SHA-256; INTERNAL when a
// file cannot be written; the server's errors otherwise.
absl::StatusOr<TrainingExportSummary> ExportForTraining(
    Client& client, const TrainingExportOptions& options,
    const std::filesystem::path& dir);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_TRAINING_EXPORT_H_
