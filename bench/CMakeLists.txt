find_package(benchmark REQUIRED)

add_executable(bench_camera bench_camera.cpp)
target_link_libraries(bench_camera PRIVATE mastsim_camera benchmark::benchmark)
target_compile_options(bench_camera PRIVATE ${MASTSIM_WARNINGS})

# One benchmark program per file bench/bench_<name>.cpp beyond the camera one.
foreach(name pointing calib)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_${name}.cpp)
    add_executable(bench_${name} bench_${name}.cpp)
    target_link_libraries(bench_${name} PRIVATE mastsim_harness benchmark::benchmark)
    target_compile_options(bench_${name} PRIVATE ${MASTSIM_WARNINGS})
  endif()
endforeach()
