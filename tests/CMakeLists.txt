# One doctest binary per source file, each registered with ctest by its test cases.
include(doctest)
file(GLOB ACTSPLINE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_library(actspline_doctest_main STATIC ${CMAKE_CURRENT_SOURCE_DIR}/doctest_main.cpp)
target_link_libraries(actspline_doctest_main PUBLIC doctest::doctest)
foreach(src ${ACTSPLINE_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE actspline_app actspline_doctest_main)
  target_compile_definitions(${name} PRIVATE ACTSPLINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                             ACTSPLINE_BINARY="$<TARGET_FILE:actspline>")
  doctest_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
endforeach()
