# One libFuzzer executable per fuzz target (tests/fuzz/README.md); `actspline_fuzz` builds them
# all. Configured only with -DACTSPLINE_FUZZ=ON and clang (.ci/setup --fuzz).
#
# The targets link a library of just the sources that parse, validate and build scenes (core,
# src2d, src3d and app's scene code; not render, the outputs or the command), so that the
# instrumented build compiles only what the fuzzers can reach.
set(app ${CMAKE_SOURCE_DIR}/app)
add_library(actspline_fuzz_lib STATIC
            ${ACTSPLINE_CORE_SOURCES} ${ACTSPLINE_SRC2D_SOURCES} ${ACTSPLINE_SRC3D_SOURCES}
            ${app}/scene_io.cpp ${app}/schema.cpp ${app}/scene_schema.cpp ${app}/strict_json.cpp
            ${app}/glyphs.cpp ${app}/letters.cpp ${app}/resources.cpp)
target_include_directories(actspline_fuzz_lib PUBLIC ${CMAKE_SOURCE_DIR}
                                              PRIVATE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(actspline_fuzz_lib PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX ${CHOLMOD_LIBRARY}
                      ${SUITESPARSE_CONFIG_LIBRARY} ${CMAKE_DL_LIBS} box2d::box2d
                      nlohmann_json::nlohmann_json)
# The arm's mesher is never run by the fuzzers (arm scenes stop after the estimate).
target_compile_definitions(actspline_fuzz_lib PRIVATE ACTSPLINE_ARM_MESHER="actspline-arm-mesher")

file(GLOB ACTSPLINE_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
add_custom_target(actspline_fuzz)
foreach(src ${ACTSPLINE_FUZZ_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE actspline_fuzz_lib)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name} PRIVATE ACTSPLINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  add_dependencies(actspline_fuzz ${name})
endforeach()
