#include "server/model_catalog.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/status_macros.h"

namespace transeg::server {

ModelCatalog::ModelCatalog(
    std::filesystem::path model_dir,
    std::function<void(const std::filesystem::path&)> before_load)
    : model_dir_(std::move(model_dir)), before_load_(std::move(before_load)) {
  // Only the builtin extractor's construction can fail, and it does not
  // (it has no inputs); an empty snapshot would still serve NOT_FOUND.
  absl::StatusOr<std::shared_ptr<const ModelRegistry>> initial =
      ModelRegistry::Create({}, /*loading=*/!model_dir_.empty());
  current_ = initial.ok() ? *std::move(initial) : nullptr;
  loaded_ = model_dir_.empty();
}

std::shared_ptr<const ModelRegistry> ModelCatalog::Current() const {
  absl::MutexLock lock(&mu_);
  return current_;
}

bool ModelCatalog::loaded() const {
  absl::MutexLock lock(&mu_);
  return loaded_;
}

absl::Status ModelCatalog::Reload() {
  absl::MutexLock reload_lock(&reload_mu_);
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<ModelSource> sources,
                           ScanModelDirectory(model_dir_));
  const std::shared_ptr<const ModelRegistry> previous = Current();
  std::map<std::string, ServedVit> vits;
  std::map<std::string, ModelState> states;
  std::vector<std::string> refusals;
  for (const ModelSource& source : sources) {
    ModelState& state = states[source.name];
    state.name = source.name;
    auto old = previous->vits().find(source.name);
    const bool unchanged = old != previous->vits().end() &&
                           old->second.version == source.version &&
                           old->second.file == source.file;
    if (unchanged) {
      vits[source.name] = old->second;
    } else {
      if (before_load_) before_load_(source.file);
      absl::StatusOr<std::shared_ptr<const vit::VitModel>> model =
          LoadAndCheck(source);
      if (model.ok()) {
        vits[source.name] = MakeServedVit(source, *std::move(model));
      } else {
        state.refused_version = source.version;
        state.refused_reason = std::string(model.status().message());
        refusals.push_back(state.refused_reason);
        // The previous version, if any, keeps serving.
        if (old != previous->vits().end()) vits[source.name] = old->second;
      }
    }
    if (auto served = vits.find(source.name); served != vits.end()) {
      state.version = served->second.version;
      state.label = served->second.label;
      state.file = served->second.file;
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(std::shared_ptr<const ModelRegistry> next,
                           ModelRegistry::Create(std::move(vits)));
  {
    absl::MutexLock lock(&mu_);
    current_ = std::move(next);
    loaded_ = true;
    states_ = std::move(states);
  }
  if (refusals.empty()) return absl::OkStatus();
  return absl::FailedPreconditionError(
      absl::StrCat("refused ", refusals.size(),
                   " model version(s): ", absl::StrJoin(refusals, "; ")));
}

std::vector<ModelState> ModelCatalog::States() const {
  absl::MutexLock lock(&mu_);
  std::vector<ModelState> states;
  for (const auto& [name, state] : states_) states.push_back(state);
  return states;
}

}  // namespace transeg::server
