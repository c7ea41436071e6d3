#include "server/models/model_catalog.h"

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
  absl::StatusOr<std::shared_ptr<const ServedModels>> initial =
      ServedModels::Create({}, {}, /*loading=*/!model_dir_.empty());
  current_ = initial.ok() ? *std::move(initial) : nullptr;
  loaded_ = model_dir_.empty();
}

std::shared_ptr<const ServedModels> ModelCatalog::Current() const {
  absl::MutexLock lock(&mu_);
  return current_;
}

bool ModelCatalog::loaded() const {
  absl::MutexLock lock(&mu_);
  return loaded_;
}

namespace {

// What ListModels reports of the version `served` serves.
template <typename Served>
void DescribeServed(const Served& served, ModelState* state) {
  state->version = served.version;
  state->label = served.label;
  state->file = served.file;
}

// Serves the active version of `source` in `served`: the one of `previous`
// when unchanged, else load + make (before_load called first); on a
// refusal the previous version, if any. Fills `state`; returns the refusal.
template <typename Served, typename LoadFn, typename MakeFn>
absl::Status Serve(
    const ModelSource& source, const std::map<std::string, Served>& previous,
    LoadFn load, MakeFn make,
    const std::function<void(const std::filesystem::path&)>& before_load,
    std::map<std::string, Served>* served, ModelState* state) {
  auto old = previous.find(source.name);
  const bool unchanged = old != previous.end() &&
                         old->second.version == source.version &&
                         old->second.file == source.file;
  absl::Status status;
  if (unchanged) {
    (*served)[source.name] = old->second;
  } else {
    if (before_load) before_load(source.file);
    auto model = load(source);
    if (model.ok()) {
      (*served)[source.name] = make(source, *std::move(model));
    } else {
      state->refused_version = source.version;
      state->refused_reason = std::string(model.status().message());
      status = model.status();
      // The previous version, if any, keeps serving.
      if (old != previous.end()) (*served)[source.name] = old->second;
    }
  }
  if (auto it = served->find(source.name); it != served->end()) {
    DescribeServed(it->second, state);
  }
  return status;
}

// After a refusal of `name`'s new version of the other kind (a ViT
// replaced by an sde model or back): its previous version in `previous`, if
// any, keeps serving under its own kind, as a refused version of the same
// kind leaves the previous one serving.
template <typename Served>
void KeepPreviousOfOtherKind(const std::string& name, ModelKind kind,
                             const std::map<std::string, Served>& previous,
                             std::map<std::string, Served>* served,
                             ModelState* state) {
  auto old = previous.find(name);
  if (old == previous.end()) return;
  (*served)[name] = old->second;
  state->kind = kind;
  DescribeServed(old->second, state);
}

}  // namespace

absl::Status ModelCatalog::Reload() {
  absl::MutexLock reload_lock(&reload_mu_);
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<ModelSource> sources,
                           ScanModelDirectory(model_dir_));
  const std::shared_ptr<const ServedModels> previous = Current();
  std::map<std::string, ServedVit> vits;
  std::map<std::string, ServedSde> sdes;
  std::map<std::string, ModelState> states;
  std::vector<std::string> refusals;
  for (const ModelSource& source : sources) {
    ModelState& state = states[source.name];
    state.name = source.name;
    state.kind = source.kind;
    const absl::Status loaded =
        source.kind == ModelKind::kSde
            ? Serve(source, previous->sdes(), LoadAndCheckDepth, MakeServedSde,
                    before_load_, &sdes, &state)
            : Serve(source, previous->vits(), LoadAndCheck, MakeServedVit,
                    before_load_, &vits, &state);
    if (!loaded.ok()) {
      refusals.push_back(std::string(loaded.message()));
      if (source.kind == ModelKind::kSde) {
        KeepPreviousOfOtherKind(source.name, ModelKind::kVit, previous->vits(),
                                &vits, &state);
      } else {
        KeepPreviousOfOtherKind(source.name, ModelKind::kSde, previous->sdes(),
                                &sdes, &state);
      }
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(
      std::shared_ptr<const ServedModels> next,
      ServedModels::Create(std::move(vits), std::move(sdes)));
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
