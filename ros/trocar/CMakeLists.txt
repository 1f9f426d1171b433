# trocar's node suite as an ament package: cargo builds the Rust workspace this directory lives in
# (two levels up), CMake installs the three node binaries to lib/trocar/ and the data they read
# (robots/, config/, launch_scripts/) to share/trocar/, where the binaries look first when installed
# (core/src/data_dir.rs).
#
# CARGO_TARGET_DIR (environment, or -DTROCAR_CARGO_TARGET_DIR=...) selects the cargo target
# directory: pointing it at an existing one (e.g. the repository's target/) reuses its build.
# TROCAR_CARGO_ARGS are extra `cargo build --release` arguments (a CMake list); the default builds
# what tests/ros/run.sh builds, so a shared target directory is not rebuilt for other features.
cmake_minimum_required(VERSION 3.16)
project(trocar NONE)

find_package(ament_cmake REQUIRED)

get_filename_component(TROCAR_WORKSPACE "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
if(NOT DEFINED TROCAR_CARGO_TARGET_DIR)
  if(DEFINED ENV{CARGO_TARGET_DIR})
    set(TROCAR_CARGO_TARGET_DIR "$ENV{CARGO_TARGET_DIR}")
  else()
    set(TROCAR_CARGO_TARGET_DIR "${CMAKE_CURRENT_BINARY_DIR}/cargo-target")
  endif()
endif()
set(TROCAR_CARGO_ARGS "--workspace;--bins;--examples" CACHE STRING "extra cargo build --release arguments")
find_program(CARGO cargo HINTS "$ENV{HOME}/.cargo/bin" REQUIRED)

set(TROCAR_NODES capmap_server port_planner placement)
set(TROCAR_BINARIES)
foreach(node ${TROCAR_NODES})
  list(APPEND TROCAR_BINARIES "${TROCAR_CARGO_TARGET_DIR}/release/${node}")
endforeach()

# Always run cargo: it decides what is up to date.
add_custom_target(cargo_build ALL
  COMMAND ${CMAKE_COMMAND} -E env "CARGO_TARGET_DIR=${TROCAR_CARGO_TARGET_DIR}"
          ${CARGO} build --release --locked ${TROCAR_CARGO_ARGS}
  WORKING_DIRECTORY "${TROCAR_WORKSPACE}"
  BYPRODUCTS ${TROCAR_BINARIES}
  USES_TERMINAL
  COMMENT "cargo build --release in ${TROCAR_WORKSPACE} (target dir ${TROCAR_CARGO_TARGET_DIR})")

install(PROGRAMS ${TROCAR_BINARIES} DESTINATION lib/${PROJECT_NAME})
install(DIRECTORY "${TROCAR_WORKSPACE}/robots" "${TROCAR_WORKSPACE}/config"
  DESTINATION share/${PROJECT_NAME}
  REGEX "/robots/tools(/.*)?$" EXCLUDE)  # the scripts that authored the models
install(PROGRAMS "${TROCAR_WORKSPACE}/launch_scripts/trocar_suite.sh"
  DESTINATION share/${PROJECT_NAME}/launch_scripts)
install(FILES "${TROCAR_WORKSPACE}/launch_scripts/trocar_suite.launch.py"
  DESTINATION share/${PROJECT_NAME}/launch_scripts)

ament_package()
