// File: server/models/model_catalog.h
//
// The server's models over time. The catalog holds the current
// ServedModels snapshot and replaces it when the model directory changes
// (hot reload): Reload scans the directory, loads and self-checks every
// version it does not serve yet, and swaps in a new snapshot in one atomic
// step. Requests take Current() when they start and keep that snapshot,
// so a request in flight finishes on the versions it began with; a
// version whose load or self-check fails is refused and the model keeps
// serving its previous version. Thread-safe.
#ifndef TRANSEG_SERVER_MODELS_MODEL_CATALOG_H_
#define TRANSEG_SERVER_MODELS_MODEL_CATALOG_H_

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "server/models/model_directory.h"

namespace transeg::server {

// What ListModels reports for one model name.
struct ModelState {
  std::string name;
  // What the active version is, from the latest scan.
  ModelKind kind = ModelKind::kVit;
  // The version served and its label; empty when none is (its only
  // version failed).
  std::string version;
  std::string label;
  std::filesystem::path file;
  // The last refused version and why, when the latest Reload refused one.
  std::string refused_version;
  std::string refused_reason;
};

class ModelCatalog {
 public:
  // Serves the builtin extractor only, marked as loading, until the first
  // Reload finishes. `before_load`, when set, is called with each file
  // before it is loaded (tests use it to hold a load).
  explicit ModelCatalog(
      std::filesystem::path model_dir,
      std::function<void(const std::filesystem::path&)> before_load = {});

  // The snapshot to serve a request with; never null.
  std::shared_ptr<const ServedModels> Current() const;

  // True once the first Reload has finished.
  bool loaded() const;

  // Rescans the directory and swaps in a snapshot of its active versions.
  // Unchanged versions are kept without reloading; a new version is loaded
  // and self-checked (LoadAndCheck, LoadAndCheckDepth) before the swap; a
  // name whose kind changed is loaded as new. Reloads run one at a
  // time. Returns OK when every active version is served; otherwise the
  // refusals, each naming the file and why (what could be served is
  // served). Errors from the scan itself (a missing directory, a name
  // clash) change nothing and are returned.
  absl::Status Reload();

  // Every model name seen by the latest Reload, in name order.
  std::vector<ModelState> States() const;

 private:
  const std::filesystem::path model_dir_;
  const std::function<void(const std::filesystem::path&)> before_load_;
  absl::Mutex reload_mu_;  // Held for a whole Reload.
  mutable absl::Mutex mu_;
  std::shared_ptr<const ServedModels> current_ ABSL_GUARDED_BY(mu_);
  bool loaded_ ABSL_GUARDED_BY(mu_) = false;
  std::map<std::string, ModelState> states_ ABSL_GUARDED_BY(mu_);
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_MODELS_MODEL_CATALOG_H_
