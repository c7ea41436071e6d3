// File: core/util/status_macros.h
//
// Early-return helpers for absl::Status / absl::StatusOr. Debian 12's Abseil
// (20220623) ships neither ABSL_RETURN_IF_ERROR nor ABSL_ASSIGN_OR_RETURN, so
// they are defined once here under transeg's own names.
//
// Example:
//   absl::StatusOr<Frame> LoadFrame(const std::string& path) {
//     TRANSEG_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path));
//     TRANSEG_RETURN_IF_ERROR(CheckHeader(bytes));
//     return DecodeFrame(bytes);
//   }
#ifndef TRANSEG_CORE_UTIL_STATUS_MACROS_H_
#define TRANSEG_CORE_UTIL_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

// Evaluates `expr` (an absl::Status) once and returns it from the enclosing
// function when it is not OK.
#define TRANSEG_RETURN_IF_ERROR(expr)                  \
  do {                                                 \
    ::absl::Status transeg_status_ = (expr);           \
    if (!transeg_status_.ok()) return transeg_status_; \
  } while (false)

#define TRANSEG_STATUS_CONCAT_INNER_(a, b) a##b
#define TRANSEG_STATUS_CONCAT_(a, b) TRANSEG_STATUS_CONCAT_INNER_(a, b)

#define TRANSEG_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr) \
  auto statusor = (expr);                                   \
  if (!statusor.ok()) return std::move(statusor).status();  \
  lhs = std::move(statusor).value()

// Evaluates `expr` (an absl::StatusOr<T>) once; on error returns its status
// from the enclosing function, otherwise move-assigns the value to `lhs`,
// which may be a declaration (`auto x`, `std::string s`) or an lvalue.
#define TRANSEG_ASSIGN_OR_RETURN(lhs, expr) \
  TRANSEG_ASSIGN_OR_RETURN_IMPL_(           \
      TRANSEG_STATUS_CONCAT_(transeg_statusor_, __LINE__), lhs, expr)

#endif  // TRANSEG_CORE_UTIL_STATUS_MACROS_H_
