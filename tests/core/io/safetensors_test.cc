#include "core/io/safetensors.h"

#include <cstring>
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
using testing::WriteBytes;

std::vector<float> Expected(float (*f)(int64_t), int64_t n) {
  std::vector<float> values;
  for (int64_t i = 0; i < n; ++i) values.push_back(f(i));
  return values;
}

TEST(SafetensorsTest, ReadsEveryDtype) {
  absl::StatusOr<TensorMap> tensors =
      ReadSafetensors(Fixture("model.safetensors"));
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  ASSERT_EQ(tensors->size(), 13u);
  struct Case {
    const char* name;
    DType dtype;
    std::vector<float> values;
  };
  const std::vector<float> floats = FixtureValues(6);
  const std::vector<float> ints = Expected(testing::FixtureInteger, 6);
  const Case cases[] = {
      {"a.f32", DType::kF32, floats},
      {"b.f16", DType::kF16, floats},
      {"c.bf16", DType::kBF16, floats},
      {"d.f64", DType::kF64, floats},
      {"e.i64", DType::kI64, ints},
      {"f.i32", DType::kI32, ints},
      {"g.i16", DType::kI16, ints},
      {"h.i8", DType::kI8, ints},
      {"i.u8", DType::kU8, Expected(testing::FixtureByte, 6)},
      {"j.bool", DType::kBool, Expected(testing::FixtureBool, 6)},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    ASSERT_EQ(tensors->count(c.name), 1u);
    const Tensor& tensor = tensors->at(c.name);
    EXPECT_EQ(tensor.stored_dtype, c.dtype);
    EXPECT_EQ(tensor.shape, (std::vector<int64_t>{2, 3}));
    EXPECT_THAT(tensor.values, ElementsAreArray(c.values));
  }
  EXPECT_TRUE(tensors->at("k.scalar").shape.empty());
  EXPECT_THAT(tensors->at("k.scalar").values,
              ElementsAreArray(FixtureValues(1)));
  EXPECT_EQ(tensors->at("l.empty").shape, (std::vector<int64_t>{0, 4}));
  EXPECT_TRUE(tensors->at("l.empty").values.empty());
  EXPECT_THAT(tensors->at("blocks.0.attn.qkv.weight").values,
              ElementsAreArray(FixtureValues(48, 1.0f)));
}

TEST(SafetensorsTest, WriteThenReadRoundTrips) {
  TensorMap tensors;
  tensors["x"] = Tensor{DType::kF16, {3, 2}, FixtureValues(6, 0.5f)};
  tensors["y.bias"] = Tensor{DType::kF32, {5}, FixtureValues(5)};
  tensors["z"] = Tensor{DType::kF32, {}, {7.0f}};
  transeg::testing::ScopedTempDir dir;
  const auto path = dir.path() / "w.safetensors";
  ASSERT_TRUE(WriteSafetensors(path, tensors).ok());
  const std::string bytes = FileBytes(path);
  uint64_t header_len;
  std::memcpy(&header_len, bytes.data(), 8);
  EXPECT_EQ(header_len % 8, 0u);
  EXPECT_EQ(bytes.size(), 8 + header_len + (6 + 5 + 1) * 4);

  absl::StatusOr<TensorMap> read = ReadSafetensors(path);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), 3u);
  for (const auto& [name, tensor] : tensors) {
    SCOPED_TRACE(name);
    EXPECT_EQ(read->at(name).stored_dtype, DType::kF32);
    EXPECT_EQ(read->at(name).shape, tensor.shape);
    EXPECT_EQ(read->at(name).values, tensor.values);
  }

  TensorMap bad;
  bad["w"] = Tensor{DType::kF32, {2, 2}, {1.0f}};
  const absl::Status status = WriteSafetensors(path, bad);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("\"w\""));
}

// A file from a header text and a data buffer of `data_bytes` zero bytes.
std::string Build(const std::string& header, size_t data_bytes) {
  std::string bytes(8, '\0');
  const uint64_t n = header.size();
  std::memcpy(bytes.data(), &n, 8);
  return bytes + header + std::string(data_bytes, '\0');
}

TEST(SafetensorsTest, RejectsInvalidHeaders) {
  struct Case {
    std::string header;
    size_t data_bytes;
    absl::StatusCode code;
    const char* why;
  };
  const auto code_invalid = absl::StatusCode::kInvalidArgument;
  const auto code_loss = absl::StatusCode::kDataLoss;
  const Case cases[] = {
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]})", 8,
       code_invalid, "does not parse"},
      {R"([1,2])", 0, code_invalid, "not an object"},
      {R"({"a":{"dtype":"F8_E4M3","shape":[2],"data_offsets":[0,2]}})", 2,
       code_invalid, "tensor \"a\": unsupported dtype \"F8_E4M3\""},
      {R"({"a":{"shape":[2],"data_offsets":[0,8]}})", 8, code_invalid,
       "tensor \"a\": \"dtype\" missing"},
      {R"({"a":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", 8,
       code_invalid, "non-negative"},
      {R"({"a":{"dtype":"F32","shape":[2.5],"data_offsets":[0,8]}})", 8,
       code_invalid, "non-negative"},
      {R"({"a":{"dtype":"F32","shape":2,"data_offsets":[0,8]}})", 8,
       code_invalid, "\"shape\" missing or not an array"},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0]}})", 8,
       code_invalid, "[begin, end]"},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[8,0]}})", 8,
       code_invalid, "end before begin"},
      {R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8,
       code_loss,
       "tensor \"a\": data_offsets [0, 8] hold 8 bytes but float32 "
       "shape [3] needs 12"},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 4,
       code_loss, "run past the data buffer"},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
       R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
       12, code_invalid, "tensor \"b\": data_offsets [4, 12] overlap"},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
       R"("b":{"dtype":"F32","shape":[1],"data_offsets":[12,16]}})",
       16, code_invalid, "tensor \"b\": data_offsets [12, 16] leave a gap"},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 12,
       code_loss, "cover 8 bytes but the data buffer has 12"},
      {R"({"__metadata__":[1],"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})",
       4, code_invalid, "__metadata__"},
      {R"({"a":{"dtype":"F32","shape":[4611686018427387904,4],"data_offsets":[0,4]}})",
       4, code_invalid, "too many elements"},
  };
  transeg::testing::ScopedTempDir dir;
  const auto path = dir.path() / "bad.safetensors";
  for (const Case& c : cases) {
    SCOPED_TRACE(c.header);
    WriteBytes(path, Build(c.header, c.data_bytes));
    absl::StatusOr<TensorMap> tensors = ReadSafetensors(path);
    EXPECT_EQ(tensors.status().code(), c.code) << tensors.status();
    EXPECT_THAT(tensors.status().message(), HasSubstr(c.why));
    EXPECT_THAT(tensors.status().message(), HasSubstr("bad.safetensors"));
  }
  // A header length beyond the file, and beyond the 100 MB limit.
  std::string bytes = Build("{}", 0);
  bytes[0] = 100;
  WriteBytes(path, bytes);
  EXPECT_EQ(ReadSafetensors(path).status().code(), code_loss);
  bytes[7] = 1;
  WriteBytes(path, bytes);
  EXPECT_EQ(ReadSafetensors(path).status().code(), code_loss);
  EXPECT_EQ(ReadSafetensors(dir.path() / "none").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(SafetensorsTest, EveryTruncationIsAnError) {
  const std::string bytes = FileBytes(Fixture("model.safetensors"));
  transeg::testing::ScopedTempDir dir;
  const auto path = dir.path() / "cut.safetensors";
  for (size_t n : testing::TruncationLengths(bytes.size())) {
    WriteBytes(path, bytes.substr(0, n));
    absl::StatusOr<TensorMap> tensors = ReadSafetensors(path);
    EXPECT_FALSE(tensors.ok()) << "cut at " << n;
  }
}

TEST(SafetensorsTest, EveryFlippedHeaderByteIsAnError) {
  const std::string bytes = FileBytes(Fixture("model.safetensors"));
  uint64_t header_len;
  std::memcpy(&header_len, bytes.data(), 8);
  transeg::testing::ScopedTempDir dir;
  const auto path = dir.path() / "flipped.safetensors";
  for (size_t at = 0; at < 8 + header_len; ++at) {
    std::string flipped = bytes;
    flipped[at] = static_cast<char>(flipped[at] ^ 0xFF);
    WriteBytes(path, flipped);
    EXPECT_FALSE(ReadSafetensors(path).ok()) << "byte " << at;
  }
}

}  // namespace
}  // namespace transeg::io
