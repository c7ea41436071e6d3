#include "core/data/ontology.h"

#include <algorithm>
#include <cstdlib>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgproc.hpp"

namespace transeg::data {
namespace {

std::uint32_t PackRgb(const Rgb& c) {
  return (std::uint32_t{c[0]} << 16) | (std::uint32_t{c[1]} << 8) | c[2];
}

std::string RgbString(const Rgb& c) {
  return absl::StrFormat("(%d,%d,%d)", c[0], c[1], c[2]);
}

// Built-ins are constant tables; a failure to build one is a programming
// error caught by the unit tests, so it aborts.
Ontology MustCreate(std::string name, std::vector<ClassInfo> classes,
                    std::vector<int> ignore) {
  absl::StatusOr<Ontology> ontology =
      Ontology::Create(std::move(name), std::move(classes), std::move(ignore));
  if (!ontology.ok()) std::abort();
  return *std::move(ontology);
}

// The RELLIS-3D colours (RGB; the upstream yaml says bgr but they are RGB,
// see docs/research/datasets.md section 1).
const std::vector<ClassInfo>& RellisRawClasses() {
  static const std::vector<ClassInfo>* const classes =
      new std::vector<ClassInfo>{
          {0, "void", {0, 0, 0}},          {1, "dirt", {108, 64, 20}},
          {3, "grass", {0, 102, 0}},       {4, "tree", {0, 255, 0}},
          {5, "pole", {0, 153, 153}},      {6, "water", {0, 128, 255}},
          {7, "sky", {0, 0, 255}},         {8, "vehicle", {255, 255, 0}},
          {9, "object", {255, 0, 127}},    {10, "asphalt", {64, 64, 64}},
          {12, "building", {255, 0, 0}},   {15, "log", {102, 0, 0}},
          {17, "person", {204, 153, 255}}, {18, "fence", {102, 0, 204}},
          {19, "bush", {255, 153, 204}},   {23, "concrete", {170, 170, 170}},
          {27, "barrier", {41, 121, 255}}, {31, "puddle", {134, 255, 239}},
          {33, "mud", {99, 66, 34}},       {34, "rubble", {110, 22, 138}},
      };
  return *classes;
}

}  // namespace

absl::StatusOr<Ontology> Ontology::Create(std::string name,
                                          std::vector<ClassInfo> classes,
                                          std::vector<int> ignore_ids) {
  if (classes.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("ontology '", name, "' has no classes"));
  }
  std::sort(classes.begin(), classes.end(),
            [](const ClassInfo& a, const ClassInfo& b) { return a.id < b.id; });
  Ontology ontology;
  ontology.index_of_id_.fill(-1);
  ontology.ignored_.fill(false);
  std::set<std::string> names;
  std::set<std::uint32_t> colours;
  for (size_t i = 0; i < classes.size(); ++i) {
    const ClassInfo& c = classes[i];
    if (c.id < 0 || c.id > 255) {
      return absl::InvalidArgumentError(absl::StrCat(
          "ontology '", name, "': class id ", c.id, " outside 0..255"));
    }
    if (ontology.index_of_id_[c.id] != -1) {
      return absl::InvalidArgumentError(
          absl::StrCat("ontology '", name, "': class id ", c.id, " repeated"));
    }
    if (c.name.empty() || !names.insert(c.name).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("ontology '", name, "': class ", c.id,
                       " has an empty or repeated name '", c.name, "'"));
    }
    if (!colours.insert(PackRgb(c.colour)).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("ontology '", name, "': colour ", RgbString(c.colour),
                       " of class ", c.id, " is used twice"));
    }
    ontology.index_of_id_[c.id] = static_cast<int>(i);
  }
  for (int id : ignore_ids) {
    if (id < 0 || id > 255 || ontology.index_of_id_[id] == -1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "ontology '", name, "': ignore id ", id, " names no class"));
    }
    ontology.ignored_[id] = true;
  }
  ontology.name_ = std::move(name);
  ontology.classes_ = std::move(classes);
  return ontology;
}

absl::StatusOr<Ontology> Ontology::FromJson(const std::string& json) {
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(json);
  } catch (const nlohmann::json::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("ontology JSON does not parse: ", e.what()));
  }
  if (!doc.is_object() || !doc.contains("classes") ||
      !doc["classes"].is_array()) {
    return absl::InvalidArgumentError(
        "ontology JSON must be an object with a \"classes\" array");
  }
  const std::string name = doc.contains("name") && doc["name"].is_string()
                               ? doc["name"].get<std::string>()
                               : "user";
  std::vector<ClassInfo> classes;
  for (const nlohmann::json& entry : doc["classes"]) {
    const bool ok = entry.is_object() && entry.contains("id") &&
                    entry["id"].is_number_integer() && entry.contains("name") &&
                    entry["name"].is_string() && entry.contains("color") &&
                    entry["color"].is_array() && entry["color"].size() == 3;
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat("ontology '", name,
                       "': each class needs integer \"id\", string "
                       "\"name\" and \"color\" [r,g,b]; got ",
                       entry.dump()));
    }
    ClassInfo c;
    c.id = entry["id"].get<int>();
    c.name = entry["name"].get<std::string>();
    for (int k = 0; k < 3; ++k) {
      const nlohmann::json& v = entry["color"][k];
      if (!v.is_number_integer() || v.get<int>() < 0 || v.get<int>() > 255) {
        return absl::InvalidArgumentError(
            absl::StrCat("ontology '", name, "': class ", c.id,
                         " colour components must be integers 0..255"));
      }
      c.colour[k] = static_cast<std::uint8_t>(v.get<int>());
    }
    classes.push_back(std::move(c));
  }
  std::vector<int> ignore;
  if (doc.contains("ignore")) {
    if (!doc["ignore"].is_array()) {
      return absl::InvalidArgumentError(
          absl::StrCat("ontology '", name, "': \"ignore\" must be an array"));
    }
    for (const nlohmann::json& id : doc["ignore"]) {
      if (!id.is_number_integer()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "ontology '", name, "': \"ignore\" must hold integer ids"));
      }
      ignore.push_back(id.get<int>());
    }
  }
  return Create(name, std::move(classes), std::move(ignore));
}

absl::StatusOr<Ontology> Ontology::FromJsonFile(
    const std::filesystem::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes, io::ReadFileBytes(path));
  absl::StatusOr<Ontology> ontology = FromJson(bytes);
  if (!ontology.ok()) {
    return absl::Status(ontology.status().code(),
                        absl::StrCat(path.string(), ": ",
                                     std::string(ontology.status().message())));
  }
  return ontology;
}

const Ontology* Ontology::FindBuiltin(const std::string& name) {
  if (name == "rellis") return &Rellis3d();
  if (name == "rellis-train") return &Rellis3dTrain();
  if (name == "rugd") return &Rugd();
  if (name == "davis") return &Davis();
  return nullptr;
}

absl::StatusOr<Ontology> Ontology::FromNameOrFile(const std::string& spec) {
  if (const Ontology* builtin = FindBuiltin(spec)) return *builtin;
  return FromJsonFile(spec);
}

const Ontology& Ontology::Rellis3d() {
  static const Ontology* const ontology =
      new Ontology(MustCreate("rellis", RellisRawClasses(), {0}));
  return *ontology;
}

const Ontology& Ontology::Rellis3dTrain() {
  static const Ontology* const ontology = [] {
    // Train id k takes the name and colour of the raw class mapped to it
    // (train 0 shows as void); raw ids 29, 30 and 32 have no class of their
    // own and are folded into grass and water.
    std::vector<ClassInfo> classes;
    const IdMapping& mapping = Rellis3dRawToTrain();
    for (const ClassInfo& raw : RellisRawClasses()) {
      const int train = mapping[raw.id];
      if (raw.id == 1) continue;  // dirt merges into train id 0 (void)
      classes.push_back({train, raw.name, raw.colour});
    }
    return new Ontology(MustCreate("rellis-train", std::move(classes), {0}));
  }();
  return *ontology;
}

const Ontology& Ontology::Rugd() {
  static const Ontology* const ontology = new Ontology(
      MustCreate("rugd",
                 {
                     {0, "void", {0, 0, 0}},
                     {1, "dirt", {108, 64, 20}},
                     {2, "sand", {255, 229, 204}},
                     {3, "grass", {0, 102, 0}},
                     {4, "tree", {0, 255, 0}},
                     {5, "pole", {0, 153, 153}},
                     {6, "water", {0, 128, 255}},
                     {7, "sky", {0, 0, 255}},
                     {8, "vehicle", {255, 255, 0}},
                     {9, "container/generic-object", {255, 0, 127}},
                     {10, "asphalt", {64, 64, 64}},
                     {11, "gravel", {255, 128, 0}},
                     {12, "building", {255, 0, 0}},
                     {13, "mulch", {153, 76, 0}},
                     {14, "rock-bed", {102, 102, 0}},
                     {15, "log", {102, 0, 0}},
                     {16, "bicycle", {0, 255, 128}},
                     {17, "person", {204, 153, 255}},
                     {18, "fence", {102, 0, 204}},
                     {19, "bush", {255, 153, 204}},
                     {20, "sign", {0, 102, 102}},
                     {21, "rock", {153, 204, 255}},
                     {22, "bridge", {102, 255, 255}},
                     {23, "concrete", {101, 101, 11}},
                     {24, "picnic-table", {114, 85, 47}},
                 },
                 {0}));
  return *ontology;
}

const Ontology& Ontology::Davis() {
  static const Ontology* const ontology = [] {
    std::vector<ClassInfo> classes;
    const std::vector<Rgb>& palette = DavisPalette();
    classes.push_back({0, "background", palette[0]});
    for (int id = 1; id < 255; ++id) {
      classes.push_back({id, absl::StrCat("object_", id), palette[id]});
    }
    classes.push_back({255, "void", palette[255]});
    return new Ontology(MustCreate("davis", std::move(classes), {255}));
  }();
  return *ontology;
}

std::string Ontology::ToJson() const {
  nlohmann::json doc;
  doc["name"] = name_;
  doc["classes"] = nlohmann::json::array();
  for (const ClassInfo& c : classes_) {
    doc["classes"].push_back(
        {{"id", c.id},
         {"name", c.name},
         {"color", {c.colour[0], c.colour[1], c.colour[2]}}});
  }
  doc["ignore"] = nlohmann::json::array();
  for (int id = 0; id < 256; ++id) {
    if (ignored_[id]) doc["ignore"].push_back(id);
  }
  return doc.dump(2);
}

const ClassInfo* Ontology::Find(int id) const {
  if (id < 0 || id > 255 || index_of_id_[id] < 0) return nullptr;
  return &classes_[index_of_id_[id]];
}

const ClassInfo* Ontology::FindColour(const Rgb& colour) const {
  for (const ClassInfo& c : classes_) {
    if (c.colour == colour) return &c;
  }
  return nullptr;
}

bool Ontology::IsIgnored(int id) const {
  return id >= 0 && id <= 255 && ignored_[id];
}

std::vector<Rgb> Ontology::Palette() const {
  std::vector<Rgb> palette(256, Rgb{0, 0, 0});
  for (const ClassInfo& c : classes_) palette[c.id] = c.colour;
  return palette;
}

absl::StatusOr<cv::Mat> Ontology::ColoursToIds(const cv::Mat& rgb) const {
  if (rgb.empty() || rgb.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        "colour label image must be non-empty CV_8UC3 (RGB)");
  }
  // Labels hold few distinct colours, so a small cache in front of the
  // sorted lookup keeps this one comparison per pixel in the common case.
  std::vector<std::pair<std::uint32_t, int>> lookup;
  for (const ClassInfo& c : classes_)
    lookup.emplace_back(PackRgb(c.colour), c.id);
  std::sort(lookup.begin(), lookup.end());
  cv::Mat ids(rgb.size(), CV_8UC1);
  std::uint32_t last_colour = PackRgb(classes_.front().colour);
  int last_id = classes_.front().id;
  for (int y = 0; y < rgb.rows; ++y) {
    const cv::Vec3b* in = rgb.ptr<cv::Vec3b>(y);
    std::uint8_t* out = ids.ptr<std::uint8_t>(y);
    for (int x = 0; x < rgb.cols; ++x) {
      const Rgb colour = {in[x][0], in[x][1], in[x][2]};
      const std::uint32_t packed = PackRgb(colour);
      if (packed != last_colour) {
        auto it = std::lower_bound(lookup.begin(), lookup.end(),
                                   std::make_pair(packed, -1));
        if (it == lookup.end() || it->first != packed) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "colour %s at pixel (%d,%d) is no class of ontology '%s'",
              RgbString(colour), x, y, name_));
        }
        last_colour = packed;
        last_id = it->second;
      }
      out[x] = static_cast<std::uint8_t>(last_id);
    }
  }
  return ids;
}

absl::StatusOr<cv::Mat> Ontology::IdsToColours(const cv::Mat& ids) const {
  if (ids.empty() || ids.type() != CV_8UC1) {
    return absl::InvalidArgumentError("id map must be non-empty CV_8UC1");
  }
  cv::Mat rgb(ids.size(), CV_8UC3);
  for (int y = 0; y < ids.rows; ++y) {
    const std::uint8_t* in = ids.ptr<std::uint8_t>(y);
    cv::Vec3b* out = rgb.ptr<cv::Vec3b>(y);
    for (int x = 0; x < ids.cols; ++x) {
      const int index = index_of_id_[in[x]];
      if (index < 0) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "id %d at pixel (%d,%d) is no class of ontology '%s'", in[x], x, y,
            name_));
      }
      const Rgb& c = classes_[index].colour;
      out[x] = cv::Vec3b(c[0], c[1], c[2]);
    }
  }
  return rgb;
}

const IdMapping& Rellis3dRawToTrain() {
  static const IdMapping* const mapping = [] {
    auto* table = new IdMapping;
    table->fill(-1);
    const std::pair<int, int> pairs[] = {
        {0, 0},   {1, 0},   {3, 1},   {4, 2},   {5, 3},   {6, 4},
        {7, 5},   {8, 6},   {9, 7},   {10, 8},  {12, 9},  {15, 10},
        {17, 11}, {18, 12}, {19, 13}, {23, 14}, {27, 15}, {31, 16},
        {33, 17}, {34, 18}, {29, 1},  {30, 1},  {32, 4}};
    for (const auto& [raw, train] : pairs) (*table)[raw] = train;
    return table;
  }();
  return *mapping;
}

absl::StatusOr<cv::Mat> MapIds(const cv::Mat& ids, const IdMapping& mapping) {
  if (ids.empty() || ids.type() != CV_8UC1) {
    return absl::InvalidArgumentError("id map must be non-empty CV_8UC1");
  }
  cv::Mat out(ids.size(), CV_8UC1);
  for (int y = 0; y < ids.rows; ++y) {
    const std::uint8_t* in = ids.ptr<std::uint8_t>(y);
    std::uint8_t* o = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < ids.cols; ++x) {
      const int mapped = mapping[in[x]];
      if (mapped < 0) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "id %d at pixel (%d,%d) has no mapping", in[x], x, y));
      }
      o[x] = static_cast<std::uint8_t>(mapped);
    }
  }
  return out;
}

absl::StatusOr<cv::Mat> DecodeLabelMap(std::string_view bytes,
                                       const Ontology& ontology,
                                       const LabelReadOptions& options) {
  // IHDR is the first chunk: colour type sits at byte 25 (8 signature +
  // 4 length + 4 type + 4 width + 4 height + 1 depth).
  const bool png = io::SniffImageFormat(bytes) == io::ImageFormat::kPng;
  const bool indexed =
      png && bytes.size() > 25 && (bytes[25] == 0 || bytes[25] == 3);
  cv::Mat ids;
  if (indexed) {
    absl::StatusOr<IndexedLabels> labels = DecodeIndexedPng(bytes);
    if (!labels.ok()) return labels.status();
    ids = labels->ids;
    if (options.binary_255_is_object && labels->palette.empty()) {
      double max_value = 0;
      cv::minMaxLoc(ids, nullptr, &max_value);
      const int objects = cv::countNonZero(ids == 255);
      const int nonzero = cv::countNonZero(ids);
      if (max_value == 255 && objects == nonzero) ids.setTo(1, ids == 255);
    }
    std::array<bool, 256> seen{};
    for (int y = 0; y < ids.rows; ++y) {
      const std::uint8_t* row = ids.ptr<std::uint8_t>(y);
      for (int x = 0; x < ids.cols; ++x) seen[row[x]] = true;
    }
    const std::vector<Rgb>& palette = labels->palette;
    if (!palette.empty()) {
      bool indices_agree = true, colours_known = true;
      IdMapping by_colour;
      by_colour.fill(-1);
      for (int index = 0; index < 256; ++index) {
        if (!seen[index]) continue;
        const ClassInfo* as_id = ontology.Find(index);
        const ClassInfo* as_colour = index < static_cast<int>(palette.size())
                                         ? ontology.FindColour(palette[index])
                                         : nullptr;
        if (as_id == nullptr || as_id != as_colour) indices_agree = false;
        if (as_colour == nullptr) {
          colours_known = false;
        } else {
          by_colour[index] = as_colour->id;
        }
      }
      if (!indices_agree && colours_known) {
        absl::StatusOr<cv::Mat> mapped = MapIds(ids, by_colour);
        return MapIds(ids, by_colour);
      }
    }
    // Every stored id must be a class of the ontology.
    for (int id = 0; id < 256; ++id) {
      if (seen[id] && ontology.Find(id) == nullptr) {
        return absl::InvalidArgumentError(absl::StrCat(
            "id ", id, " is no class of ontology '", ontology.name(), "'"));
      }
    }
    return ids;
  }
  TRANSEG_ASSIGN_OR_RETURN(cv::Mat bgr, io::DecodeImage(bytes));
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return ontology.ColoursToIds(rgb);
}

absl::StatusOr<cv::Mat> ReadLabelMap(const std::filesystem::path& path,
                                     const Ontology& ontology,
                                     const LabelReadOptions& options) {
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes, io::ReadFileBytes(path));
  absl::StatusOr<cv::Mat> ids = DecodeLabelMap(bytes, ontology, options);
  if (!ids.ok()) {
    return absl::Status(
        ids.status().code(),
        absl::StrCat(path.string(), ": ", std::string(ids.status().message())));
  }
  return ids;
}

}  // namespace transeg::data
