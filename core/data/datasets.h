// File: core/data/datasets.h
//
// Readers for the datasets' own folder layouts. They list samples (image and
// label paths) without decoding pixels; labels are read with ReadLabelMap
// and the dataset's ontology (Ontology::Rellis3d, Ontology::Rugd or
// ReadRugdColormap, Ontology::Davis).
//
//   RELLIS-3D: <root>/<seq>/pylon_camera_node/<stem>.jpg and
//              <root>/<seq>/pylon_camera_node_label_id/<stem>.png; split files
//              (train.lst ...) of "<image> <label>" relative paths.
//   RUGD:      <root>/RUGD_frames-with-annotations/<seq>/<seq>_NNNNN.png and
//              <root>/RUGD_annotations/<seq>/<seq>_NNNNN.png (colour labels),
//              <root>/RUGD_annotation-colormap.txt ("id name R G B").
//   DAVIS:     <root>/JPEGImages/<res>/<seq>/NNNNN.jpg,
//              <root>/Annotations/<res>/<seq>/NNNNN.png,
//              <root>/ImageSets/<year>/<set>.txt (one sequence a line).
//   A plain folder of frames (*.jpg, *.jpeg, *.png sorted by name), with an
//   optional folder of labels named like the frames (stem + .png).
//
// All functions are thread-safe (they only read the file system).
#ifndef TRANSEG_CORE_DATA_DATASETS_H_
#define TRANSEG_CORE_DATA_DATASETS_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/ontology.h"

namespace transeg::data {

// One frame of a dataset.
struct Sample {
  // Sequence name ("00000", "creek", "blackswan"; the folder name for a
  // plain folder).
  std::string sequence;
  // File stem shared by image and label ("frame000104-1581624663_149").
  std::string stem;
  std::filesystem::path image;
  // Empty when the frame has no label.
  std::filesystem::path label;
};

// Every labelled frame of the given RELLIS-3D sequences (all sequence
// folders under `root` when `sequences` is empty), in sequence then name
// order. Frames without a label file are skipped (every 2nd camera frame
// is labelled).
// Errors: NOT_FOUND (root or a named sequence missing), INVALID_ARGUMENT
// (no labelled frame found).
absl::StatusOr<std::vector<Sample>> ListRellis3d(
    const std::filesystem::path& root,
    const std::vector<std::string>& sequences = {});

// Reads a RELLIS-3D split file (train.lst, val.lst, test.lst): each line
// "<seq>/pylon_camera_node/<stem>.jpg
// <seq>/pylon_camera_node_label_id/<stem>.png", relative to `root`. Files are
// not required to exist (the split may name frames not downloaded); check with
// std::filesystem::exists. Errors: NOT_FOUND (no split file), INVALID_ARGUMENT
// (a malformed line, with its number).
absl::StatusOr<std::vector<Sample>> ReadRellis3dSplit(
    const std::filesystem::path& root, const std::filesystem::path& split_file);

// Every annotated RUGD frame of the given sequences (all when empty).
// Errors: NOT_FOUND (layout folders or a sequence missing), INVALID_ARGUMENT
// (an annotation without its frame, or nothing found).
absl::StatusOr<std::vector<Sample>> ListRugd(
    const std::filesystem::path& root,
    const std::vector<std::string>& sequences = {});

// Parses RUGD_annotation-colormap.txt ("id name R G B" lines) into an
// ontology named "rugd" with void (id 0) ignored.
// Errors: NOT_FOUND, INVALID_ARGUMENT (malformed line, as Ontology::Create).
absl::StatusOr<Ontology> ReadRugdColormap(const std::filesystem::path& path);

// DAVIS frames of `sequences` at `resolution` ("480p"); every frame, with
// its annotation where one exists.
// Errors: NOT_FOUND (a sequence's frames missing), INVALID_ARGUMENT (empty).
absl::StatusOr<std::vector<Sample>> ListDavis(
    const std::filesystem::path& root,
    const std::vector<std::string>& sequences,
    const std::string& resolution = "480p");

// The sequence names of a DAVIS ImageSets file, e.g. ImageSets/2017/val.txt.
// Errors: NOT_FOUND, INVALID_ARGUMENT (empty file).
absl::StatusOr<std::vector<std::string>> ReadDavisImageSet(
    const std::filesystem::path& path);

// The sequence folders under <root>/JPEGImages/<resolution>, sorted.
// Errors: NOT_FOUND.
absl::StatusOr<std::vector<std::string>> ListDavisSequences(
    const std::filesystem::path& root, const std::string& resolution = "480p");

// Frames (*.jpg, *.jpeg, *.png) of `frames_dir` sorted by name; with a
// `labels_dir`, each frame's label is <labels_dir>/<stem>.png where present.
// Errors: NOT_FOUND (a folder missing), INVALID_ARGUMENT (no frames).
absl::StatusOr<std::vector<Sample>> ListFrameFolder(
    const std::filesystem::path& frames_dir,
    const std::filesystem::path& labels_dir = {});

}  // namespace transeg::data

#endif  // TRANSEG_CORE_DATA_DATASETS_H_
