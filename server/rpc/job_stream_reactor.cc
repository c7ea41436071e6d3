#include "server/rpc/job_stream_reactor.h"

namespace transeg::server {

std::string NewJobId() {
  // random_device reads the kernel's entropy: ids from different replicas
  // started at the same moment still differ.
  static thread_local std::mt19937_64 bits(
      (static_cast<uint64_t>(std::random_device()()) << 32) ^
      std::random_device()());
  return absl::StrFormat("%016x%016x", bits(), bits());
}

}  // namespace transeg::server
