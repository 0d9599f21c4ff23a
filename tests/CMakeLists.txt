# One doctest binary per source file, each registered with ctest by its test cases.
include(doctest)
file(GLOB ACTSPLINE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
if(ACTSPLINE_SANITIZE)
  # test_alloc interposes malloc and operator new to count allocations; AddressSanitizer
  # replaces the same functions, so the two cannot share a process. The Release suite runs it.
  list(REMOVE_ITEM ACTSPLINE_TEST_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_alloc.cpp)
endif()
add_library(actspline_doctest_main STATIC ${CMAKE_CURRENT_SOURCE_DIR}/doctest_main.cpp)
target_link_libraries(actspline_doctest_main PUBLIC doctest::doctest)

# The quick bench suites that several test cases read run once, as ctest fixtures (each test
# case is its own ctest process: without the fixture each would rerun the suites). The test
# cases find the output through ACTSPLINE_BENCH_QUICK_DIR (tests/bench_quick.hpp).
set(ACTSPLINE_BENCH_FIXTURES test_bench_accuracy=accuracy test_bench_stages=stages,skips)
foreach(entry ${ACTSPLINE_BENCH_FIXTURES})
  string(REGEX REPLACE "=.*" "" test ${entry})
  string(REGEX REPLACE ".*=" "" suites ${entry})
  set(dir ${CMAKE_BINARY_DIR}/bench-quick/${test})
  add_test(NAME ${test}_bench_quick
           COMMAND sh -c "rm -rf '${dir}' && '$<TARGET_FILE:actspline>' bench --quick --only \
${suites} --source '${CMAKE_SOURCE_DIR}' --out '${dir}'")
  set_tests_properties(${test}_bench_quick PROPERTIES FIXTURES_SETUP ${test}_bench)
  set(${test}_PROPERTIES FIXTURES_REQUIRED ${test}_bench ENVIRONMENT
                         ACTSPLINE_BENCH_QUICK_DIR=${dir})
endforeach()

foreach(src ${ACTSPLINE_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE actspline_app actspline_doctest_main)
  if(name STREQUAL "test_studio") # its requests go through cpp-httplib's client
    target_link_libraries(${name} PRIVATE PkgConfig::HTTPLIB)
  endif()
  target_compile_definitions(${name} PRIVATE ACTSPLINE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                             ACTSPLINE_BINARY="$<TARGET_FILE:actspline>")
  if(DEFINED ${name}_PROPERTIES)
    doctest_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_BINARY_DIR}
                           PROPERTIES ${${name}_PROPERTIES})
  else()
    doctest_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  endif()
endforeach()

# The studio in a real browser: tests/studio_browser.py starts `actspline studio` and drives
# headless Chromium over the DevTools protocol (--remote-debugging-pipe, python3's standard
# library only); it exits 77 (skipped) where /usr/bin/chromium is not installed. Its
# screenshots stay in build/studio-browser/.
find_program(PYTHON3 python3)
if(PYTHON3 AND NOT ACTSPLINE_SANITIZE)
  add_test(NAME studio_browser
           COMMAND ${PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/studio_browser.py --binary
                   $<TARGET_FILE:actspline> --root ${CMAKE_SOURCE_DIR}/lessons/ --out
                   ${CMAKE_BINARY_DIR}/studio-browser)
  set_tests_properties(studio_browser PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()
