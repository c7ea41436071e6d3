#include "client/commands/command_line.h"

#include "gtest/gtest.h"

namespace transeg::client {
namespace {

const std::vector<FlagSpec> kSpecs = {{"sequence", "NAME", ""},
                                      {"budget", "K", ""},
                                      {"lambda", "L", ""},
                                      {"attention", "", ""}};

TEST(CommandLineTest, ParsesValuesSwitchesAndPositionals) {
  absl::StatusOr<CommandLine> line = CommandLine::Parse(
      {"dir", "--sequence", "swan", "--budget=12", "--attention", "more"},
      kSpecs);
  ASSERT_TRUE(line.ok()) << line.status();
  EXPECT_EQ(line->Get("sequence"), "swan");
  EXPECT_EQ(*line->GetInt("budget", 0), 12);
  EXPECT_TRUE(line->Has("attention"));
  EXPECT_FALSE(line->Has("lambda"));
  EXPECT_EQ(*line->GetDouble("lambda", 1000.0), 1000.0);
  EXPECT_EQ(line->positional(), (std::vector<std::string>{"dir", "more"}));
}

TEST(CommandLineTest, RepeatedFlagsKeepEveryValue) {
  absl::StatusOr<CommandLine> line = CommandLine::Parse(
      {"--sequence", "a", "--sequence=b,c", "--sequence", ",d,"}, kSpecs);
  ASSERT_TRUE(line.ok()) << line.status();
  EXPECT_EQ(line->GetAll("sequence"),
            (std::vector<std::string>{"a", "b", "c", "d"}));
  EXPECT_EQ(line->Get("sequence"), ",d,");  // The last one.
  EXPECT_TRUE(line->GetAll("budget").empty());
}

TEST(CommandLineTest, RejectsBadFlags) {
  EXPECT_EQ(CommandLine::Parse({"--nope"}, kSpecs).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CommandLine::Parse({"--sequence"}, kSpecs).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CommandLine::Parse({"--attention=yes"}, kSpecs).status().code(),
            absl::StatusCode::kInvalidArgument);
  absl::StatusOr<CommandLine> line =
      CommandLine::Parse({"--budget", "ten"}, kSpecs);
  ASSERT_TRUE(line.ok());
  EXPECT_EQ(line->GetInt("budget", 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(line->Require("sequence").status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::client
