cmake_minimum_required(VERSION 3.20)
project(actspline VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ACTSPLINE_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
add_compile_options(-Wall -Wextra)
if(ACTSPLINE_SANITIZE)
  # -O1: a Debug build (assertions on, debug info) that still runs Eigen fast enough for the
  # whole suite to fit in CI; the sanitizers see the same code paths.
  # With this instrumentation at -O1, GCC 12's -Wmaybe-uninitialized flags libstdc++'s own
  # std::function inside <regex> (used by two tests); the Release build is clean without it.
  add_compile_options(-O1 -fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=all -Wno-maybe-uninitialized)
  add_link_options(-fsanitize=address,undefined)
endif()

# Fuzzing (tests/fuzz): every library built with clang's libFuzzer instrumentation and ASan +
# UBSan, and one executable per fuzz target; configure with CXX=clang++ (.ci/setup --fuzz).
option(ACTSPLINE_FUZZ "Build the libFuzzer targets of tests/fuzz (clang)" OFF)
if(ACTSPLINE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "ACTSPLINE_FUZZ needs clang (libFuzzer): configure with "
                        "-DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-O1 -g -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(doctest REQUIRED)
find_package(box2d 2.4 REQUIRED) # the rigid world of 2D scenes (src2d/ only)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng) # figures' PNG files (render/canvas.cpp)
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot) # charts: PLplot's Cairo driver
# The studio (app/studio.cpp): cpp-httplib's server (Debian libcpp-httplib-dev: the header and
# its compiled part; its .pc file carries the defines the library was built with) and libzip
# for the figures' zip file.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)

# Sparse Cholesky of the implicit solves: CHOLMOD (SuiteSparse) with the machine's BLAS.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(SUITESPARSE_CONFIG_LIBRARY suitesparseconfig REQUIRED)
# Element loops on all cores; it also sets the thread count of CHOLMOD's own OpenMP loops.
find_package(OpenMP REQUIRED)

# core: the dimension-templated method. Eigen (and CHOLMOD behind core/linear_solver.cpp) only:
# no JSON, Cairo or Box2D.
file(GLOB ACTSPLINE_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/core/*.cpp)
add_library(actspline_core STATIC ${ACTSPLINE_CORE_SOURCES})
target_include_directories(actspline_core PUBLIC ${CMAKE_SOURCE_DIR})
target_include_directories(actspline_core PRIVATE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(actspline_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX ${CHOLMOD_LIBRARY}
                                            ${SUITESPARSE_CONFIG_LIBRARY} ${CMAKE_DL_LIBS})

# src2d / src3d: mesh generators per dimension; src2d also couples bodies to a Box2D world.
file(GLOB ACTSPLINE_SRC2D_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src2d/*.cpp)
add_library(actspline_src2d STATIC ${ACTSPLINE_SRC2D_SOURCES})
target_link_libraries(actspline_src2d PUBLIC actspline_core box2d::box2d)
file(GLOB ACTSPLINE_SRC3D_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src3d/*.cpp)
list(REMOVE_ITEM ACTSPLINE_SRC3D_SOURCES ${CMAKE_SOURCE_DIR}/src3d/arm_gmsh.cpp
     ${CMAKE_SOURCE_DIR}/src3d/arm_mesher_main.cpp)
add_library(actspline_src3d STATIC ${ACTSPLINE_SRC3D_SOURCES})
target_link_libraries(actspline_src3d PUBLIC actspline_core)
# The arm's mesher runs Gmsh (Debian libgmsh-dev, OpenCASCADE) in a program of its own, so that
# only making a mesh loads Gmsh's libraries (src3d/arm_gmsh.cpp).
add_executable(actspline-arm-mesher ${CMAKE_SOURCE_DIR}/src3d/arm_mesher_main.cpp
                                    ${CMAKE_SOURCE_DIR}/src3d/arm_gmsh.cpp)
target_link_libraries(actspline-arm-mesher PRIVATE actspline_core gmsh)
target_compile_definitions(actspline_src3d
                           PRIVATE ACTSPLINE_ARM_MESHER="$<TARGET_FILE:actspline-arm-mesher>")
add_dependencies(actspline_src3d actspline-arm-mesher)

# render: Cairo figures of the pipeline stages, drawn from read-only snapshots of a Simulation.
# Core never includes Cairo; render never changes the simulation.
file(GLOB ACTSPLINE_RENDER_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/render/*.cpp)
add_library(actspline_render STATIC ${ACTSPLINE_RENDER_SOURCES})
target_link_libraries(actspline_render PUBLIC actspline_core PkgConfig::CAIRO PkgConfig::PNG
                                              PkgConfig::PLPLOT)

# app: JSON scenes and the `actspline` command (the only place nlohmann-json is included), and
# the studio's web server (the only place HTTP is).
file(GLOB ACTSPLINE_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/app/*.cpp)
add_library(actspline_app STATIC ${ACTSPLINE_APP_SOURCES})
target_link_libraries(actspline_app PUBLIC actspline_src2d actspline_src3d actspline_render
                                           nlohmann_json::nlohmann_json
                                    PRIVATE PkgConfig::HTTPLIB PkgConfig::LIBZIP)
# bench: the benchmark suites behind `actspline bench` (bench/bench.hpp).
add_subdirectory(bench)
# cli: the `actspline` command, above app/ and bench/: subcommands, their options, ranges and
# choices and every --help from CLI11 (Debian libcli11-dev, header-only).
find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)
file(GLOB ACTSPLINE_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/cli/*.cpp)
add_executable(actspline ${ACTSPLINE_CLI_SOURCES})
target_include_directories(actspline PRIVATE ${CLI11_INCLUDE_DIR})
target_link_libraries(actspline PRIVATE actspline_app actspline_bench)
target_compile_definitions(actspline PRIVATE ACTSPLINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
if(ACTSPLINE_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
