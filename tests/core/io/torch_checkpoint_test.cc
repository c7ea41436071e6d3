#include "core/io/torch_checkpoint.h"

#include <set>
#include <string>
#include <vector>

#include "core/io/pickle.h"
#include "core/io/zip_archive.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/io/corrupt_files.h"
#include "tests/testing/sample_data.h"

namespace transeg::io {
namespace {

using ::testing::ElementsAreArray;
using testing::FileBytes;
using testing::Fixture;
using testing::FixtureValue;
using testing::FixtureValues;
using ::testing::HasSubstr;
using testing::WriteBytes;

// make_fixtures.py's vit_like(prefix, offset): name -> shape.
const std::vector<std::pair<std::string, std::vector<int64_t>>> kVitLike = {
    {"cls_token", {1, 1, 4}},
    {"pos_embed", {1, 5, 4}},
    {"patch_embed.proj.weight", {4, 3, 2, 2}},
    {"blocks.0.attn.qkv.weight", {12, 4}},
    {"blocks.0.attn.qkv.bias", {12}},
    {"norm.weight", {4}},
};

void ExpectTensor(const TensorMap& tensors, const std::string& name,
                  const std::vector<int64_t>& shape, float offset) {
  SCOPED_TRACE(name);
  ASSERT_EQ(tensors.count(name), 1u);
  const Tensor& tensor = tensors.at(name);
  EXPECT_EQ(tensor.stored_dtype, DType::kF32);
  EXPECT_EQ(tensor.shape, shape);
  EXPECT_THAT(tensor.values,
              ElementsAreArray(FixtureValues(tensor.NumElements(), offset)));
}

std::set<std::string> Keys(const TensorMap& tensors) {
  std::set<std::string> keys;
  for (const auto& [name, tensor] : tensors) keys.insert(name);
  return keys;
}

void ExpectStateDict(const TensorMap& tensors) {
  EXPECT_EQ(tensors.size(), 2 + kVitLike.size());
  ExpectTensor(tensors, "weight", {3, 4}, 0.0f);
  ExpectTensor(tensors, "bias", {3}, 2.0f);
  for (const auto& [name, shape] : kVitLike) {
    ExpectTensor(tensors, name, shape, 0.0f);
  }
}

TEST(TorchCheckpointTest, ReadsABareStateDict) {
  absl::StatusOr<TensorMap> tensors =
      ReadTorchCheckpoint(Fixture("state_dict.pth"));
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  ExpectStateDict(*tensors);
}

TEST(TorchCheckpointTest, ReadsZip64RecordsAndSkipsCrcOnRequest) {
  absl::StatusOr<TensorMap> tensors =
      ReadTorchCheckpoint(Fixture("state_dict_zip64.pth"));
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  ExpectStateDict(*tensors);
  TorchReadOptions no_crc;
  no_crc.verify_crc = false;
  tensors = ReadTorchCheckpoint(Fixture("state_dict.pth"), no_crc);
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  ExpectStateDict(*tensors);
}

TEST(TorchCheckpointTest, FullDinoCheckpointDefaultsToTheTeacher) {
  absl::StatusOr<TensorMap> teacher =
      ReadTorchCheckpoint(Fixture("dino_checkpoint.pth"));
  ASSERT_TRUE(teacher.ok()) << teacher.status();
  EXPECT_EQ(teacher->size(), kVitLike.size() + 1);
  for (const auto& [name, shape] : kVitLike) {
    ExpectTensor(*teacher, "backbone." + name, shape, 0.0f);
  }
  ExpectTensor(*teacher, "head.mlp.0.weight", {3, 4}, 0.0f);

  TorchReadOptions options;
  options.key = "student";
  absl::StatusOr<TensorMap> student =
      ReadTorchCheckpoint(Fixture("dino_checkpoint.pth"), options);
  ASSERT_TRUE(student.ok()) << student.status();
  EXPECT_EQ(student->size(), kVitLike.size() + 1);
  for (const auto& [name, shape] : kVitLike) {
    ExpectTensor(*student, "module.backbone." + name, shape, 1.0f);
  }

  options.key = "dino_loss";
  absl::StatusOr<TensorMap> loss =
      ReadTorchCheckpoint(Fixture("dino_checkpoint.pth"), options);
  ASSERT_TRUE(loss.ok()) << loss.status();
  EXPECT_EQ(Keys(*loss), std::set<std::string>{"center"});
}

TEST(TorchCheckpointTest, BadKeysAreClearErrors) {
  TorchReadOptions options;
  options.key = "nope";
  absl::StatusOr<TensorMap> tensors =
      ReadTorchCheckpoint(Fixture("dino_checkpoint.pth"), options);
  EXPECT_EQ(tensors.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(tensors.status().message(), HasSubstr("\"teacher\""));
  options.key = "epoch";
  EXPECT_EQ(ReadTorchCheckpoint(Fixture("dino_checkpoint.pth"), options)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  options.key = "optimizer";  // a dict, but its tensors are nested deeper
  tensors = ReadTorchCheckpoint(Fixture("dino_checkpoint.pth"), options);
  EXPECT_EQ(tensors.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(tensors.status().message(), HasSubstr("no tensors"));
}

TEST(TorchCheckpointTest, ConvertsEveryStorageDtype) {
  absl::StatusOr<TensorMap> tensors =
      ReadTorchCheckpoint(Fixture("dtypes.pth"));
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  struct Case {
    const char* name;
    DType dtype;
    float (*value)(int64_t);
  };
  const Case cases[] = {
      {"f32", DType::kF32, [](int64_t i) { return FixtureValue(i); }},
      {"f16", DType::kF16, [](int64_t i) { return FixtureValue(i); }},
      {"bf16", DType::kBF16, [](int64_t i) { return FixtureValue(i); }},
      {"f64", DType::kF64, [](int64_t i) { return FixtureValue(i); }},
      {"i64", DType::kI64, testing::FixtureInteger},
      {"i32", DType::kI32, testing::FixtureInteger},
      {"i16", DType::kI16, testing::FixtureInteger},
      {"i8", DType::kI8, testing::FixtureInteger},
      {"u8", DType::kU8, testing::FixtureByte},
      {"bool", DType::kBool, testing::FixtureBool},
      {"param", DType::kF32, [](int64_t i) { return FixtureValue(i, 3.0f); }},
  };
  EXPECT_EQ(tensors->size(), std::size(cases));
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    ASSERT_EQ(tensors->count(c.name), 1u);
    const Tensor& tensor = tensors->at(c.name);
    EXPECT_EQ(tensor.stored_dtype, c.dtype);
    EXPECT_EQ(tensor.shape, (std::vector<int64_t>{2, 3}));
    std::vector<float> expected;
    for (int64_t i = 0; i < 6; ++i) expected.push_back(c.value(i));
    EXPECT_THAT(tensor.values, ElementsAreArray(expected));
  }
}

TEST(TorchCheckpointTest, GathersStridedViews) {
  for (bool verify_crc : {true, false}) {
    SCOPED_TRACE(verify_crc);
    TorchReadOptions options;
    options.verify_crc = verify_crc;
    absl::StatusOr<TensorMap> tensors =
        ReadTorchCheckpoint(Fixture("views.pth"), options);
    ASSERT_TRUE(tensors.ok()) << tensors.status();
    // base = Value((4, 6)); base[r][c] = Value(6 r + c).
    const auto base = [](int64_t r, int64_t c) {
      return FixtureValue(6 * r + c);
    };
    std::vector<float> transposed, slice, every_other, expanded, half_t;
    for (int64_t c = 0; c < 6; ++c) {
      for (int64_t r = 0; r < 4; ++r) transposed.push_back(base(r, c));
    }
    for (int64_t r = 1; r < 3; ++r) {
      for (int64_t c = 2; c < 5; ++c) slice.push_back(base(r, c));
    }
    for (int64_t r = 0; r < 4; ++r) {
      for (int64_t c = 0; c < 6; c += 2) every_other.push_back(base(r, c));
      for (int64_t c = 0; c < 3; ++c) expanded.push_back(FixtureValue(c));
    }
    for (int64_t c = 0; c < 2; ++c) {
      for (int64_t r = 0; r < 3; ++r) half_t.push_back(FixtureValue(2 * r + c));
    }
    const auto expect = [&](const char* name, std::vector<int64_t> shape,
                            const std::vector<float>& values) {
      SCOPED_TRACE(name);
      ASSERT_EQ(tensors->count(name), 1u);
      EXPECT_EQ(tensors->at(name).shape, shape);
      EXPECT_THAT(tensors->at(name).values, ElementsAreArray(values));
    };
    expect("base", {4, 6}, FixtureValues(24));
    expect("transposed", {6, 4}, transposed);
    expect("slice", {2, 3}, slice);
    expect("every_other", {4, 3}, every_other);
    expect("expanded", {4, 3}, expanded);
    expect("scalar", {}, {2.5f});
    expect("empty", {0, 3}, {});
    expect("half_transposed", {2, 3}, half_t);
    EXPECT_EQ(tensors->at("half_transposed").stored_dtype, DType::kF16);
  }
}

TEST(TorchCheckpointTest, UnsupportedContainersAreUnimplemented) {
  absl::StatusOr<TensorMap> deflated =
      ReadTorchCheckpoint(Fixture("state_dict_deflated.pth"));
  EXPECT_EQ(deflated.status().code(), absl::StatusCode::kUnimplemented);
  EXPECT_THAT(deflated.status().message(), HasSubstr("compressed"));
  absl::StatusOr<TensorMap> legacy = ReadTorchCheckpoint(Fixture("legacy.pth"));
  EXPECT_EQ(legacy.status().code(), absl::StatusCode::kUnimplemented);
  EXPECT_THAT(legacy.status().message(), HasSubstr("legacy"));
  EXPECT_EQ(ReadTorchCheckpoint(Fixture("model.safetensors")).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadTorchCheckpoint(Fixture("missing.pth")).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(TorchCheckpointTest, BrokenStoragesNameTheTensor) {
  absl::StatusOr<TensorMap> missing =
      ReadTorchCheckpoint(Fixture("state_dict_missing_storage.pth"));
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("tensor \"bias\""));
  EXPECT_THAT(missing.status().message(), HasSubstr("state_dict/data/1"));
  absl::StatusOr<TensorMap> short_storage =
      ReadTorchCheckpoint(Fixture("state_dict_short_storage.pth"));
  EXPECT_EQ(short_storage.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(short_storage.status().message(), HasSubstr("tensor \"bias\""));
  EXPECT_THAT(short_storage.status().message(), HasSubstr("8 bytes"));
}

// make_fixtures.py's write_crafted_archives(): tensor records written by
// hand over one storage of Value(12).
TEST(TorchCheckpointTest, CraftedViewsOfOneStorage) {
  absl::StatusOr<TensorMap> tensors =
      ReadTorchCheckpoint(Fixture("crafted_ok.pth"));
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  std::vector<float> column_major;
  for (int64_t r = 0; r < 3; ++r) {
    for (int64_t c = 0; c < 4; ++c)
      column_major.push_back(FixtureValue(r + 3 * c));
  }
  EXPECT_THAT(tensors->at("column_major").values,
              ElementsAreArray(column_major));
  EXPECT_THAT(tensors->at("window").values,
              ElementsAreArray({FixtureValue(5), FixtureValue(6),
                                FixtureValue(9), FixtureValue(10)}));
}

TEST(TorchCheckpointTest, InconsistentTensorRecordsNameTheTensor) {
  struct Case {
    const char* tensor;
    absl::StatusCode code;
    const char* why;
  };
  const Case cases[] = {
      {"past_end", absl::StatusCode::kDataLoss, "reaches past its storage"},
      {"overflow", absl::StatusCode::kDataLoss, "reaches past its storage"},
      {"numel_mismatch", absl::StatusCode::kDataLoss, "48 bytes"},
      {"negative_stride", absl::StatusCode::kInvalidArgument, "negative"},
      {"rank_mismatch", absl::StatusCode::kInvalidArgument, "2 dimensions"},
      {"complex", absl::StatusCode::kInvalidArgument, "ComplexFloatStorage"},
      {"not_an_int", absl::StatusCode::kInvalidArgument, "not an integer"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.tensor);
    absl::StatusOr<TensorMap> tensors = ReadTorchCheckpoint(
        Fixture(std::string("crafted_") + c.tensor + ".pth"));
    EXPECT_EQ(tensors.status().code(), c.code) << tensors.status();
    EXPECT_THAT(tensors.status().message(),
                HasSubstr(std::string("tensor \"") + c.tensor + "\""));
    EXPECT_THAT(tensors.status().message(), HasSubstr(c.why));
  }
  absl::StatusOr<TensorMap> big_endian =
      ReadTorchCheckpoint(Fixture("crafted_big_endian.pth"));
  EXPECT_EQ(big_endian.status().code(), absl::StatusCode::kUnimplemented);
  EXPECT_THAT(big_endian.status().message(), HasSubstr("big"));
}

TEST(TorchCheckpointTest, EveryTruncationIsDataLoss) {
  const std::string bytes = FileBytes(Fixture("state_dict.pth"));
  transeg::testing::ScopedTempDir dir;
  const auto path = dir.path() / "cut.pth";
  for (size_t n : testing::TruncationLengths(bytes.size())) {
    WriteBytes(path, bytes.substr(0, n));
    absl::StatusOr<TensorMap> tensors = ReadTorchCheckpoint(path);
    ASSERT_FALSE(tensors.ok()) << "cut at " << n;
    if (n >= 2) {
      EXPECT_EQ(tensors.status().code(), absl::StatusCode::kDataLoss)
          << "cut at " << n << ": " << tensors.status();
    }
  }
}

TEST(TorchCheckpointTest, EveryFlippedPayloadByteIsAnError) {
  // With CRCs checked, a flip anywhere in data.pkl or a storage is caught;
  // flips elsewhere (headers, padding) must not crash.
  const std::string bytes = FileBytes(Fixture("state_dict.pth"));
  absl::StatusOr<std::unique_ptr<ZipArchive>> zip =
      ZipArchive::Open(Fixture("state_dict.pth"));
  ASSERT_TRUE(zip.ok()) << zip.status();
  std::vector<std::pair<uint64_t, uint64_t>> payloads;
  for (const auto& [name, entry] : (*zip)->entries()) {
    absl::StatusOr<uint64_t> offset = (*zip)->DataOffset(name);
    ASSERT_TRUE(offset.ok()) << offset.status();
    if (name.find("/data") != std::string::npos) {
      payloads.emplace_back(*offset, *offset + entry.size);
    }
  }
  ASSERT_EQ(payloads.size(), 9u);  // data.pkl and 8 storages
  transeg::testing::ScopedTempDir dir;
  const auto path = dir.path() / "flipped.pth";
  int payload_bytes = 0;
  for (size_t at = 0; at < bytes.size(); ++at) {
    std::string flipped = bytes;
    flipped[at] = static_cast<char>(flipped[at] ^ 0xFF);
    WriteBytes(path, flipped);
    absl::StatusOr<TensorMap> tensors = ReadTorchCheckpoint(path);
    for (const auto& [begin, end] : payloads) {
      if (at >= begin && at < end) {
        ++payload_bytes;
        EXPECT_FALSE(tensors.ok()) << "byte " << at;
      }
    }
  }
  EXPECT_GT(payload_bytes, 500);
}

TEST(PickleTest, MutatedPicklesNeverCrash) {
  absl::StatusOr<std::unique_ptr<ZipArchive>> zip =
      ZipArchive::Open(Fixture("dino_checkpoint.pth"));
  ASSERT_TRUE(zip.ok()) << zip.status();
  absl::StatusOr<std::string> pickle =
      (*zip)->ReadEntryString("dino_checkpoint/data.pkl");
  ASSERT_TRUE(pickle.ok()) << pickle.status();
  absl::StatusOr<std::unique_ptr<PickleGraph>> graph = ParsePickle(*pickle);
  ASSERT_TRUE(graph.ok()) << graph.status();
  const PickleValue& top = (*graph)->root();
  ASSERT_EQ(top.kind, PickleValue::Kind::kDict);
  // Opaque values survive: argparse.Namespace with its state, ints, None.
  const PickleValue* args = top.Find("args");
  ASSERT_NE(args, nullptr);
  EXPECT_TRUE(args->IsGlobal("argparse", "Namespace"));
  ASSERT_NE(args->state, nullptr);
  const PickleValue* patch = args->state->Find("patch_size");
  ASSERT_NE(patch, nullptr);
  EXPECT_EQ(patch->int_value, 8);
  EXPECT_EQ(args->state->Find("negative")->int_value, -123456789);
  EXPECT_EQ(args->state->Find("big")->kind, PickleValue::Kind::kBigInt);
  EXPECT_DOUBLE_EQ(args->state->Find("lr")->float_value, 0.0005);
  EXPECT_EQ(top.Find("epoch")->int_value, 100);
  EXPECT_EQ(top.Find("fp16_scaler")->kind, PickleValue::Kind::kNone);

  for (size_t n = 0; n < pickle->size(); ++n) {
    EXPECT_FALSE(ParsePickle(pickle->substr(0, n)).ok()) << "cut at " << n;
  }
  for (size_t at = 0; at < pickle->size(); ++at) {
    for (uint8_t mask : {0xFF, 0x01, 0x80}) {
      std::string flipped = *pickle;
      flipped[at] = static_cast<char>(flipped[at] ^ mask);
      (void)ParsePickle(flipped);  // any status; must not crash
    }
  }
}

}  // namespace
}  // namespace transeg::io
