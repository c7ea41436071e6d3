// Fuzz target: what SubmitMasks does with a client's message before the
// store sees it (server/rpc/submit_masks_reactor.cc): parse a v1::Mask, look its
// ontology up by name, and check and decode its labels with
// server::ToLabelIds (PNG or run-length, sizes, ids).
#include <string>

#include "core/data/ontology.h"
#include "server/rpc/proto_convert.h"
#include "tests/fuzz/fuzz_target.h"
#include "transeg/v1/labelling.pb.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  transeg::v1::Mask mask;
  if (!mask.ParseFromArray(data, static_cast<int>(size))) return 0;
  const transeg::data::Ontology* ontology =
      transeg::data::Ontology::FindBuiltin(mask.ontology());
  // An unknown name is rejected before any decoding; fuzz the decoder
  // anyway, under the ontology with the fewest classes.
  if (ontology == nullptr) ontology = &transeg::data::Ontology::Davis();
  transeg::server::ToLabelIds(mask.labels(), *ontology).IgnoreError();
  return 0;
}
