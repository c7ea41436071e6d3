// A library that starts a thread from its constructor, before main runs,
// with no signal blocked: what OpenBLAS-pthread does when it is
// libblas.so.3. shutdown_drain_test preloads it into transeg-server, so a
// process-directed SIGTERM may land on a thread the server did not start.
#include <pthread.h>
#include <unistd.h>

namespace {

void* SleepForever(void*) {
  for (;;) pause();
  return nullptr;
}

__attribute__((constructor)) void StartThreadAtLoad() {
  pthread_t thread;
  if (pthread_create(&thread, nullptr, SleepForever, nullptr) == 0) {
    pthread_detach(thread);
  }
}

}  // namespace
