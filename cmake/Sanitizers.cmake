# Build type Asan: AddressSanitizer + UndefinedBehaviorSanitizer over the whole
# tree (docs/reliability.md). Configure with -DCMAKE_BUILD_TYPE=Asan; the
# runner is tests/sanitizers/run.sh. UBSan does not recover, so the first
# undefined behaviour fails the test that hit it. -O1 keeps the suite fast
# enough on 2 cores while keeping stack traces readable with frame pointers.
# -Wno-uninitialized: GCC 12 at -O1 under ASan flags the self-initialisation
# idiom `__m512 __Y = __Y;` inside its own avx512fintrin.h (reached through
# Eigen with -march=native) as an error; the Release build still checks it.
set(TRANSEG_SANITIZE_FLAGS
    "-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined -O1 -g -Wno-uninitialized")
set(CMAKE_CXX_FLAGS_ASAN "${TRANSEG_SANITIZE_FLAGS}"
    CACHE STRING "C++ flags of the Asan build type" FORCE)
set(CMAKE_C_FLAGS_ASAN "${TRANSEG_SANITIZE_FLAGS}"
    CACHE STRING "C flags of the Asan build type" FORCE)
foreach(_kind EXE SHARED MODULE)
  set(CMAKE_${_kind}_LINKER_FLAGS_ASAN "-fsanitize=address,undefined"
      CACHE STRING "Linker flags of the Asan build type" FORCE)
endforeach()
mark_as_advanced(CMAKE_CXX_FLAGS_ASAN CMAKE_C_FLAGS_ASAN CMAKE_EXE_LINKER_FLAGS_ASAN
                 CMAKE_SHARED_LINKER_FLAGS_ASAN CMAKE_MODULE_LINKER_FLAGS_ASAN)
