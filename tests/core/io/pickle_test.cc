#include "core/io/pickle.h"

#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/io/corrupt_files.h"

namespace transeg::io {
namespace {

using ::testing::HasSubstr;
using Kind = PickleValue::Kind;

int64_t IntAt(const PickleValue& dict, const std::string& key) {
  const PickleValue* value = dict.Find(key);
  EXPECT_NE(value, nullptr) << key;
  if (value == nullptr) return 0;
  EXPECT_EQ(value->kind, Kind::kInt) << key;
  return value->int_value;
}

// make_fixtures.py's write_pickles(), pickled by CPython 3.11.
TEST(PickleTest, DecodesWhatCPythonWrites) {
  for (int protocol : {2, 4, 5}) {
    SCOPED_TRACE(protocol);
    const std::string bytes = testing::FileBytes(
        testing::Fixture("protocol" + std::to_string(protocol) + ".pkl"));
    absl::StatusOr<std::unique_ptr<PickleGraph>> graph = ParsePickle(bytes);
    ASSERT_TRUE(graph.ok()) << graph.status();
    const PickleValue& top = (*graph)->root();
    ASSERT_EQ(top.kind, Kind::kDict);
    EXPECT_EQ(top.entries.size(), 21u);
    EXPECT_EQ(IntAt(top, "int"), 1);
    EXPECT_EQ(IntAt(top, "neg"), -5);
    EXPECT_EQ(IntAt(top, "i16"), 40000);
    EXPECT_EQ(IntAt(top, "i32"), -2147483648LL);
    EXPECT_EQ(IntAt(top, "long"), -(int64_t{1} << 40));
    EXPECT_EQ(top.Find("huge")->kind, Kind::kBigInt);
    EXPECT_EQ(top.Find("huge")->text, std::string("\0\0\0\0\0\0\0\0\x40", 9));
    EXPECT_EQ(top.Find("float")->float_value, 1.5);
    EXPECT_EQ(top.Find("str")->text, "h\xc3\xa9llo");
    if (protocol >= 3) {
      EXPECT_EQ(top.Find("bytes")->kind, Kind::kBytes);
      EXPECT_EQ(top.Find("bytes")->text, "xy");
    } else {  // protocol 2 pickles bytes as _codecs.encode(str, 'latin1')
      EXPECT_TRUE(top.Find("bytes")->IsGlobal("_codecs", "encode"));
    }
    const PickleValue* tuple = top.Find("tuple");
    ASSERT_EQ(tuple->kind, Kind::kTuple);
    ASSERT_EQ(tuple->items.size(), 4u);
    EXPECT_EQ(tuple->items[3]->int_value, 4);
    EXPECT_EQ(top.Find("pair")->items.size(), 2u);
    const PickleValue* nested = top.Find("nested");
    ASSERT_EQ(nested->kind, Kind::kList);
    ASSERT_EQ(nested->items.size(), 2u);
    EXPECT_EQ(nested->items[1]->kind, Kind::kList);
    EXPECT_EQ(nested->items[1]->items[0]->int_value, 2);
    if (protocol >= 4) {
      EXPECT_EQ(top.Find("set")->kind, Kind::kList);
      EXPECT_EQ(top.Find("set")->items[0]->int_value, 1);
      EXPECT_EQ(top.Find("frozen")->kind, Kind::kList);
    } else {
      // Protocols below 3 spell the builtins module the Python 2 way.
      EXPECT_TRUE(top.Find("set")->IsGlobal("__builtin__", "set"));
    }
    const PickleValue* ordered = top.Find("ordered");
    ASSERT_EQ(ordered->kind, Kind::kDict);
    EXPECT_EQ(IntAt(*ordered, "x"), 1);
    EXPECT_EQ(IntAt(*ordered, "y"), 2);
    const PickleValue* ns = top.Find("namespace");
    EXPECT_TRUE(ns->IsGlobal("argparse", "Namespace"));
    ASSERT_NE(ns->state, nullptr);
    EXPECT_EQ(IntAt(*ns->state, "x"), 1);
    EXPECT_EQ(top.Find("none")->kind, Kind::kNone);
    EXPECT_TRUE(top.Find("true")->bool_value);
    EXPECT_EQ(top.Find("false")->kind, Kind::kBool);
    EXPECT_FALSE(top.Find("false")->bool_value);
    // The memo makes both keys point at one list.
    EXPECT_EQ(top.Find("shared_a"), top.Find("shared_b"));
    EXPECT_EQ(top.Find("missing"), nullptr);
  }
}

TEST(PickleTest, HandWrittenOpcodes) {
  struct Case {
    std::string bytes;
    int64_t value;
  };
  const Case ints[] = {
      {std::string("\x8a\x00.", 3), 0},
      {std::string("\x8a\x01\xff.", 4), -1},
      {std::string("\x8a\x02\x00\x80.", 5), -32768},
      {std::string("\x8a\x02\xff\x7f.", 5), 32767},
      {std::string("J\xfe\xff\xff\xff.", 6), -2},
      {std::string("I42\n.", 5), 42},
      {std::string("K\x07q\x03\x30h\x03.", 8), 7},  // BINPUT, POP, BINGET
  };
  for (const Case& c : ints) {
    absl::StatusOr<std::unique_ptr<PickleGraph>> graph = ParsePickle(c.bytes);
    ASSERT_TRUE(graph.ok()) << graph.status();
    EXPECT_EQ((*graph)->root().int_value, c.value);
  }
  absl::StatusOr<std::unique_ptr<PickleGraph>> flt =
      ParsePickle(std::string("G?\xf8\x00\x00\x00\x00\x00\x00.", 10));
  ASSERT_TRUE(flt.ok()) << flt.status();
  EXPECT_EQ((*flt)->root().float_value, 1.5);
  // OrderedDict([(1, 2)]) built from its argument.
  absl::StatusOr<std::unique_ptr<PickleGraph>> od = ParsePickle(
      std::string("ccollections\nOrderedDict\n]K\x01K\x02\x86\x61\x85R.", 35));
  ASSERT_TRUE(od.ok()) << od.status();
  ASSERT_EQ((*od)->root().kind, Kind::kDict);
  ASSERT_EQ((*od)->root().entries.size(), 1u);
  EXPECT_EQ((*od)->root().entries[0].second->int_value, 2);
}

TEST(PickleTest, BadStreamsAreErrors) {
  struct Case {
    std::string bytes;
    absl::StatusCode code;
    const char* why;
  };
  const auto loss = absl::StatusCode::kDataLoss;
  const Case cases[] = {
      {"", loss, "no STOP"},
      {std::string("\x80\x02", 2), loss, "no STOP"},
      {std::string("\x80\x02.", 3), loss, "stack underflow"},
      {std::string("\x80\x09N.", 4), loss, "unknown protocol"},
      {std::string("\xff.", 2), loss, "unknown opcode"},
      {std::string("h\x05.", 3), loss, "memo index 5"},
      {std::string("]K\x01K\x02s.", 7), loss, "not a dict"},
      {std::string("}K\x01\x61.", 5), loss, "not a list"},
      {std::string("t.", 2), loss, "no MARK"},
      {std::string("(N\x86.", 4), loss, "stack underflow"},
      {std::string("X\xff\xff\xff\x7f", 5), loss, "truncated"},
      {std::string("\x8d\xff\xff\xff\xff\xff\xff\xff\xff", 9), loss,
       "truncated"},
      {std::string("NN}u.", 5), loss, "no MARK"},
      {std::string("}(Nu.", 5), loss, "odd number"},
      {std::string("NNR.", 4), loss, "not a tuple"},
      {"P1\n.", absl::StatusCode::kUnimplemented, "outside the supported"},
      {std::string("\x82\x01.", 3), absl::StatusCode::kUnimplemented,
       "outside the supported"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.why);
    absl::StatusOr<std::unique_ptr<PickleGraph>> graph = ParsePickle(c.bytes);
    EXPECT_EQ(graph.status().code(), c.code) << graph.status();
    EXPECT_THAT(graph.status().message(), HasSubstr(c.why));
  }
}

}  // namespace
}  // namespace transeg::io
