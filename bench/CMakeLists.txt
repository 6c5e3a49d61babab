find_package(benchmark REQUIRED)

# The benchmark programs are built by `make bench` (target `benchmarks`), not by every build: the
# tests do not need them, and they are the last 20 s of a fresh build on two cores.
add_custom_target(benchmarks)

add_executable(bench_camera EXCLUDE_FROM_ALL bench_camera.cpp)
target_link_libraries(bench_camera PRIVATE mastsim_camera benchmark::benchmark)
target_compile_options(bench_camera PRIVATE ${MASTSIM_WARNINGS})
add_dependencies(benchmarks bench_camera)

# One benchmark program per file bench/bench_<name>.cpp beyond the camera one.
foreach(name pointing calib match)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_${name}.cpp)
    add_executable(bench_${name} EXCLUDE_FROM_ALL bench_${name}.cpp)
    target_link_libraries(bench_${name} PRIVATE mastsim_harness benchmark::benchmark)
    target_compile_options(bench_${name} PRIVATE ${MASTSIM_WARNINGS})
    add_dependencies(benchmarks bench_${name})
  endif()
endforeach()

# One view for a unit test (testing/): the 320 x 240, 4-spp window the issue budgets at 100 ms.
add_executable(bench_testing EXCLUDE_FROM_ALL bench_testing.cpp)
target_link_libraries(bench_testing PRIVATE mastsim_testing benchmark::benchmark)
target_compile_options(bench_testing PRIVATE ${MASTSIM_WARNINGS})
add_dependencies(benchmarks bench_testing)
