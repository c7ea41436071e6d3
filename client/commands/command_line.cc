#include "client/commands/command_line.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace transeg::client {

absl::StatusOr<CommandLine> CommandLine::Parse(
    const std::vector<std::string>& args, const std::vector<FlagSpec>& specs) {
  CommandLine line;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg.size() < 3 || arg.rfind("--", 0) != 0) {
      line.positional_.push_back(arg);
      continue;
    }
    std::string name = arg.substr(2);
    std::optional<std::string> value;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    const FlagSpec* spec = nullptr;
    for (const FlagSpec& s : specs) {
      if (s.name == name) spec = &s;
    }
    if (spec == nullptr)
      return absl::InvalidArgumentError(absl::StrCat("unknown flag --", name));
    if (spec->value_name.empty()) {
      if (value) {
        return absl::InvalidArgumentError(
            absl::StrCat("--", name, " takes no value"));
      }
      line.values_[name] = "true";
      continue;
    }
    if (!value) {
      if (i + 1 == args.size()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "--", name, " needs a value (", spec->value_name, ")"));
      }
      value = args[++i];
    }
    line.values_[name] = *value;
    line.all_values_[name].push_back(*value);
  }
  return line;
}

std::vector<std::string> CommandLine::GetAll(const std::string& name) const {
  std::vector<std::string> out;
  auto it = all_values_.find(name);
  if (it == all_values_.end()) return out;
  for (const std::string& value : it->second) {
    for (absl::string_view part : absl::StrSplit(value, ',', absl::SkipEmpty()))
      out.emplace_back(part);
  }
  return out;
}

std::string CommandLine::Get(const std::string& name,
                             const std::string& fallback) const {
  auto it = values_.find(name);
  return it == values_.end() ? fallback : it->second;
}

absl::StatusOr<int64_t> CommandLine::GetInt(const std::string& name,
                                            int64_t fallback) const {
  auto it = values_.find(name);
  if (it == values_.end()) return fallback;
  int64_t value = 0;
  if (!absl::SimpleAtoi(it->second, &value)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--", name, " expects an integer, got '", it->second, "'"));
  }
  return value;
}

absl::StatusOr<double> CommandLine::GetDouble(const std::string& name,
                                              double fallback) const {
  auto it = values_.find(name);
  if (it == values_.end()) return fallback;
  double value = 0;
  if (!absl::SimpleAtod(it->second, &value)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--", name, " expects a number, got '", it->second, "'"));
  }
  return value;
}

absl::StatusOr<std::string> CommandLine::Require(
    const std::string& name) const {
  auto it = values_.find(name);
  if (it == values_.end() || it->second.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("--", name, " is required"));
  }
  return it->second;
}

std::string CommandLine::Usage(const std::vector<FlagSpec>& specs) {
  std::string text;
  for (const FlagSpec& s : specs) {
    const std::string left = absl::StrCat(
        "--", s.name, s.value_name.empty() ? "" : " ", s.value_name);
    absl::StrAppendFormat(&text, "  %-24s %s\n", left, s.help);
  }
  return text;
}

}  // namespace transeg::client
