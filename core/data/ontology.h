// File: core/data/ontology.h
//
// Class ontologies as data: which ids a label map may hold, their names and
// display colours, and which ids are void/ignored by scoring. Built-ins cover
// RELLIS-3D (raw ids and the official 19 train ids), RUGD and DAVIS; users
// supply their own as JSON:
//
//   {"name": "farm",
//    "classes": [{"id": 0, "name": "void", "color": [0, 0, 0]},
//                {"id": 1, "name": "crop", "color": [0, 200, 0]}],
//    "ignore": [0]}
//
// Colours are RGB. Ids are 0..255 (labels are 8-bit PNGs). An Ontology is
// immutable after creation and safe to share between threads.
#ifndef TRANSEG_CORE_DATA_ONTOLOGY_H_
#define TRANSEG_CORE_DATA_ONTOLOGY_H_

#include <array>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/label_png.h"
#include "opencv2/core.hpp"

namespace transeg::data {

// One class of an ontology.
struct ClassInfo {
  // Id stored in label maps, 0..255.
  int id = 0;
  // Name as the dataset spells it ("grass", "container/generic-object").
  std::string name;
  // Display / colour-coded-label colour, RGB.
  Rgb colour = {0, 0, 0};
};

class Ontology {
 public:
  // Validates and builds an ontology.
  // Errors: INVALID_ARGUMENT when there are no classes, an id is outside
  // 0..255 or repeated, a name is empty or repeated, two classes share a
  // colour, or an ignore id names no class.
  static absl::StatusOr<Ontology> Create(std::string name,
                                         std::vector<ClassInfo> classes,
                                         std::vector<int> ignore_ids);

  // Parses the JSON form shown in the file comment ("ignore" is optional).
  // Errors: INVALID_ARGUMENT on malformed JSON or fields, as Create.
  static absl::StatusOr<Ontology> FromJson(const std::string& json);
  // Reads a JSON ontology file. Errors: NOT_FOUND, INVALID_ARGUMENT.
  static absl::StatusOr<Ontology> FromJsonFile(
      const std::filesystem::path& path);
  // The built-in ontology called "rellis", "rellis-train", "rugd" or
  // "davis"; nullptr for any other name. (Servers accept only these names
  // from clients, never a path.)
  static const Ontology* FindBuiltin(const std::string& name);
  // "rellis", "rellis-train", "rugd", "davis", or else a JSON file path.
  // Errors: as FromJsonFile.
  static absl::StatusOr<Ontology> FromNameOrFile(const std::string& spec);

  // RELLIS-3D raw ontology (the ids in pylon_camera_node_label_id), 20
  // classes including void; void (0) is ignored.
  static const Ontology& Rellis3d();
  // RELLIS-3D's 19 training ids of the official loaders; 0 (void and dirt
  // merged) is ignored, as in the published benchmark.
  static const Ontology& Rellis3dTrain();
  // RUGD's 24 classes plus void (0, ignored), colours of
  // RUGD_annotation-colormap.txt.
  static const Ontology& Rugd();
  // DAVIS: 0 background, 1..254 objects, DAVIS palette colours; 255 is void
  // (ignored), as the DAVIS-2017 evaluation reads it.
  static const Ontology& Davis();

  // Serialises to the JSON form FromJson reads.
  std::string ToJson() const;

  const std::string& name() const { return name_; }
  // Classes in ascending id order.
  const std::vector<ClassInfo>& classes() const { return classes_; }
  // The class with `id`, or nullptr.
  const ClassInfo* Find(int id) const;
  // The class with `colour`, or nullptr.
  const ClassInfo* FindColour(const Rgb& colour) const;
  // True for void / ignore ids (excluded from every score).
  bool IsIgnored(int id) const;
  // The largest class id.
  int max_id() const { return classes_.back().id; }
  // 256 colours indexed by id (black where no class), for palette PNGs.
  std::vector<Rgb> Palette() const;

  // Converts an RGB colour-coded label image (CV_8UC3, R,G,B order) to ids
  // (CV_8UC1). Errors: INVALID_ARGUMENT on a wrong type or when a pixel's
  // colour is no class's; the message gives the colour, the first pixel
  // (x,y) holding it and the ontology.
  absl::StatusOr<cv::Mat> ColoursToIds(const cv::Mat& rgb) const;
  // Converts ids (CV_8UC1) to an RGB image (CV_8UC3, R,G,B order).
  // Errors: INVALID_ARGUMENT on a wrong type or an id that is no class.
  absl::StatusOr<cv::Mat> IdsToColours(const cv::Mat& ids) const;

 private:
  Ontology() = default;

  std::string name_;
  std::vector<ClassInfo> classes_;
  // Per id: index into classes_, or -1.
  std::array<int, 256> index_of_id_{};
  std::array<bool, 256> ignored_{};
};

// A lookup table from one id space to another, -1 where an id is unmapped.
using IdMapping = std::array<int, 256>;

// The official RELLIS-3D raw -> train id mapping (benchmarks' label_mapping:
// 0,1 -> 0; 3 -> 1 ... 34 -> 18; also 29,30 -> 1 and 32 -> 4).
const IdMapping& Rellis3dRawToTrain();

// Applies `mapping` to every pixel of `ids` (CV_8UC1).
// Errors: INVALID_ARGUMENT on a wrong type or an unmapped id (named).
absl::StatusOr<cv::Mat> MapIds(const cv::Mat& ids, const IdMapping& mapping);

// How ReadLabelMap interprets label files.
struct LabelReadOptions {
  // Read a grey PNG holding only {0,255} (DAVIS-2016 style) as one object:
  // 255 -> 1. Default on, as the CLI contract says.
  bool binary_255_is_object = true;
};

// Reads a label file as ids in `ontology`: grey PNGs give their stored ids;
// RGB PNGs are converted with ColoursToIds. A palette PNG gives its indices,
// unless the palette disagrees with the ontology's colours for the indices
// used while every colour used is some class's colour: then the file is a
// colour-coded label that happens to be palette-encoded, and its colours
// decide. Errors: NOT_FOUND, INVALID_ARGUMENT (undecodable, an unknown
// colour, an id that is no class); messages name the file.
absl::StatusOr<cv::Mat> ReadLabelMap(const std::filesystem::path& path,
                                     const Ontology& ontology,
                                     const LabelReadOptions& options = {});

// ReadLabelMap on encoded PNG bytes already in memory (masks and labels
// received over the wire); the same rules, errors without a file name.
absl::StatusOr<cv::Mat> DecodeLabelMap(std::string_view bytes,
                                       const Ontology& ontology,
                                       const LabelReadOptions& options = {});

}  // namespace transeg::data

#endif  // TRANSEG_CORE_DATA_ONTOLOGY_H_
