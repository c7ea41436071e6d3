// File: core/io/pickle.h
//
// A minimal, safe Python pickle decoder (protocols 0-5, the opcodes torch.save
// and numpy-free Python objects use). Nothing is executed: a global becomes a
// (module, name) value and REDUCE / NEWOBJ / BUILD build an opaque Object that
// records the callable, its arguments and its state, so callers interpret only
// what they recognise (core/io/torch_checkpoint.cc: tensors) and ignore the
// rest (argparse.Namespace, optimizer state, ...). collections.OrderedDict()
// is built as a plain Dict. Opcode subset: docs/model-formats.md.
#ifndef TRANSEG_CORE_IO_PICKLE_H_
#define TRANSEG_CORE_IO_PICKLE_H_

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace transeg::io {

struct PickleValue;
// Values point at each other (the memo lets a container hold one object
// twice, or itself); a PickleGraph owns them all.
using PickleRef = PickleValue*;

struct PickleValue {
  enum class Kind {
    kNone,
    kBool,
    kInt,     // fits int64
    kBigInt,  // LONG1/LONG4 wider than 64 bits; raw bytes in `text`
    kFloat,
    kString,  // UTF-8 (str)
    kBytes,
    kTuple,
    kList,  // also sets and frozensets
    kDict,
    kGlobal,  // `text` = module, `name` = qualified name
    kObject,  // callable(*items) then BUILD(state); may hold SETITEMS/APPENDS
    kPersistentId,  // BINPERSID; items[0] is the persistent id
  };

  Kind kind = Kind::kNone;
  bool bool_value = false;
  int64_t int_value = 0;
  double float_value = 0.0;
  // String/bytes payload; module for kGlobal.
  std::string text;
  // Name for kGlobal.
  std::string name;
  // Tuple/list elements; constructor arguments for kObject; the id for
  // kPersistentId.
  std::vector<PickleRef> items;
  // Dict entries in insertion order (also SETITEMS applied to a kObject).
  std::vector<std::pair<PickleRef, PickleRef>> entries;
  // kObject: the callable (usually a kGlobal).
  PickleRef callable;
  // kObject and kDict: the argument of BUILD, or null.
  PickleRef state;

  // True for a kGlobal (or a kObject whose callable is one) named
  // `module`.`global_name`.
  bool IsGlobal(const char* module, const char* global_name) const;
  // For kDict: the value of string key `key`, or null.
  PickleRef Find(const std::string& key) const;
};

// The values one pickle decodes to, owned together (so cycles and deep
// nesting cost no recursion and leak nothing). Immutable after ParsePickle;
// thread-compatible.
class PickleGraph {
 public:
  // The object the pickle's STOP returned.
  const PickleValue& root() const { return *root_; }

 private:
  friend absl::StatusOr<std::unique_ptr<PickleGraph>> ParsePickle(
      const std::string& bytes);
  std::deque<PickleValue> values_;
  PickleRef root_ = nullptr;
};

// Decodes one pickle from `bytes` up to its STOP opcode.
// Errors: DATA_LOSS when the stream is truncated or malformed (stack
// underflow, a MARK missing, a bad memo index, an unknown opcode byte,
// containers of the wrong kind); UNIMPLEMENTED for valid opcodes outside the
// subset (EXT1/2/4, INST, OBJ, PERSID text ids). Messages give the byte offset
// and opcode.
absl::StatusOr<std::unique_ptr<PickleGraph>> ParsePickle(
    const std::string& bytes);

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_PICKLE_H_
