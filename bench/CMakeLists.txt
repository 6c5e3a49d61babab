find_package(benchmark REQUIRED)

add_executable(bench_camera bench_camera.cpp)
target_link_libraries(bench_camera PRIVATE mastsim_camera benchmark::benchmark)
target_compile_options(bench_camera PRIVATE ${MASTSIM_WARNINGS})
