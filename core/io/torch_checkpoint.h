// File: core/io/torch_checkpoint.h
//
// Reads the tensors of a PyTorch checkpoint written by torch.save (>= 1.6,
// the zip format): `<archive>/data.pkl` is a pickle whose tensors are
// torch._utils._rebuild_tensor_v2 calls on persistent storage ids, and
// `<archive>/data/<key>` holds each storage's raw little-endian bytes. Both a
// bare state_dict and a full training checkpoint (DINO's {teacher, student,
// optimizer, args: argparse.Namespace, epoch, ...}) are accepted: only the
// tensors of one dict are extracted; every other object is decoded as an
// opaque value and left alone. Layout: docs/model-formats.md.
#ifndef TRANSEG_CORE_IO_TORCH_CHECKPOINT_H_
#define TRANSEG_CORE_IO_TORCH_CHECKPOINT_H_

#include <filesystem>
#include <string>

#include "absl/status/statusor.h"
#include "core/io/tensor.h"

namespace transeg::io {

struct TorchReadOptions {
  // Top-level key whose dict holds the tensors (e.g. "teacher", "student").
  // Empty: the top-level dict itself when any of its values is a tensor,
  // else the first of "teacher", "student", "state_dict", "model" present.
  std::string key;
  // Check every storage against its CRC-32 from the zip directory (one
  // extra pass over the bytes with zlib's crc32); false skips it. data.pkl is
  // always checked.
  bool verify_crc = true;
};

// Returns the tensors of the selected dict, keyed exactly by its names (no
// prefix is stripped), converted to float32 in C order (strided views are
// gathered). Storage dtypes: float32/16/64, bfloat16, int64/32/16/8, uint8,
// bool. Non-tensor values of the dict are skipped.
// Errors (messages name the file and, where one is concerned, the tensor):
// NOT_FOUND for a missing file, a missing `key` or a missing data/<key>
// storage entry; INVALID_ARGUMENT for a file that is not a torch zip archive,
// no dict of tensors, an unsupported storage type or malformed tensor
// arguments; UNIMPLEMENTED for compressed entries, the legacy (pre-1.6)
// format and big-endian archives; DATA_LOSS for truncation, CRC mismatch, a
// malformed pickle and a size/stride/offset that reaches past its storage.
absl::StatusOr<TensorMap> ReadTorchCheckpoint(
    const std::filesystem::path& path, const TorchReadOptions& options = {});

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_TORCH_CHECKPOINT_H_
