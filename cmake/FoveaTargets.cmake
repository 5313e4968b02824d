# Project-wide target settings: warnings as errors on fovea's own code, sanitizer and assert switches.

add_library(fovea_warnings INTERFACE)
target_compile_options(fovea_warnings INTERFACE -Wall -Wextra -Wpedantic -Werror)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12 reports -Wrestrict inside libstdc++'s own std::string operator+ when optimising (GCC bug 105329, a
  # false positive fixed in 13); the warning stays on for every other compiler.
  target_compile_options(fovea_warnings INTERFACE -Wno-restrict)
  # GCC 12 at -O2/-O3 reports -Wmaybe-uninitialized inside Eigen's vectorised fixed-size expressions (a 2x3
  # Jacobian filled by comma-initialiser, a 2x2 block) on x86-64, aarch64 and armhf alike: false positives of
  # its SRA/inlining analysis (GCC bugs 105562, 107919). They break -Werror release and cross builds only, so the
  # warning goes for GCC < 13; Debug builds see no difference (the analysis needs optimisation), and ASan/UBSan
  # plus valgrind runs cover real uninitialised reads.
  target_compile_options(fovea_warnings INTERFACE -Wno-maybe-uninitialized)
  # The same family at -O3 (cross builds): -Warray-bounds on code that is guarded (blobAt's row check,
  # Boost.Beast's inflate tables inlined from a system header) after constant propagation of an unreachable
  # branch (GCC bugs 104475, 105762). Off for GCC < 13; the ASan build checks real bounds at run time.
  target_compile_options(fovea_warnings INTERFACE -Wno-array-bounds -Wno-stringop-overflow -Wno-stringop-overread)
endif()
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^arm" AND NOT CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm64")
  # GCC notes an ABI change of parameter passing on 32-bit ARM that does not concern a self-contained binary.
  target_compile_options(fovea_warnings INTERFACE -Wno-psabi)
endif()

add_library(fovea_options INTERFACE)
if(FOVEA_ASSERTS)
  target_compile_definitions(fovea_options INTERFACE FOVEA_ENABLE_ASSERTS=1)
endif()

# Adds the project's warnings and switches to a target of our own (never to imported ones).
function(fovea_target target)
  target_link_libraries(${target} PRIVATE fovea_warnings fovea_options)
endfunction()

# A target FOVEA_UNITY_BUILD batches (see CMakeLists.txt).
function(fovea_unity_target target)
  set_target_properties(${target} PROPERTIES UNITY_BUILD ${FOVEA_UNITY_BUILD} UNITY_BUILD_BATCH_SIZE 8)
endfunction()
