cmake_minimum_required(VERSION 3.22)
# C as well as C++: Cyclone's idlc generates C sources for the DDS wire types.
project(armada VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(ARMADA_WERROR "Treat warnings as errors (on in CI)" OFF)
set(ARMADA_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
if(ARMADA_WERROR)
  list(APPEND ARMADA_WARNINGS -Werror)
endif()

option(ARMADA_FUZZ "Build the libFuzzer targets in tests/fuzz (needs clang)" OFF)
option(ARMADA_SANITIZE "Build everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(ARMADA_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Protobuf REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(CycloneDDS REQUIRED)
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

# Math core: Eigen only. No DDS, protobuf or logging may reach it.
add_library(armada_core STATIC
  core/src/arm.cpp
  core/src/formation.cpp
  core/src/control.cpp
  core/src/integrator.cpp
  core/src/system.cpp
  core/src/monitor.cpp
  core/src/closed_loop.cpp
  core/src/analysis.cpp
  core/src/levenberg_marquardt.cpp
  core/src/format.cpp
  core/src/network.cpp
  core/src/agent_core.cpp
  core/src/delay_analysis.cpp
  core/src/sample_summary.cpp
  core/src/faults.cpp
  core/src/plant_core.cpp
  core/src/digest.cpp
  core/src/verdict.cpp
  core/src/explain.cpp)
target_include_directories(armada_core PUBLIC core/include)
target_link_libraries(armada_core PUBLIC Eigen3::Eigen)
target_compile_options(armada_core PRIVATE ${ARMADA_WARNINGS})

# Scenario schema and run records (protobuf), scenario loading and validation, writers.
add_library(armada_proto STATIC idl/scenario.proto idl/record.proto idl/sweep.proto idl/hosts.proto
            idl/telemetry.proto)
protobuf_generate(TARGET armada_proto IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}/idl
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/proto)
target_include_directories(armada_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/proto ${CMAKE_CURRENT_BINARY_DIR}/proto/idl)
target_link_libraries(armada_proto PUBLIC protobuf::libprotobuf)

add_library(armada_io STATIC io/src/scenario.cpp io/src/files.cpp io/src/summary.cpp io/src/trajectory_csv.cpp
            io/src/analysis_report.cpp io/src/generate.cpp io/src/mcap.cpp io/src/telemetry.cpp io/src/telemetry_messages.cpp io/src/report.cpp
            io/src/hosts.cpp io/src/plant_journal.cpp)
# The table of scenario parameters (sweep axes, command-line overrides) and armada sweep's plan.
target_sources(armada_io PRIVATE io/src/parameters.cpp io/src/sweep_plan.cpp io/src/sweep_cluster.cpp)
target_include_directories(armada_io PUBLIC io/include)
target_link_libraries(armada_io PUBLIC armada_core armada_proto PRIVATE fmt::fmt ZLIB::ZLIB nlohmann_json::nlohmann_json)
target_compile_options(armada_io PRIVATE ${ARMADA_WARNINGS})

# DDS: wire types, the RAII layer, and what the three processes share.
add_subdirectory(dds)
# runtime/ by role (runtime/README.md): what every process shares, the plant's, the agent's,
# armada run's launch and supervision, and the observers'.
add_library(armada_runtime STATIC
  runtime/src/shared/topics.cpp runtime/src/shared/qos.cpp runtime/src/shared/formation_book.cpp
  runtime/src/shared/adapters.cpp runtime/src/shared/status.cpp runtime/src/shared/topic_owner.cpp
  runtime/src/shared/node.cpp runtime/src/shared/checks.cpp runtime/src/shared/options.cpp
  runtime/src/shared/process.cpp runtime/src/shared/domain_lease.cpp runtime/src/shared/rejections.cpp
  runtime/src/shared/realtime.cpp runtime/src/shared/plant_presence.cpp runtime/src/shared/plant_life.cpp
  runtime/src/plant/plant_driver.cpp runtime/src/plant/plant_process.cpp runtime/src/plant/scenario_check.cpp
  runtime/src/agent/agent_step.cpp runtime/src/agent/agent_node.cpp runtime/src/agent/agent_process.cpp
  runtime/src/launch/plan.cpp runtime/src/launch/supervise.cpp runtime/src/launch/process_faults.cpp
  runtime/src/launch/link_reports.cpp runtime/src/launch/child_process.cpp runtime/src/launch/remote.cpp
  runtime/src/launch/hosts_launch.cpp
  runtime/src/observe/watcher.cpp runtime/src/observe/recorder.cpp runtime/src/observe/view_state.cpp runtime/src/observe/tcp_listen.cpp)
target_include_directories(armada_runtime PUBLIC runtime/include)
target_link_libraries(armada_runtime PUBLIC armada_io armada_dds CLI11::CLI11 spdlog::spdlog
                      PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(armada_runtime PRIVATE ${ARMADA_WARNINGS})

foreach(process plant agent coordinator)
  add_executable(armada-${process} ${process}/main.cpp)
  target_link_libraries(armada-${process} PRIVATE armada_runtime)
  target_compile_options(armada-${process} PRIVATE ${ARMADA_WARNINGS})
endforeach()

# Observers: they subscribe only. The view serves view/web/index.html, embedded at configure time
# (a raw string literal; the page never contains its delimiter).
add_executable(armada-recorder recorder/main.cpp)
target_link_libraries(armada-recorder PRIVATE armada_runtime)
target_compile_options(armada-recorder PRIVATE ${ARMADA_WARNINGS})
file(READ view/web/index.html ARMADA_VIEW_PAGE)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS view/web/index.html)
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/generated/view_page.hpp.new
     "// Generated from view/web/index.html by CMakeLists.txt.\n#pragma once\n"
     "inline constexpr const char* kViewPage = R\"armada_page(${ARMADA_VIEW_PAGE})armada_page\";\n")
configure_file(${CMAKE_CURRENT_BINARY_DIR}/generated/view_page.hpp.new
               ${CMAKE_CURRENT_BINARY_DIR}/generated/view_page.hpp COPYONLY)
add_executable(armada-view view/main.cpp)
target_include_directories(armada-view PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(armada-view PRIVATE armada_runtime PkgConfig::HTTPLIB)
target_compile_options(armada-view PRIVATE ${ARMADA_WARNINGS})

add_executable(armada tools/armada.cpp tools/run.cpp tools/run_hosts.cpp tools/sweep.cpp tools/sweep_cluster.cpp
               tools/report.cpp)
target_include_directories(armada PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(armada PRIVATE armada_io armada_runtime CLI11::CLI11)
target_compile_options(armada PRIVATE ${ARMADA_WARNINGS})
# armada report runs its renderer from beside the binary.
configure_file(tools/report/armada_report.py ${CMAKE_CURRENT_BINARY_DIR}/armada_report.py COPYONLY)
# armada run starts these from its own directory.
add_dependencies(armada armada-plant armada-agent armada-coordinator armada-recorder armada-view)

# Speed is measured here (Google Benchmark), never asserted in tests.
find_package(benchmark REQUIRED)
add_executable(armada_bench bench/bench_core.cpp)
target_link_libraries(armada_bench PRIVATE armada_core benchmark::benchmark)
target_compile_options(armada_bench PRIVATE ${ARMADA_WARNINGS})
# The lockstep message pattern with no work in it: an anchor of deploy/bench.py.
add_executable(armada_pattern_floor bench/pattern_floor.cpp)
target_link_libraries(armada_pattern_floor PRIVATE armada_io armada_runtime CLI11::CLI11)
target_compile_options(armada_pattern_floor PRIVATE ${ARMADA_WARNINGS})

enable_testing()
add_subdirectory(tests)

if(ARMADA_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
