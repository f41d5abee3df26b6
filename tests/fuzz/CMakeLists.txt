# libFuzzer targets (ARMADA_FUZZ=ON). Run them with deploy/fuzz.sh, which configures build-fuzz/.
#
# The fuzzed code is compiled again here, into instrumented copies of armada_core and armada_io,
# so that ARMADA_FUZZ changes no other target of the build: the coverage feedback libFuzzer
# steers by and the ASan/UBSan checks cover core and io, not only the fuzz target's own file.
# The protobuf generated code (armada_proto) and the system libraries stay uninstrumented.

if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR
    "ARMADA_FUZZ=ON needs clang (libFuzzer is part of clang), but the C++ compiler is "
    "${CMAKE_CXX_COMPILER_ID} (${CMAKE_CXX_COMPILER}). Configure a separate build directory with "
    "-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ (apt-get install clang libclang-rt-14-dev), "
    "or run deploy/fuzz.sh, which does.")
endif()

set(ARMADA_FUZZ_SANITIZERS address,undefined)
# -fno-sanitize-recover: a UBSan report aborts, so libFuzzer records it as a crash instead of
# printing it and carrying on.
set(ARMADA_FUZZ_COMPILE_FLAGS
  -fsanitize=fuzzer-no-link,${ARMADA_FUZZ_SANITIZERS}
  -fno-sanitize-recover=undefined
  -fno-omit-frame-pointer)

# An instrumented copy of a library target of the top-level directory: its sources (those
# matching SOURCE_REGEX), include directories and the given link libraries.
function(armada_fuzz_copy original copy source_regex)
  get_target_property(sources ${original} SOURCES)
  get_target_property(source_dir ${original} SOURCE_DIR)
  list(FILTER sources INCLUDE REGEX "${source_regex}")
  set(absolute)
  foreach(source IN LISTS sources)
    if(IS_ABSOLUTE "${source}")
      list(APPEND absolute "${source}")
    else()
      list(APPEND absolute "${source_dir}/${source}")
    endif()
  endforeach()
  if(NOT absolute)
    message(FATAL_ERROR "tests/fuzz: no source of ${original} matches '${source_regex}'")
  endif()
  add_library(${copy} STATIC ${absolute})
  get_target_property(includes ${original} INCLUDE_DIRECTORIES)
  target_include_directories(${copy} PUBLIC ${includes})
  target_compile_options(${copy} PRIVATE ${ARMADA_WARNINGS} ${ARMADA_FUZZ_COMPILE_FLAGS})
  target_link_libraries(${copy} PUBLIC ${ARGN})
endfunction()

# All of core (the source list follows the top-level one). Of io only the scenario loader and the
# parameter table its overrides go through: the run-record writer is not fuzzed and need not
# build here.
armada_fuzz_copy(armada_core armada_fuzz_core ".*" Eigen3::Eigen)
armada_fuzz_copy(armada_io armada_fuzz_io "/(scenario|parameters)\\.cpp$" armada_fuzz_core armada_proto)

# Bytes → parse_scenario (fuzz_scenario.cpp). Seed corpus: scenarios/*.txtpb; dictionary:
# scenario.dict (the field and enum names of idl/scenario.proto).
add_executable(armada_fuzz_scenario fuzz_scenario.cpp)
target_link_libraries(armada_fuzz_scenario PRIVATE armada_fuzz_io)
target_compile_options(armada_fuzz_scenario PRIVATE
  ${ARMADA_WARNINGS}
  -fsanitize=fuzzer,${ARMADA_FUZZ_SANITIZERS}
  -fno-sanitize-recover=undefined
  -fno-omit-frame-pointer)
target_link_options(armada_fuzz_scenario PRIVATE -fsanitize=fuzzer,${ARMADA_FUZZ_SANITIZERS})
