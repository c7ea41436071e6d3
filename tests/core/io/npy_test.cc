#include "core/io/npy.h"

#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/io/corrupt_files.h"
#include "tests/testing/sample_data.h"

namespace transeg::io {
namespace {

using ::testing::ElementsAreArray;
using testing::FileBytes;
using testing::Fixture;
using testing::FixtureValues;
using ::testing::HasSubstr;

struct ShapeCase {
  const char* file;
  std::vector<int64_t> shape;
};

const ShapeCase kF32Cases[] = {
    {"npy_f32_scalar.npy", {}},
    {"npy_f32_5.npy", {5}},
    {"npy_f32_2x3.npy", {2, 3}},
    {"npy_f32_2x3x4.npy", {2, 3, 4}},
    {"npy_f32_0x3.npy", {0, 3}},
    {"npy_f32_1x2x3x1x2x1x1.npy", {1, 2, 3, 1, 2, 1, 1}},
    {"npy_f32_11x1.npy", {11, 1}},
};

TEST(NpyTest, ReadsNumpyFloat32Files) {
  for (const ShapeCase& c : kF32Cases) {
    SCOPED_TRACE(c.file);
    absl::StatusOr<Tensor> tensor = ReadNpy(Fixture(c.file));
    ASSERT_TRUE(tensor.ok()) << tensor.status();
    EXPECT_EQ(tensor->stored_dtype, DType::kF32);
    EXPECT_EQ(tensor->shape, c.shape);
    Tensor expected_size;
    expected_size.shape = c.shape;
    EXPECT_THAT(tensor->values,
                ElementsAreArray(FixtureValues(expected_size.NumElements())));
  }
}

TEST(NpyTest, EncodesExactlyTheBytesNumpyWrites) {
  for (const ShapeCase& c : kF32Cases) {
    SCOPED_TRACE(c.file);
    const std::string numpy_bytes = FileBytes(Fixture(c.file));
    absl::StatusOr<Tensor> tensor = ParseNpy(numpy_bytes);
    ASSERT_TRUE(tensor.ok()) << tensor.status();
    absl::StatusOr<std::string> ours =
        EncodeNpy(tensor->shape, tensor->values.data());
    ASSERT_TRUE(ours.ok()) << ours.status();
    EXPECT_EQ(*ours, numpy_bytes);
  }
}

TEST(NpyTest, WriteNpyRoundTrips) {
  transeg::testing::ScopedTempDir dir;
  const std::vector<float> values = FixtureValues(24, 0.125f);
  const auto path = dir.path() / "a.npy";
  ASSERT_TRUE(WriteNpy(path, {4, 6}, values.data()).ok());
  absl::StatusOr<Tensor> tensor = ReadNpy(path);
  ASSERT_TRUE(tensor.ok()) << tensor.status();
  EXPECT_EQ(tensor->shape, (std::vector<int64_t>{4, 6}));
  EXPECT_EQ(tensor->values, values);
  // numpy aligns the data to 64 bytes.
  EXPECT_EQ((FileBytes(path).size() - values.size() * 4) % 64, 0u);
  EXPECT_EQ(WriteNpy(path, {-1}, values.data()).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(NpyTest, ConvertsEveryDtype) {
  struct Case {
    const char* file;
    DType dtype;
    float (*value)(int64_t);
  };
  const Case cases[] = {
      {"npy_f8_2x3.npy", DType::kF64,
       [](int64_t i) { return testing::FixtureValue(i); }},
      {"npy_f2_2x3.npy", DType::kF16,
       [](int64_t i) { return testing::FixtureValue(i); }},
      {"npy_i8_2x3.npy", DType::kI64, testing::FixtureInteger},
      {"npy_i4_2x3.npy", DType::kI32, testing::FixtureInteger},
      {"npy_i2_2x3.npy", DType::kI16, testing::FixtureInteger},
      {"npy_i1_2x3.npy", DType::kI8, testing::FixtureInteger},
      {"npy_u1_2x3.npy", DType::kU8, testing::FixtureByte},
      {"npy_b1_2x3.npy", DType::kBool, testing::FixtureBool},
      {"npy_v2_2x3.npy", DType::kF32,
       [](int64_t i) { return testing::FixtureValue(i); }},
      {"npy_v3_2x3.npy", DType::kF32,
       [](int64_t i) { return testing::FixtureValue(i); }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    absl::StatusOr<Tensor> tensor = ReadNpy(Fixture(c.file));
    ASSERT_TRUE(tensor.ok()) << tensor.status();
    EXPECT_EQ(tensor->stored_dtype, c.dtype);
    EXPECT_EQ(tensor->shape, (std::vector<int64_t>{2, 3}));
    std::vector<float> expected;
    for (int64_t i = 0; i < 6; ++i) expected.push_back(c.value(i));
    EXPECT_THAT(tensor->values, ElementsAreArray(expected));
  }
}

TEST(NpyTest, TransposesFortranOrderToCOrder) {
  absl::StatusOr<Tensor> tensor = ReadNpy(Fixture("npy_fortran_2x3x4.npy"));
  ASSERT_TRUE(tensor.ok()) << tensor.status();
  EXPECT_EQ(tensor->shape, (std::vector<int64_t>{2, 3, 4}));
  EXPECT_THAT(tensor->values, ElementsAreArray(FixtureValues(24)));
}

TEST(NpyTest, RejectsBigEndian) {
  absl::StatusOr<Tensor> tensor = ReadNpy(Fixture("npy_big_endian.npy"));
  EXPECT_EQ(tensor.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(tensor.status().message(), HasSubstr("big-endian"));
  EXPECT_THAT(tensor.status().message(), HasSubstr("npy_big_endian.npy"));
}

TEST(NpyTest, MissingFileIsNotFound) {
  EXPECT_EQ(ReadNpy(Fixture("no_such.npy")).status().code(),
            absl::StatusCode::kNotFound);
}

std::string WithHeader(const std::string& header, size_t data_bytes) {
  std::string bytes("\x93NUMPY\x01\x00", 8);
  bytes.push_back(static_cast<char>(header.size() & 0xFF));
  bytes.push_back(static_cast<char>(header.size() >> 8));
  return bytes + header + std::string(data_bytes, '\0');
}

TEST(NpyTest, RejectsMalformedHeaders) {
  struct Case {
    std::string header;
    size_t data_bytes;
    absl::StatusCode code;
    const char* why;
  };
  const Case cases[] = {
      {"{'descr': '<u4', 'fortran_order': False, 'shape': (2,), }\n", 8,
       absl::StatusCode::kInvalidArgument, "unsupported dtype"},
      {"{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (2,), }\n",
       8, absl::StatusCode::kInvalidArgument, "quoted string"},
      {"{'descr': '<f4', 'shape': (2,), }\n", 8,
       absl::StatusCode::kInvalidArgument, "needs the keys"},
      {"{'descr': '<f4', 'fortran_order': 0, 'shape': (2,), }\n", 8,
       absl::StatusCode::kInvalidArgument, "True or False"},
      {"{'descr': '<f4', 'fortran_order': False, 'shape': (-2,), }\n", 8,
       absl::StatusCode::kInvalidArgument, "non-negative"},
      {"{'descr': '<f4', 'fortran_order': False, 'shape': (2,), 'x': 1}\n", 8,
       absl::StatusCode::kInvalidArgument, "unexpected key"},
      {"{'descr': '<f4', 'fortran_order': False, 'shape': (2,), } x\n", 8,
       absl::StatusCode::kInvalidArgument, "after the dict"},
      {"{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }\n", 20,
       absl::StatusCode::kDataLoss, "truncated"},
      {"{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n", 12,
       absl::StatusCode::kDataLoss, "needs 8"},
      {"{'descr': '<f4', 'fortran_order': False, 'shape': "
       "(99999999999, 99999999999), }\n",
       0, absl::StatusCode::kInvalidArgument, "too many elements"},
      {"{'descr': '<f4', 'fortran_order': False, 'shape': "
       "(999999999999999999999,), }\n",
       0, absl::StatusCode::kInvalidArgument, "overflows"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.header);
    absl::StatusOr<Tensor> tensor =
        ParseNpy(WithHeader(c.header, c.data_bytes));
    EXPECT_EQ(tensor.status().code(), c.code) << tensor.status();
    EXPECT_THAT(tensor.status().message(), HasSubstr(c.why));
  }
  std::string many_dims = "{'descr': '<f4', 'fortran_order': False, 'shape': (";
  for (int i = 0; i < 65; ++i) many_dims += "1,";
  many_dims += "), }\n";
  EXPECT_EQ(ParseNpy(WithHeader(many_dims, 4)).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseNpy("not numpy").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      ParseNpy(std::string("\x93NUMPY\x04\x00\x00\x00", 10)).status().code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(NpyTest, EveryTruncationIsAnError) {
  transeg::testing::ScopedTempDir dir;
  const auto path = dir.path() / "cut.npy";
  for (const char* file :
       {"npy_f32_2x3x4.npy", "npy_v2_2x3.npy", "npy_fortran_2x3x4.npy"}) {
    const std::string bytes = FileBytes(Fixture(file));
    for (size_t n : testing::TruncationLengths(bytes.size())) {
      EXPECT_FALSE(ParseNpy(bytes.substr(0, n)).ok())
          << file << " cut at " << n;
      testing::WriteBytes(path, bytes.substr(0, n));
      EXPECT_FALSE(ReadNpy(path).ok()) << file << " cut at " << n;
    }
  }
}

TEST(NpyTest, EveryFlippedHeaderByteIsAnError) {
  const std::string bytes = FileBytes(Fixture("npy_f32_2x3.npy"));
  const size_t data_start = bytes.size() - 6 * 4;
  for (size_t at = 0; at < data_start; ++at) {
    if (at == 7) continue;  // the minor version, which numpy ignores too
    std::string flipped = bytes;
    flipped[at] = static_cast<char>(flipped[at] ^ 0xFF);
    EXPECT_FALSE(ParseNpy(flipped).ok()) << "byte " << at;
  }
}

}  // namespace
}  // namespace transeg::io
