// A library shaped like OpenBLAS-pthread where it matters to a server that
// loads it (as every transeg process does once OpenBLAS is libblas.so.3):
// it starts a thread from its constructor, before main, with no signal
// blocked, and it has 60 KiB of static TLS (OpenBLAS 0.3.21's PT_TLS is
// 0xF000 bytes), which glibc carves out of every thread's stack.
// shutdown_drain_test preloads it into transeg-server: a process-directed
// SIGTERM may then land on a thread the server did not start, and a thread
// with a small fixed stack (civetweb's 100 KiB) has 40 KiB left.
#include <pthread.h>
#include <unistd.h>

#include <cstddef>

namespace {

constexpr size_t kTlsBytes = 0xF000;
thread_local char tls_buffer[kTlsBytes];

void* SleepForever(void*) {
  tls_buffer[0] = 1;  // keeps the TLS block in use
  for (;;) pause();
  return nullptr;
}

__attribute__((constructor)) void StartThreadAtLoad() {
  tls_buffer[kTlsBytes - 1] = 1;
  pthread_t thread;
  if (pthread_create(&thread, nullptr, SleepForever, nullptr) == 0) {
    pthread_detach(thread);
  }
}

}  // namespace
