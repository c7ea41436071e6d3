#include "core/io/pickle.h"

#include <bit>
#include <cstring>
#include <string_view>
#include <unordered_map>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/util/status_macros.h"

namespace transeg::io {

bool PickleValue::IsGlobal(const char* module, const char* global_name) const {
  if (kind == Kind::kObject && callable != nullptr) {
    return callable->IsGlobal(module, global_name);
  }
  return kind == Kind::kGlobal && text == module && name == global_name;
}

PickleRef PickleValue::Find(const std::string& key) const {
  for (const auto& [k, v] : entries) {
    if (k != nullptr && k->kind == Kind::kString && k->text == key) return v;
  }
  return nullptr;
}

namespace {

using Kind = PickleValue::Kind;

// The pickle virtual machine of Python's pickle.py (_Unpickler), restricted to
// building values: the stack, the mark stack and the memo.
class Unpickler {
 public:
  Unpickler(std::string_view bytes, std::deque<PickleValue>* arena)
      : bytes_(bytes), arena_(arena) {}

  absl::StatusOr<PickleRef> Run() {
    while (true) {
      if (pos_ >= bytes_.size()) {
        return absl::DataLossError(absl::StrCat("pickle truncated at byte ",
                                                pos_, " (no STOP opcode)"));
      }
      op_pos_ = pos_;
      op_ = static_cast<uint8_t>(bytes_[pos_++]);
      if (op_ == '.') {  // STOP
        TRANSEG_ASSIGN_OR_RETURN(PickleRef result, Pop());
        return result;
      }
      TRANSEG_RETURN_IF_ERROR(Step());
    }
  }

 private:
  PickleRef Make(Kind kind) {
    PickleValue& value = arena_->emplace_back();
    value.kind = kind;
    return &value;
  }

  absl::Status Error(const std::string& why) const {
    return absl::DataLossError(absl::StrFormat(
        "malformed pickle at byte %d (opcode 0x%02x): %s", op_pos_, op_, why));
  }

  absl::StatusOr<std::string_view> Take(uint64_t n) {
    if (n > bytes_.size() - pos_) {
      return absl::DataLossError(absl::StrFormat(
          "pickle truncated at byte %d (opcode 0x%02x needs %d more bytes)",
          op_pos_, op_, n));
    }
    std::string_view out = bytes_.substr(pos_, n);
    pos_ += n;
    return out;
  }
  absl::StatusOr<uint64_t> TakeUnsigned(int n) {
    TRANSEG_ASSIGN_OR_RETURN(std::string_view b, Take(n));
    uint64_t value = 0;
    for (int i = n; i-- > 0;) value = (value << 8) | static_cast<uint8_t>(b[i]);
    return value;
  }
  absl::StatusOr<std::string_view> TakeLine() {
    const size_t end = bytes_.find('\n', pos_);
    if (end == std::string_view::npos) {
      return absl::DataLossError(absl::StrFormat(
          "pickle truncated at byte %d (opcode 0x%02x needs a line)", op_pos_,
          op_));
    }
    std::string_view line = bytes_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return line;
  }

  absl::StatusOr<PickleRef> Pop() {
    if (stack_.size() <= Floor()) return Error("stack underflow");
    PickleRef top = std::move(stack_.back());
    stack_.pop_back();
    return top;
  }
  absl::StatusOr<PickleRef> Top() {
    if (stack_.size() <= Floor()) return Error("stack underflow");
    return stack_.back();
  }
  // Items above the innermost MARK are the only ones an opcode may pop.
  size_t Floor() const { return marks_.empty() ? 0 : marks_.back(); }
  // Pops everything down to the innermost MARK (and the mark).
  absl::StatusOr<std::vector<PickleRef>> PopMark() {
    if (marks_.empty()) return Error("no MARK on the stack");
    const size_t mark = marks_.back();
    marks_.pop_back();
    std::vector<PickleRef> items(stack_.begin() + mark, stack_.end());
    stack_.resize(mark);
    return items;
  }
  void Push(PickleRef value) { stack_.push_back(std::move(value)); }
  void PushInt(int64_t v) {
    PickleRef value = Make(Kind::kInt);
    value->int_value = v;
    Push(std::move(value));
  }
  void PushText(Kind kind, std::string_view text) {
    PickleRef value = Make(kind);
    value->text = std::string(text);
    Push(std::move(value));
  }
  void PushTuple(std::vector<PickleRef> items) {
    PickleRef value = Make(Kind::kTuple);
    value->items = std::move(items);
    Push(std::move(value));
  }
  absl::Status PushTupleOf(size_t n) {
    if (stack_.size() < Floor() + n) return Error("stack underflow");
    std::vector<PickleRef> items(stack_.end() - n, stack_.end());
    stack_.resize(stack_.size() - n);
    PushTuple(std::move(items));
    return absl::OkStatus();
  }
  absl::Status PushSized(Kind kind, int length_bytes) {
    TRANSEG_ASSIGN_OR_RETURN(const uint64_t n, TakeUnsigned(length_bytes));
    TRANSEG_ASSIGN_OR_RETURN(std::string_view text, Take(n));
    PushText(kind, text);
    return absl::OkStatus();
  }
  absl::Status Put(uint64_t index) {
    TRANSEG_ASSIGN_OR_RETURN(memo_[index], Top());
    return absl::OkStatus();
  }
  absl::Status Get(uint64_t index) {
    const auto it = memo_.find(index);
    if (it == memo_.end()) {
      return Error(absl::StrCat("memo index ", index, " was never stored"));
    }
    Push(it->second);
    return absl::OkStatus();
  }
  absl::Status SetItems(std::vector<PickleRef> items) {
    if (items.size() % 2 != 0) return Error("odd number of key/value items");
    TRANSEG_ASSIGN_OR_RETURN(PickleRef target, Top());
    if (target->kind != Kind::kDict && target->kind != Kind::kObject) {
      return Error("SETITEM(S) on a value that is not a dict");
    }
    for (size_t i = 0; i < items.size(); i += 2) {
      target->entries.emplace_back(std::move(items[i]),
                                   std::move(items[i + 1]));
    }
    return absl::OkStatus();
  }
  absl::Status Append(std::vector<PickleRef> items) {
    TRANSEG_ASSIGN_OR_RETURN(PickleRef target, Top());
    if (target->kind == Kind::kList) {
      for (PickleRef& item : items) target->items.push_back(std::move(item));
      return absl::OkStatus();
    }
    // Opaque list-like objects (callable(...).extend(items)): their contents
    // are not needed, so they are dropped rather than rejected.
    if (target->kind == Kind::kObject) return absl::OkStatus();
    return Error("APPEND(S) on a value that is not a list");
  }
  // callable(*args): collections.OrderedDict() and OrderedDict(pairs)
  // become a Dict, everything else an opaque Object.
  absl::Status PushCall(PickleRef callable, std::vector<PickleRef> args) {
    if (callable->IsGlobal("collections", "OrderedDict") &&
        (args.empty() || IsPairSequence(args[0])) && args.size() <= 1) {
      PickleRef dict = Make(Kind::kDict);
      if (!args.empty()) {
        for (PickleRef pair : args[0]->items) {
          dict->entries.emplace_back(pair->items[0], pair->items[1]);
        }
      }
      Push(dict);
      return absl::OkStatus();
    }
    PickleRef object = Make(Kind::kObject);
    object->callable = std::move(callable);
    object->items = std::move(args);
    Push(std::move(object));
    return absl::OkStatus();
  }
  static bool IsPairSequence(PickleRef value) {
    if (value->kind != Kind::kList && value->kind != Kind::kTuple) return false;
    for (PickleRef pair : value->items) {
      if (pair->kind != Kind::kTuple || pair->items.size() != 2) return false;
    }
    return true;
  }
  absl::StatusOr<std::vector<PickleRef>> TupleItems(const PickleRef& value) {
    if (value->kind != Kind::kTuple) return Error("arguments are not a tuple");
    return value->items;
  }

  absl::Status Step() {
    switch (op_) {
      case 0x80: {  // PROTO
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t version, TakeUnsigned(1));
        if (version > 5) {
          return Error(absl::StrCat("unknown protocol ", version));
        }
        return absl::OkStatus();
      }
      case 0x95:  // FRAME: a length hint only
        return Take(8).status();
      case '(':  // MARK
        marks_.push_back(stack_.size());
        return absl::OkStatus();
      case '0':  // POP
        return Pop().status();
      case '1':  // POP_MARK
        return PopMark().status();
      case '2': {  // DUP
        TRANSEG_ASSIGN_OR_RETURN(PickleRef top, Top());
        Push(std::move(top));
        return absl::OkStatus();
      }
      case 'N':
        Push(Make(Kind::kNone));
        return absl::OkStatus();
      case 0x88:    // NEWTRUE
      case 0x89: {  // NEWFALSE
        PickleRef value = Make(Kind::kBool);
        value->bool_value = op_ == 0x88;
        Push(std::move(value));
        return absl::OkStatus();
      }
      case 'J': {  // BININT: signed 32-bit
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t v, TakeUnsigned(4));
        PushInt(static_cast<int32_t>(static_cast<uint32_t>(v)));
        return absl::OkStatus();
      }
      case 'K': {  // BININT1
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t v, TakeUnsigned(1));
        PushInt(static_cast<int64_t>(v));
        return absl::OkStatus();
      }
      case 'M': {  // BININT2
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t v, TakeUnsigned(2));
        PushInt(static_cast<int64_t>(v));
        return absl::OkStatus();
      }
      case 'I': {  // INT (protocol 0 text; "01"/"00" are True/False)
        TRANSEG_ASSIGN_OR_RETURN(std::string_view line, TakeLine());
        int64_t v;
        if (!absl::SimpleAtoi(absl::string_view(line.data(), line.size()),
                              &v)) {
          return Error("INT is not a decimal integer");
        }
        PushInt(v);
        return absl::OkStatus();
      }
      case 0x8a:    // LONG1
      case 0x8b: {  // LONG4
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t n,
                                 TakeUnsigned(op_ == 0x8a ? 1 : 4));
        TRANSEG_ASSIGN_OR_RETURN(std::string_view b, Take(n));
        if (n > 8) {
          PushText(Kind::kBigInt, b);
          return absl::OkStatus();
        }
        // Little-endian two's complement of n bytes, sign-extended.
        uint64_t v = 0;
        for (size_t i = n; i-- > 0;) v = (v << 8) | static_cast<uint8_t>(b[i]);
        if (n > 0 && n < 8 && (static_cast<uint8_t>(b[n - 1]) & 0x80)) {
          v |= ~uint64_t{0} << (8 * n);
        }
        PushInt(static_cast<int64_t>(v));
        return absl::OkStatus();
      }
      case 'G': {  // BINFLOAT: big-endian IEEE double
        TRANSEG_ASSIGN_OR_RETURN(std::string_view b, Take(8));
        uint64_t bits = 0;
        for (char c : b) bits = (bits << 8) | static_cast<uint8_t>(c);
        PickleRef value = Make(Kind::kFloat);
        value->float_value = std::bit_cast<double>(bits);
        Push(std::move(value));
        return absl::OkStatus();
      }
      case 'X':  // BINUNICODE
        return PushSized(Kind::kString, 4);
      case 0x8c:  // SHORT_BINUNICODE
        return PushSized(Kind::kString, 1);
      case 0x8d:  // BINUNICODE8
        return PushSized(Kind::kString, 8);
      case 'U':  // SHORT_BINSTRING (Python 2 str)
        return PushSized(Kind::kString, 1);
      case 'T':  // BINSTRING
        return PushSized(Kind::kString, 4);
      case 'C':  // SHORT_BINBYTES
        return PushSized(Kind::kBytes, 1);
      case 'B':  // BINBYTES
        return PushSized(Kind::kBytes, 4);
      case 0x8e:  // BINBYTES8
      case 0x96:  // BYTEARRAY8
        return PushSized(Kind::kBytes, 8);
      case ')':  // EMPTY_TUPLE
        PushTuple({});
        return absl::OkStatus();
      case 0x85:  // TUPLE1
        return PushTupleOf(1);
      case 0x86:  // TUPLE2
        return PushTupleOf(2);
      case 0x87:  // TUPLE3
        return PushTupleOf(3);
      case 't': {  // TUPLE
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items, PopMark());
        PushTuple(std::move(items));
        return absl::OkStatus();
      }
      case ']':   // EMPTY_LIST
      case 0x8f:  // EMPTY_SET
        Push(Make(Kind::kList));
        return absl::OkStatus();
      case 'l':     // LIST
      case 0x91: {  // FROZENSET
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items, PopMark());
        PickleRef list = Make(Kind::kList);
        list->items = std::move(items);
        Push(std::move(list));
        return absl::OkStatus();
      }
      case 'a': {  // APPEND
        TRANSEG_ASSIGN_OR_RETURN(PickleRef item, Pop());
        return Append({std::move(item)});
      }
      case 'e':     // APPENDS
      case 0x90: {  // ADDITEMS
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items, PopMark());
        return Append(std::move(items));
      }
      case '}':  // EMPTY_DICT
        Push(Make(Kind::kDict));
        return absl::OkStatus();
      case 'd': {  // DICT
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items, PopMark());
        Push(Make(Kind::kDict));
        return SetItems(std::move(items));
      }
      case 's': {  // SETITEM
        TRANSEG_ASSIGN_OR_RETURN(PickleRef value, Pop());
        TRANSEG_ASSIGN_OR_RETURN(PickleRef key, Pop());
        return SetItems({std::move(key), std::move(value)});
      }
      case 'u': {  // SETITEMS
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items, PopMark());
        return SetItems(std::move(items));
      }
      case 'q': {  // BINPUT
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t index, TakeUnsigned(1));
        return Put(index);
      }
      case 'r': {  // LONG_BINPUT
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t index, TakeUnsigned(4));
        return Put(index);
      }
      case 0x94:  // MEMOIZE
        return Put(memo_.size());
      case 'h': {  // BINGET
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t index, TakeUnsigned(1));
        return Get(index);
      }
      case 'j': {  // LONG_BINGET
        TRANSEG_ASSIGN_OR_RETURN(const uint64_t index, TakeUnsigned(4));
        return Get(index);
      }
      case 'p':    // PUT (text index)
      case 'g': {  // GET
        TRANSEG_ASSIGN_OR_RETURN(std::string_view line, TakeLine());
        uint64_t index;
        if (!absl::SimpleAtoi(absl::string_view(line.data(), line.size()),
                              &index)) {
          return Error("memo index is not a decimal integer");
        }
        return op_ == 'p' ? Put(index) : Get(index);
      }
      case 'c': {  // GLOBAL: "module\nname\n"
        TRANSEG_ASSIGN_OR_RETURN(std::string_view module, TakeLine());
        TRANSEG_ASSIGN_OR_RETURN(std::string_view name, TakeLine());
        PickleRef global = Make(Kind::kGlobal);
        global->text = std::string(module);
        global->name = std::string(name);
        Push(std::move(global));
        return absl::OkStatus();
      }
      case 0x93: {  // STACK_GLOBAL
        TRANSEG_ASSIGN_OR_RETURN(PickleRef name, Pop());
        TRANSEG_ASSIGN_OR_RETURN(PickleRef module, Pop());
        if (name->kind != Kind::kString || module->kind != Kind::kString) {
          return Error("STACK_GLOBAL needs two strings");
        }
        PickleRef global = Make(Kind::kGlobal);
        global->text = module->text;
        global->name = name->text;
        Push(std::move(global));
        return absl::OkStatus();
      }
      case 'R': {  // REDUCE
        TRANSEG_ASSIGN_OR_RETURN(PickleRef args, Pop());
        TRANSEG_ASSIGN_OR_RETURN(PickleRef callable, Pop());
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items,
                                 TupleItems(args));
        return PushCall(std::move(callable), std::move(items));
      }
      case 0x81: {  // NEWOBJ: cls.__new__(cls, *args)
        TRANSEG_ASSIGN_OR_RETURN(PickleRef args, Pop());
        TRANSEG_ASSIGN_OR_RETURN(PickleRef cls, Pop());
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items,
                                 TupleItems(args));
        return PushCall(std::move(cls), std::move(items));
      }
      case 0x92: {  // NEWOBJ_EX: cls, args, kwargs
        TRANSEG_ASSIGN_OR_RETURN(PickleRef kwargs, Pop());
        TRANSEG_ASSIGN_OR_RETURN(PickleRef args, Pop());
        TRANSEG_ASSIGN_OR_RETURN(PickleRef cls, Pop());
        TRANSEG_ASSIGN_OR_RETURN(std::vector<PickleRef> items,
                                 TupleItems(args));
        PickleRef object = Make(Kind::kObject);
        object->callable = std::move(cls);
        object->items = std::move(items);
        object->entries = kwargs->entries;
        Push(std::move(object));
        return absl::OkStatus();
      }
      case 'b': {  // BUILD: obj.__setstate__(state)
        TRANSEG_ASSIGN_OR_RETURN(PickleRef state, Pop());
        TRANSEG_ASSIGN_OR_RETURN(PickleRef target, Top());
        target->state = std::move(state);
        return absl::OkStatus();
      }
      case 'Q': {  // BINPERSID
        TRANSEG_ASSIGN_OR_RETURN(PickleRef id, Pop());
        PickleRef ref = Make(Kind::kPersistentId);
        ref->items.push_back(std::move(id));
        Push(std::move(ref));
        return absl::OkStatus();
      }
      case 'P':   // PERSID
      case 0x82:  // EXT1
      case 0x83:  // EXT2
      case 0x84:  // EXT4
      case 'i':   // INST
      case 'o':   // OBJ
      case 'F':   // FLOAT (text)
      case 'L':   // LONG (text)
      case 'S':   // STRING (text)
      case 'V':   // UNICODE (text)
      case 0x97:  // NEXT_BUFFER
      case 0x98:  // READONLY_BUFFER
        return absl::UnimplementedError(absl::StrFormat(
            "pickle opcode 0x%02x at byte %d is outside the supported subset "
            "(docs/model-formats.md)",
            op_, op_pos_));
      default:
        return Error("unknown opcode");
    }
  }

  std::string_view bytes_;
  std::deque<PickleValue>* arena_;
  size_t pos_ = 0;
  size_t op_pos_ = 0;
  uint8_t op_ = 0;
  std::vector<PickleRef> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, PickleRef> memo_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<PickleGraph>> ParsePickle(
    const std::string& bytes) {
  auto graph = std::make_unique<PickleGraph>();
  TRANSEG_ASSIGN_OR_RETURN(graph->root_,
                           Unpickler(bytes, &graph->values_).Run());
  return graph;
}

}  // namespace transeg::io
