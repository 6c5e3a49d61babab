# libFuzzer targets (docs/fuzzing.md), one executable per parser or reader: fuzz_<target>.
# Configured only with -DMASTSIM_BUILD_FUZZ=ON by scripts/fuzz.sh (clang 14; the project's code
# compiled with -fsanitize=fuzzer-no-link,address,undefined, the executables linked with
# -fsanitize=fuzzer,address,undefined). `make test` replays their findings through the normal
# build instead (tests/fuzz/).
set(MASTSIM_FUZZ_TARGETS model_file scene_json plan_json gltf dataset calibration handoff_csv)
# The targets' bodies, with the two readers that live in heavy libraries compiled in directly:
# the calibration folder's (calib/, whose fits take minutes to compile) and the handoff scorer's
# (harness/, above the renderer).
add_library(mastsim_fuzz_targets STATIC fuzz_targets.cpp fuzz_files.cpp
  ${PROJECT_SOURCE_DIR}/calib/calibration_files.cpp
  ${PROJECT_SOURCE_DIR}/harness/handoff_score.cpp ${PROJECT_SOURCE_DIR}/harness/plot.cpp)
target_link_libraries(mastsim_fuzz_targets PUBLIC mastsim_scenes mastsim_io mastsim_camera ${OpenCV_LIBS})
target_include_directories(mastsim_fuzz_targets SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(mastsim_fuzz_targets PRIVATE MASTSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_custom_target(fuzz_all)
foreach(t ${MASTSIM_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_main.cpp)
  target_compile_definitions(fuzz_${t} PRIVATE MASTSIM_FUZZ_TARGET=${t})
  target_link_libraries(fuzz_${t} PRIVATE mastsim_fuzz_targets)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
  set_target_properties(fuzz_${t} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
  add_dependencies(fuzz_all fuzz_${t})
endforeach()
