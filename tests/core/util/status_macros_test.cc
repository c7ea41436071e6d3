#include "core/util/status_macros.h"

#include <string>

#include "gtest/gtest.h"

namespace transeg {
namespace {

absl::Status FailIf(bool fail) {
  return fail ? absl::InvalidArgumentError("failed") : absl::OkStatus();
}

absl::StatusOr<int> ValueOrError(bool fail, int value) {
  if (fail) return absl::NotFoundError("missing");
  return value;
}

absl::Status Chain(bool fail_first, int* steps) {
  TRANSEG_RETURN_IF_ERROR(FailIf(fail_first));
  ++*steps;
  return absl::OkStatus();
}

absl::StatusOr<std::string> Assign(bool fail) {
  TRANSEG_ASSIGN_OR_RETURN(int v, ValueOrError(fail, 7));
  TRANSEG_ASSIGN_OR_RETURN(int w,
                           ValueOrError(false, 5));  // second use, same scope
  return std::to_string(v + w);
}

TEST(StatusMacrosTest, ReturnIfErrorStopsOnError) {
  int steps = 0;
  EXPECT_EQ(Chain(true, &steps).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(steps, 0);
  EXPECT_TRUE(Chain(false, &steps).ok());
  EXPECT_EQ(steps, 1);
}

TEST(StatusMacrosTest, AssignOrReturnPropagatesStatusAndValue) {
  EXPECT_EQ(Assign(true).status().code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(Assign(false).ok());
  EXPECT_EQ(*Assign(false), "12");
}

}  // namespace
}  // namespace transeg
