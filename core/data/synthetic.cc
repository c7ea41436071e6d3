#include "core/data/synthetic.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/data/label_png.h"
#include "core/data/ontology.h"
#include "core/io/file.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"

namespace transeg::data {
namespace {

// RELLIS-3D raw ids used by the generator.
enum Id : std::uint8_t {
  kDirt = 1,
  kGrass = 3,
  kTree = 4,
  kPole = 5,
  kSky = 7,
  kVehicle = 8,
  kLog = 15,
  kPerson = 17,
  kFence = 18,
  kBush = 19,
  kBarrier = 27,
  kPuddle = 31,
  kMud = 33,
  kRubble = 34,
};

constexpr double kCameraHeight = 1.6;  // metres above the ground
constexpr double kTreeLine = 70.0;     // distance of the far tree line, m
constexpr double kCellLength = 6.0;    // objects are spawned per 6 m of trail
constexpr double kViewDistance = 60.0;
constexpr double kPi = std::numbers::pi;

// --- Deterministic randomness: splitmix64 hashing, no library engines
// (their distributions differ between standard libraries).
std::uint64_t Mix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

std::uint64_t Hash(std::uint64_t seed, std::int64_t a, std::int64_t b = 0,
                   std::uint64_t salt = 0) {
  return Mix(seed ^ Mix(static_cast<std::uint64_t>(a) ^
                        Mix(static_cast<std::uint64_t>(b) ^ Mix(salt))));
}

double Unit(std::uint64_t h) {
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

// Smooth value noise in [0,1] on a unit lattice.
double ValueNoise(double x, double y, std::uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<std::int64_t>(fx),
             iy = static_cast<std::int64_t>(fy);
  double tx = x - fx, ty = y - fy;
  tx = tx * tx * (3 - 2 * tx);
  ty = ty * ty * (3 - 2 * ty);
  const double a = Unit(Hash(seed, ix, iy)), b = Unit(Hash(seed, ix + 1, iy));
  const double c = Unit(Hash(seed, ix, iy + 1)),
               d = Unit(Hash(seed, ix + 1, iy + 1));
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

// Three octaves of value noise, in [0,1].
double Fbm(double x, double y, std::uint64_t seed) {
  return (4 * ValueNoise(x, y, seed) + 2 * ValueNoise(2 * x, 2 * y, seed + 1) +
          ValueNoise(4 * x, 4 * y, seed + 2)) /
         7.0;
}

// Lateral position of the trail centre at distance z along the world.
double TrailX(double z) {
  return 3.0 * std::sin(z / 23.0) + 1.2 * std::sin(z / 9.0);
}

enum class Shape {
  kTree,
  kBush,
  kRubble,
  kLog,
  kFence,
  kPole,
  kBarrier,
  kVehicle,
  kPerson
};

struct Object {
  Shape shape;
  std::uint8_t id;
  double x, z;           // ground contact point in the world, m
  double width, height;  // m
  cv::Vec3d colour;      // BGR, 0..255 before texture and lighting
  std::uint64_t seed;
};

struct ObjectKind {
  Shape shape;
  std::uint8_t id;
  double weight;  // spawn weight; small for the rare classes
  double min_w, max_w, min_h, max_h;
  cv::Vec3d colour;
  bool on_trail;  // may stand on the trail itself
};

// Spawn weights make trees and bushes common and people, vehicles,
// barriers and poles rare, as RELLIS-3D's class imbalance.
const ObjectKind kKinds[] = {
    {Shape::kTree, kTree, 30, 3, 5, 6, 12, {35, 95, 45}, false},
    {Shape::kBush, kBush, 30, 1.5, 3, 0.8, 1.6, {50, 120, 70}, false},
    {Shape::kRubble, kRubble, 7, 0.8, 2, 0.4, 0.9, {120, 125, 130}, false},
    {Shape::kLog, kLog, 6, 2, 4, 0.35, 0.5, {40, 70, 100}, true},
    {Shape::kFence, kFence, 5, 4, 8, 1.1, 1.4, {90, 120, 150}, false},
    {Shape::kPole, kPole, 4, 0.2, 0.3, 4, 6, {110, 110, 105}, false},
    {Shape::kBarrier, kBarrier, 3, 2, 3, 0.9, 1.1, {40, 40, 210}, true},
    {Shape::kVehicle, kVehicle, 2.5, 3.5, 4.5, 1.6, 2.0, {160, 90, 30}, false},
    {Shape::kPerson, kPerson, 2.5, 0.6, 0.7, 1.6, 1.85, {60, 60, 170}, true},
};

// The objects spawned in trail cell `cell`, at frame `t` (people and
// vehicles move).
void SpawnCell(std::int64_t cell, int t, const SyntheticOptions& o,
               std::vector<Object>* out) {
  double total = 0;
  for (const ObjectKind& k : kKinds) total += k.weight;
  const int count = 1 + static_cast<int>(Unit(Hash(o.seed, cell, 0, 11)) *
                                         (2 + 5 * o.difficulty));
  for (int j = 0; j < count; ++j) {
    auto u = [&](int salt) { return Unit(Hash(o.seed, cell, j, 100 + salt)); };
    double pick = u(0) * total;
    const ObjectKind* kind = &kKinds[0];
    for (const ObjectKind& k : kKinds) {
      if (pick < k.weight) {
        kind = &k;
        break;
      }
      pick -= k.weight;
    }
    Object obj;
    obj.shape = kind->shape;
    obj.id = kind->id;
    obj.z = (static_cast<double>(cell) + u(1)) * kCellLength;
    const double side = u(2) < 0.5 ? -1.0 : 1.0;
    const double offset =
        kind->on_trail && u(3) < 0.4 ? u(4) * 2.0 : 2.5 + u(4) * 12.0;
    obj.x = TrailX(obj.z) + side * offset;
    obj.width = kind->min_w + u(5) * (kind->max_w - kind->min_w);
    obj.height = kind->min_h + u(6) * (kind->max_h - kind->min_h);
    obj.colour = kind->colour * (0.85 + 0.3 * u(7));
    obj.seed = Hash(o.seed, cell, j, 999);
    if (obj.shape == Shape::kPerson || obj.shape == Shape::kVehicle) {
      // Movers cross the trail back and forth, occluding what is behind.
      const double amplitude =
          (obj.shape == Shape::kPerson ? 4.0 : 6.0) * o.difficulty;
      obj.x += amplitude * std::sin(t * (0.05 + 0.1 * u(8)) + 2 * kPi * u(9));
    }
    out->push_back(obj);
  }
}

// Whether billboard coordinates (u in [-1,1] across, v in [0,1] up) are
// inside the object's silhouette.
bool Inside(const Object& obj, double u, double v) {
  const double edge = 0.85 + 0.15 * ValueNoise(u * 4, v * 4, obj.seed);
  switch (obj.shape) {
    case Shape::kTree: {
      if (std::abs(u) < 0.1 && v < 0.45) return true;  // trunk
      const double dv = (v - 0.62) / 0.38;
      return u * u + dv * dv < edge * edge;  // crown
    }
    case Shape::kBush:
      return u * u + v * v < edge * edge;
    case Shape::kRubble: {
      const double jag = 0.75 + 0.25 * ValueNoise(u * 7, v * 7, obj.seed);
      return u * u + v * v < jag * jag;
    }
    case Shape::kLog:
      return std::abs(u) < 1 - 0.05 * (1 - 4 * (v - 0.5) * (v - 0.5));
    case Shape::kFence: {
      // Posts every 2 m and two rails: the gaps show what is behind.
      const double along = (u + 1) * obj.width / 2;
      const bool post =
          std::fmod(along, 2.0) < 0.12 || along > obj.width - 0.12;
      const bool rail = (v > 0.3 && v < 0.4) || (v > 0.8 && v < 0.9);
      return post || rail;
    }
    case Shape::kPole:
    case Shape::kBarrier:
      return true;
    case Shape::kVehicle:
      return v < 0.55 || std::abs(u) < 0.55;
    case Shape::kPerson: {
      if (v > 0.82) {
        const double du = u / 0.4, dv = (v - 0.91) / 0.09;
        return du * du + dv * dv < 1;  // head
      }
      if (v < 0.45) return std::abs(u) > 0.1 && std::abs(u) < 0.55;  // legs
      return std::abs(u) < 0.8;
    }
  }
  return false;
}

}  // namespace

absl::StatusOr<SyntheticSequence> SyntheticSequence::Create(
    const SyntheticOptions& options) {
  if (options.num_frames < 1 || options.num_frames > 100000) {
    return absl::InvalidArgumentError(absl::StrCat(
        "synthetic num_frames ", options.num_frames, " outside 1..100000"));
  }
  if (options.width < 32 || options.width > 4096 || options.height < 32 ||
      options.height > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("synthetic size ", options.width, "x", options.height,
                     " outside 32..4096"));
  }
  if (!(options.difficulty >= 0 && options.difficulty <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "synthetic difficulty ", options.difficulty, " outside 0..1"));
  }
  return SyntheticSequence(options);
}

absl::StatusOr<SyntheticFrame> SyntheticSequence::Frame(int index) const {
  if (index < 0 || index >= options_.num_frames) {
    return absl::OutOfRangeError(absl::StrCat(
        "synthetic frame ", index, " outside 0..", options_.num_frames - 1));
  }
  const SyntheticOptions& o = options_;
  const double d = o.difficulty;
  const int w = o.width, h = o.height;
  const double t = index;
  // Camera: drives along the trail, faster, with more sway, when harder.
  const double f = 0.8 * w, cx = 0.5 * w;
  const double cam_z = (0.25 + 1.0 * d) * t;
  const double cam_x = TrailX(cam_z) + (0.3 + 1.2 * d) * std::sin(t / 13.0);
  const double slope = (TrailX(cam_z + 1) - TrailX(cam_z - 1)) / 2;
  const double yaw = std::atan(slope) + 0.08 * d * std::sin(t / 7.0);
  const double horizon = 0.42 * h + 0.03 * h * d * std::sin(t / 5.0);
  const double cos_yaw = std::cos(yaw), sin_yaw = std::sin(yaw);
  // Lighting drifts: overall gain and colour temperature, and cloud
  // shadows sweep over the ground.
  const double gain = 1.0 + 0.35 * d * std::sin(2 * kPi * t / 45.0 + 1.0);
  const double warm = 0.12 * d * std::sin(2 * kPi * t / 70.0);
  const cv::Vec3d tint(1 - warm, 1, 1 + warm);

  SyntheticFrame frame;
  frame.labels.create(h, w, CV_8UC1);
  frame.depth.create(h, w, CV_32FC1);
  cv::Mat colour(h, w, CV_64FC3);

  // Background: sky, far tree line, textured ground.
  // The tree line's outline depends on the column only.
  std::vector<double> ray(w), azimuth(w), tree_top(w);
  for (int px = 0; px < w; ++px) {
    ray[px] = (px + 0.5 - cx) / f;
    azimuth[px] = yaw + std::atan(ray[px]);
    const double top_m = 6 + 10 * Fbm(azimuth[px] * 12, 0.5, o.seed + 50);
    tree_top[px] = horizon - f * (top_m - kCameraHeight) / kTreeLine;
  }
  const double tree_bottom = horizon + f * kCameraHeight / kTreeLine;
  for (int py = 0; py < h; ++py) {
    for (int px = 0; px < w; ++px) {
      const double row = py + 0.5;
      std::uint8_t id;
      float depth;
      cv::Vec3d c;
      if (row < tree_top[px]) {
        id = kSky;
        depth = 0;
        const double up = std::clamp(row / std::max(horizon, 1.0), 0.0, 1.0);
        const double cloud =
            Fbm(azimuth[px] * 3 + t * 0.01, row / h * 4, o.seed + 60);
        c = cv::Vec3d(235, 195, 140) * (1 - up) + cv::Vec3d(240, 225, 210) * up;
        if (cloud > 0.55) {
          c += (cloud - 0.55) * 2.2 * (cv::Vec3d(250, 250, 250) - c);
        }
      } else if (row < tree_bottom) {
        id = kTree;
        depth = static_cast<float>(kTreeLine * std::cos(azimuth[px] - yaw));
        c = cv::Vec3d(30, 75, 40) *
            (0.7 + 0.6 * Fbm(azimuth[px] * 150, row / f * 60, o.seed + 70));
      } else {
        const double zc = kCameraHeight * f / (row - horizon);
        const double xc = ray[px] * zc;
        const double wx = cam_x + xc * cos_yaw + zc * sin_yaw;
        const double wz = cam_z - xc * sin_yaw + zc * cos_yaw;
        depth = static_cast<float>(zc);
        const double trail = std::abs(wx - TrailX(wz));
        const double wiggle = 0.5 * Fbm(wx / 2, wz / 2, o.seed + 80);
        const bool on_trail = trail < 1.4 + wiggle;
        const bool dirt_patch = Fbm(wx / 9, wz / 9, o.seed + 90) > 0.68;
        if (on_trail || dirt_patch) {
          id = kDirt;
          c = cv::Vec3d(70, 110, 150);
          if (Fbm(wx / 2.5, wz / 2.5, o.seed + 100) > 0.6) {
            id = kMud;
            c = cv::Vec3d(45, 65, 90);
          }
          if (Fbm(wx / 1.7, wz / 1.7, o.seed + 110) > 0.7) {
            id = kPuddle;  // reflects the sky
            c = cv::Vec3d(185, 165, 140);
          }
        } else {
          id = kGrass;
          c = cv::Vec3d(45, 125, 70);
        }
        c *= 0.7 + 0.6 * Fbm(wx * 2, wz * 2, o.seed + 120);
        if (Fbm((wx + 0.3 * t) / 15, wz / 15, o.seed + 130) > 0.62) {
          c *= 1 - 0.35 * d;  // cloud shadow
        }
      }
      frame.labels.at<std::uint8_t>(py, px) = id;
      frame.depth.at<float>(py, px) = depth;
      colour.at<cv::Vec3d>(py, px) = c;
    }
  }

  // Objects, far to near, each overwriting what it covers.
  std::vector<Object> objects;
  const auto first_cell =
      static_cast<std::int64_t>(std::floor(cam_z / kCellLength)) - 1;
  const auto last_cell = static_cast<std::int64_t>(
      std::floor((cam_z + kViewDistance) / kCellLength));
  for (std::int64_t cell = first_cell; cell <= last_cell; ++cell) {
    SpawnCell(cell, index, o, &objects);
  }
  struct Placed {
    const Object* obj;
    double xc, zc;
  };
  std::vector<Placed> placed;
  for (const Object& obj : objects) {
    const double dx = obj.x - cam_x, dz = obj.z - cam_z;
    const double xc = dx * cos_yaw - dz * sin_yaw;
    const double zc = dx * sin_yaw + dz * cos_yaw;
    if (zc > 1.0 && zc < kViewDistance) placed.push_back({&obj, xc, zc});
  }
  std::sort(placed.begin(), placed.end(),
            [](const Placed& a, const Placed& b) { return a.zc > b.zc; });
  for (const Placed& p : placed) {
    const Object& obj = *p.obj;
    const double centre = cx + f * p.xc / p.zc;
    const double base = horizon + f * kCameraHeight / p.zc;
    const double half_w = f * obj.width / p.zc / 2;
    const double height = f * obj.height / p.zc;
    const int x0 = std::max(0, static_cast<int>(std::floor(centre - half_w)));
    const int x1 =
        std::min(w - 1, static_cast<int>(std::ceil(centre + half_w)));
    const int y0 = std::max(0, static_cast<int>(std::floor(base - height)));
    const int y1 = std::min(h - 1, static_cast<int>(std::ceil(base)));
    for (int py = y0; py <= y1; ++py) {
      for (int px = x0; px <= x1; ++px) {
        const double u = (px + 0.5 - centre) / half_w;
        const double v = (base - (py + 0.5)) / height;
        if (u < -1 || u > 1 || v < 0 || v > 1 || !Inside(obj, u, v)) continue;
        float& depth = frame.depth.at<float>(py, px);
        if (depth != 0 && depth < p.zc) continue;
        depth = static_cast<float>(p.zc);
        frame.labels.at<std::uint8_t>(py, px) = obj.id;
        cv::Vec3d c = obj.colour;
        if (obj.shape == Shape::kBarrier &&
            std::fmod((u + 1) * obj.width, 1.0) < 0.5) {
          c = cv::Vec3d(235, 235, 235);  // white stripes
        }
        if (obj.shape == Shape::kTree && std::abs(u) < 0.1 && v < 0.45) {
          c = cv::Vec3d(40, 60, 85);  // trunk
        }
        const double texture =
            0.7 + 0.6 * Fbm(u * obj.width * 3, v * obj.height * 3, obj.seed);
        colour.at<cv::Vec3d>(py, px) = c * texture * (0.8 + 0.3 * v);
      }
    }
  }

  // Lighting and sensor noise, then quantisation.
  frame.image.create(h, w, CV_8UC3);
  const double noise = 3 + 10 * d;
  for (int py = 0; py < h; ++py) {
    for (int px = 0; px < w; ++px) {
      const cv::Vec3d c = colour.at<cv::Vec3d>(py, px);
      cv::Vec3b& out = frame.image.at<cv::Vec3b>(py, px);
      for (int k = 0; k < 3; ++k) {
        const double n =
            noise * (Unit(Hash(o.seed, index, py * w + px, 7 + k)) - 0.5) * 2;
        out[k] = cv::saturate_cast<std::uint8_t>(c[k] * gain * tint[k] + n);
      }
    }
  }
  return frame;
}

absl::Status WriteSyntheticSequence(const SyntheticSequence& sequence,
                                    const std::filesystem::path& dir) {
  for (const char* sub : {"images", "labels", "depth"}) {
    TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(dir / sub));
  }
  const std::vector<Rgb> palette = Ontology::Rellis3d().Palette();
  for (int i = 0; i < sequence.num_frames(); ++i) {
    TRANSEG_ASSIGN_OR_RETURN(SyntheticFrame frame, sequence.Frame(i));
    const std::string name = absl::StrFormat("%05d.png", i);
    cv::Mat depth_mm;
    frame.depth.convertTo(depth_mm, CV_16UC1, 1000.0);  // saturates at 65535
    bool written = false;
    try {
      written = cv::imwrite((dir / "images" / name).string(), frame.image) &&
                cv::imwrite((dir / "depth" / name).string(), depth_mm);
    } catch (const cv::Exception& e) {
      return absl::InternalError(absl::StrCat(dir.string(), ": ", e.what()));
    }
    if (!written) {
      return absl::InternalError(
          absl::StrCat(dir.string(), ": cannot write frame ", name));
    }
    TRANSEG_RETURN_IF_ERROR(
        WriteIndexedPng(dir / "labels" / name, frame.labels, palette));
  }
  return absl::OkStatus();
}

}  // namespace transeg::data
