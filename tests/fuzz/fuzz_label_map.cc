// Fuzz target: the label PNG readers, data::DecodeIndexedPng (libpng, no
// colour conversion) and data::DecodeLabelMap in every built-in ontology
// (grey ids, palette indices, colour-coded labels).
#include <string>
#include <string_view>

#include "core/data/label_png.h"
#include "core/data/ontology.h"
#include "tests/fuzz/fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  transeg::data::DecodeIndexedPng(bytes).IgnoreError();
  for (const char* name : {"rellis", "rellis-train", "rugd", "davis"}) {
    const transeg::data::Ontology* ontology =
        transeg::data::Ontology::FindBuiltin(name);
    if (ontology == nullptr) __builtin_trap();  // the harness is stale
    transeg::data::DecodeLabelMap(bytes, *ontology).IgnoreError();
  }
  return 0;
}
