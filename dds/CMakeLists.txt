# DDS wire types (idl/armada.idl, generated C) and the RAII C++ layer over the Cyclone C API.
# Needs find_package(CycloneDDS) and a project with C enabled: idlc emits a .c file, which is
# silently skipped without C and linking then fails on the *_desc symbols.

idlc_generate(
  TARGET armada_wire_idl
  FILES ${CMAKE_CURRENT_SOURCE_DIR}/../idl/armada.idl
  WARNINGS no-implicit-extensibility)

find_package(Threads REQUIRED)  # ShutdownSignal's sigwait thread

add_library(armada_dds STATIC src/dds.cpp)
target_include_directories(armada_dds PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(armada_dds PUBLIC cxx_std_20)
# The top level's warning set (empty when built standalone); the generated C is clean under it.
target_compile_options(armada_dds PRIVATE ${ARMADA_WARNINGS})
# The generated armada.c is compiled here, once: linking armada_wire_idl PUBLIC would pass its
# INTERFACE_SOURCES on and compile armada.c again into every consumer. Consumers get the
# generated "armada.h" through the include directory and the descriptors through this library.
target_link_libraries(armada_dds
  PUBLIC CycloneDDS::ddsc Threads::Threads
  PRIVATE armada_wire_idl)
target_include_directories(armada_dds
  PUBLIC $<TARGET_PROPERTY:armada_wire_idl,INTERFACE_INCLUDE_DIRECTORIES>)

# The default loopback profile lives in deploy/ as a file users can read and point
# CYCLONEDDS_URI at; the same text is compiled in so the binaries need no installed file.
set(ARMADA_LOOPBACK_PROFILE_FILE ${CMAKE_CURRENT_SOURCE_DIR}/../deploy/cyclonedds-loopback.xml)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${ARMADA_LOOPBACK_PROFILE_FILE})
file(READ ${ARMADA_LOOPBACK_PROFILE_FILE} ARMADA_LOOPBACK_PROFILE)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/src/loopback_profile.hpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/generated/loopback_profile.hpp @ONLY)
target_include_directories(armada_dds PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
