# The benchmark suites, linked into `actspline bench` (an object library, so that every suite's
# self-registration is linked in).
file(GLOB ACTSPLINE_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(actspline_bench OBJECT ${ACTSPLINE_BENCH_SOURCES})
target_link_libraries(actspline_bench PUBLIC actspline_app)
