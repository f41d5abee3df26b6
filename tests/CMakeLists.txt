include(GoogleTest)

add_executable(armada_core_tests
  test_arm.cpp
  test_control.cpp
  test_formation.cpp
  test_integrator.cpp
  test_closed_loop.cpp
  test_analysis.cpp
  test_levenberg_marquardt.cpp
  test_network.cpp
  test_delay.cpp
  test_faults.cpp
  test_plant_core.cpp)
target_link_libraries(armada_core_tests PRIVATE armada_core GTest::gtest_main)
target_compile_options(armada_core_tests PRIVATE ${ARMADA_WARNINGS})
gtest_discover_tests(armada_core_tests DISCOVERY_TIMEOUT 30)

add_executable(armada_io_tests test_scenario.cpp test_cli.cpp test_records.cpp test_verdict.cpp
               test_plant_journal.cpp)
# The sweep's plan (io/sweep_plan.hpp) and the parameter table, without running a sweep.
target_sources(armada_io_tests PRIVATE test_sweep_plan.cpp)
# What armada sweep --slurm and --hosts decide (io/sweep_cluster.hpp), without Slurm or parallel.
target_sources(armada_io_tests PRIVATE test_sweep_cluster.cpp)
# The tree's layout as the docs state it (runtime/README.md, docs/architecture.md).
target_sources(armada_io_tests PRIVATE test_layout.cpp)
target_link_libraries(armada_io_tests PRIVATE armada_io GTest::gtest_main ZLIB::ZLIB)
target_compile_options(armada_io_tests PRIVATE ${ARMADA_WARNINGS})
target_compile_definitions(armada_io_tests PRIVATE
  ARMADA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  ARMADA_BINARY="$<TARGET_FILE:armada>")
add_dependencies(armada_io_tests armada)
gtest_discover_tests(armada_io_tests DISCOVERY_TIMEOUT 30)
# No function in core, io, runtime or dds over 100 code lines (deploy/long-functions.py).
add_test(NAME Layout.NoFunctionOverAHundredLines
         COMMAND python3 ${PROJECT_SOURCE_DIR}/deploy/long-functions.py --limit 100 core io runtime dds
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})

# Tests that start armada's processes: they find the binaries next to `armada`.
function(armada_process_tests target source)
  add_executable(${target} ${source})
  target_link_libraries(${target} PRIVATE armada_runtime GTest::gtest_main)
  target_compile_options(${target} PRIVATE ${ARMADA_WARNINGS})
  target_compile_definitions(${target} PRIVATE
    ARMADA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    ARMADA_BINARY_DIR="$<TARGET_FILE_DIR:armada>")
  add_dependencies(${target} armada)
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 30 PROPERTIES LABELS distributed ${ARGN})
endfunction()

# A rogue participant the bad-data tests run beside a real run.
add_executable(armada_inject inject_main.cpp)
target_link_libraries(armada_inject PRIVATE armada_runtime)
target_compile_options(armada_inject PRIVATE ${ARMADA_WARNINGS})
# Each test runs whole processes for tens of simulated seconds; Case 3 is 200 s of lockstep.
armada_process_tests(armada_distributed_tests test_distributed.cpp TIMEOUT 900)
add_dependencies(armada_distributed_tests armada_inject armada_pattern_floor)
target_compile_definitions(armada_distributed_tests PRIVATE ARMADA_INJECT="$<TARGET_FILE:armada_inject>")
# Network namespaces as hosts (skips where they cannot be made); the namespaces are per test.
armada_process_tests(armada_multihost_tests test_multihost.cpp TIMEOUT 300)
# armada run --hosts without ssh (the hosts file, the checks' answers, profiles, credentials per
# host, command lines) and armada tether run here as a plain process.
armada_process_tests(armada_hosts_tests test_hosts.cpp TIMEOUT 120)
# armada run --hosts against real OpenSSH servers in network namespaces: one fixture of three
# hosts for all of them (deploy/ssh-hosts.sh), made before and removed after; the tests take
# turns on it. Where namespaces or sshd cannot be made the fixture says why and the tests skip.
set(ARMADA_SSH_HOSTS_DIR ${CMAKE_BINARY_DIR}/ssh-hosts)
armada_process_tests(armada_ssh_tests test_ssh_hosts.cpp TIMEOUT 400 FIXTURES_REQUIRED ssh_hosts
                     RESOURCE_LOCK ssh_hosts)
target_compile_definitions(armada_ssh_tests PRIVATE ARMADA_SSH_HOSTS_DIR="${ARMADA_SSH_HOSTS_DIR}")
add_test(NAME ssh_hosts_up
         COMMAND /bin/bash -c "bash \"$1\" down \"$2\" --prefix armssh >/dev/null 2>&1; rm -rf \"$2\" \"$2.log\"; bash \"$1\" up \"$2\" --prefix armssh --subnet 10.203.211.0/24 --hosts 3 >\"$2.log\" 2>&1; rc=$?; cat \"$2.log\"; if [ $rc -eq 77 ]; then rm -rf \"$2\"; exit 0; fi; exit $rc"
                 up ${PROJECT_SOURCE_DIR}/deploy/ssh-hosts.sh ${ARMADA_SSH_HOSTS_DIR})
set_tests_properties(ssh_hosts_up PROPERTIES FIXTURES_SETUP ssh_hosts RESOURCE_LOCK ssh_hosts TIMEOUT 60)
add_test(NAME ssh_hosts_down COMMAND /bin/bash ${PROJECT_SOURCE_DIR}/deploy/ssh-hosts.sh down ${ARMADA_SSH_HOSTS_DIR} --prefix armssh)
set_tests_properties(ssh_hosts_down PROPERTIES FIXTURES_CLEANUP ssh_hosts RESOURCE_LOCK ssh_hosts TIMEOUT 60)
# armada sweep --slurm against a real single-node Slurm of the tests' own (deploy/slurm-local.sh:
# its own munge key and socket, slurm.conf and loopback ports), made before and stopped after.
# Where slurmd cannot start the fixture says why and the test skips.
set(ARMADA_SLURM_DIR ${CMAKE_BINARY_DIR}/slurm-local)
armada_process_tests(armada_slurm_tests test_slurm.cpp TIMEOUT 240 FIXTURES_REQUIRED slurm_local RESOURCE_LOCK slurm_local)
target_compile_definitions(armada_slurm_tests PRIVATE ARMADA_SLURM_DIR="${ARMADA_SLURM_DIR}")
add_test(NAME slurm_local_up
         COMMAND /bin/bash -c "bash \"$1\" down \"$2\" >/dev/null 2>&1; rm -rf \"$2\" \"$2.log\"; bash \"$1\" up \"$2\" >\"$2.log\" 2>&1; rc=$?; cat \"$2.log\"; if [ $rc -eq 77 ]; then rm -rf \"$2\"; exit 0; fi; exit $rc"
                 up ${PROJECT_SOURCE_DIR}/deploy/slurm-local.sh ${ARMADA_SLURM_DIR})
set_tests_properties(slurm_local_up PROPERTIES FIXTURES_SETUP slurm_local RESOURCE_LOCK slurm_local TIMEOUT 60)
add_test(NAME slurm_local_down COMMAND /bin/bash -c "[ ! -d \"$1\" ] || bash \"$0\" down \"$1\""
                 ${PROJECT_SOURCE_DIR}/deploy/slurm-local.sh ${ARMADA_SLURM_DIR})
set_tests_properties(slurm_local_down PROPERTIES FIXTURES_CLEANUP slurm_local RESOURCE_LOCK slurm_local TIMEOUT 60)
# Unscheduled deaths and signals of a run's processes (agents, observers, Ctrl-C to the group).
armada_process_tests(armada_death_tests test_deaths.cpp TIMEOUT 300)
# DDS Security: credentials made by deploy/security-init.sh (openssl) in a temporary directory.
armada_process_tests(armada_security_tests test_security.cpp TIMEOUT 300)
add_dependencies(armada_security_tests armada_inject)
target_compile_definitions(armada_security_tests PRIVATE ARMADA_INJECT="$<TARGET_FILE:armada_inject>")
# Real time is what these measure, so they run alone: a parallel test would take their cores.
armada_process_tests(armada_realtime_tests test_realtime.cpp TIMEOUT 300 RUN_SERIAL TRUE)

# Outputs for people and other tools: MCAP in an independent reader, report figures, the live
# view in headless Chromium (tests/js). The view test runs real time, so alone.
armada_process_tests(armada_output_tests test_outputs.cpp TIMEOUT 300 RUN_SERIAL TRUE)

# runtime/ without other processes: scheduling, CPU lists, listeners (one in-process domain).
add_executable(armada_runtime_tests test_runtime.cpp test_plant_driver.cpp test_launcher.cpp test_plant_life.cpp
               test_agent_node.cpp)
target_link_libraries(armada_runtime_tests PRIVATE armada_runtime GTest::gtest_main)
target_compile_options(armada_runtime_tests PRIVATE ${ARMADA_WARNINGS})
target_compile_definitions(armada_runtime_tests PRIVATE ARMADA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(armada_runtime_tests DISCOVERY_TIMEOUT 30)
