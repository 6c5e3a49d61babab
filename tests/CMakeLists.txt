find_package(GTest REQUIRED)
find_package(Ceres REQUIRED)
include(GoogleTest)

# Instrumented builds (scripts/sanitize.sh) run every program several times slower: the time
# limits of the tests that run whole commands are multiplied by MASTSIM_TEST_TIME_SCALE, which
# those tests' scripts also read from their environment for their own per-command limits.
set(MASTSIM_TEST_TIME_SCALE 1 CACHE STRING "multiplier of the script tests' time limits (sanitizer builds)")
if(NOT MASTSIM_TEST_TIME_SCALE MATCHES "^[1-9][0-9]*$")
  message(FATAL_ERROR "MASTSIM_TEST_TIME_SCALE must be a positive integer, not '${MASTSIM_TEST_TIME_SCALE}'")
endif()
function(mastsim_test_timeout test seconds)
  math(EXPR scaled "${seconds} * ${MASTSIM_TEST_TIME_SCALE}")
  set_tests_properties(${test} PROPERTIES TIMEOUT ${scaled})
  set_property(TEST ${test} APPEND PROPERTY ENVIRONMENT "MASTSIM_TEST_TIME_SCALE=${MASTSIM_TEST_TIME_SCALE}")
endfunction()

# One test program per folder (tests/<folder>/*_test.cpp), registered with CTest.
function(mastsim_test folder)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cpp")
  if(NOT sources)
    return()
  endif()
  set(target test_${folder})
  add_executable(${target} ${sources})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  # Build time (docs/building.md): the test code itself is compiled at -O1, and a folder's files
  # a few at a time as one translation unit, so GoogleTest's, Eigen's and the project's headers
  # are parsed and instantiated once per batch. The libraries under test keep their own levels.
  target_compile_options(${target} PRIVATE ${MASTSIM_WARNINGS} -O1)
  mastsim_unity(${target})
  target_compile_definitions(${target} PRIVATE
    MASTSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MASTSIM_BINARY="$<TARGET_FILE:mastsim>")
  gtest_discover_tests(${target} WORKING_DIRECTORY ${PROJECT_BINARY_DIR} DISCOVERY_TIMEOUT 60)
endfunction()

mastsim_test(core DEPS mastsim_core)
mastsim_test(geometry DEPS mastsim_geometry)
mastsim_test(camera DEPS mastsim_camera Ceres::ceres)
# apriltag-utils: the image_u8 helpers (libapriltag itself exports only the detector and families).
mastsim_test(scenes DEPS mastsim_scenes apriltag::apriltag-utils)
mastsim_test(harness DEPS mastsim_harness)
mastsim_test(cli DEPS mastsim_camera mastsim_io mastsim_scenes)
mastsim_test(e2e DEPS mastsim_io mastsim_render)
mastsim_test(io DEPS mastsim_io)
mastsim_test(render DEPS mastsim_render)
# The scene export read back by tinygltf (compiled once, in mastsim_scenes).
target_include_directories(test_render SYSTEM PRIVATE ${MASTSIM_TINYGLTF_INCLUDE_DIR} ${MASTSIM_STB_INCLUDE_DIR})
mastsim_test(rover DEPS mastsim_rover)
mastsim_test(calib DEPS mastsim_calib mastsim_render mastsim_harness)
mastsim_test(pointing DEPS mastsim_pointing mastsim_harness Ceres::ceres)
mastsim_test(match DEPS mastsim_match mastsim_render mastsim_harness)
mastsim_test(handoff DEPS mastsim_handoff mastsim_harness)
mastsim_test(tracking DEPS mastsim_tracking mastsim_harness)
# The GoogleTest helpers (testing/): each assertion passing on truth and failing, with its
# message, on a perturbed input (gtest-spi.h).
mastsim_test(testing DEPS mastsim_testing)
# The fuzz targets' findings (tests/data/fuzz-regressions/<target>/) replayed through the normal
# build by the targets' own bodies (fuzz/, docs/fuzzing.md): seconds, not a fuzzing run.
mastsim_test(fuzz DEPS mastsim_harness)
target_sources(test_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/fuzz/fuzz_targets.cpp ${PROJECT_SOURCE_DIR}/fuzz/fuzz_files.cpp)
foreach(t test_cli test_e2e)
  if(TARGET ${t})
    add_dependencies(${t} mastsim)
  endif()
endforeach()

# The installed package (cmake/package.cmake) used as another project would: install into a
# temporary prefix, build examples/downstream/ against it (CMAKE_PREFIX_PATH only), run its tests.
add_test(NAME downstream_package
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package/downstream_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
# Started first (COST): two minutes on two cores, it overlaps the rest instead of ending last.
set_tests_properties(downstream_package PROPERTIES COST 10000)
mastsim_test_timeout(downstream_package 600)

# Independent cross-check against mrcal (Debian's python3-mrcal, run by the system python).
add_test(NAME mrcal_crosscheck
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/camera/mrcal_crosscheck.py
          --mastsim $<TARGET_FILE:mastsim>)
set_property(TEST mrcal_crosscheck APPEND PROPERTY ENVIRONMENT "MASTSIM_TEST_TIME_SCALE=${MASTSIM_TEST_TIME_SCALE}")

# The Python module (python/, docs/python.md) from Debian's python3 with pytest: its vectorised
# projection against the CLI's scalar path, round trips, Jacobians, model files through mrcal's
# reader, errors (tests/python/).
if(TARGET mastsim_python)
  add_test(NAME python
    COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python PROPERTIES ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;MASTSIM_EXE=${PROJECT_BINARY_DIR}/mastsim;PYTHONDONTWRITEBYTECODE=1")
  mastsim_test_timeout(python 300)
endif()

# The scene export opens in Blender: Debian's Blender imports the .glb with its own glTF importer
# and renders it with Cycles (tests/blender/, docs/render.md "Export to glTF").
find_program(MASTSIM_BLENDER blender)
if(MASTSIM_BLENDER)
  add_test(NAME blender_import
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/blender/blender_import_test.py
            --mastsim $<TARGET_FILE:mastsim> --blender ${MASTSIM_BLENDER})
  mastsim_test_timeout(blender_import 300)
else()
  message(WARNING "blender not found: the blender_import test is not registered (scripts/install-deps.sh installs it)")
endif()

# `pip install .` into a virtual environment with Debian's tools (pyproject.toml, setup.py,
# docs/python.md "Installing with pip"), reusing this build folder.
if(TARGET mastsim_python)
  add_test(NAME pip_install
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python/pip_install_test.py
            --source ${PROJECT_SOURCE_DIR} --build ${PROJECT_BINARY_DIR})
  mastsim_test_timeout(pip_install 300)
endif()

# The demo's one-page report (scripts/demo_report.py) made from small real outputs and opened in
# headless Chromium: its tables and embedded PNGs in the rendered DOM, no console errors; its
# self-test shows the checks catching a deliberate console error and an undecodable image.
add_test(NAME report_html
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/e2e/report_html_test.py
          --mastsim $<TARGET_FILE:mastsim> --script ${PROJECT_SOURCE_DIR}/scripts/demo_report.py)
mastsim_test_timeout(report_html 300)

# A user's clone has only the repository: no tracked file may refer to a path outside it
# (scripts/check-outside-paths.py); its self-test shows it catching a deliberate reference.
add_test(NAME outside_paths
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check-outside-paths.py --root ${PROJECT_SOURCE_DIR})
add_test(NAME outside_paths_self_test
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check-outside-paths.py --self-test)

# The scan `make demo` ends with (scripts/check-finite.py): no NaN, infinity or unexplained null
# in an output's JSON or CSV; its self-test shows it catching each kind and passing finite files.
add_test(NAME finite_outputs_self_test
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check-finite.py --self-test)

# The layer rule: solvers never include the renderer, the scenes or the harness
# (scripts/check-layers.py); its self-test shows it catching a deliberate violation.
add_test(NAME layers
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check-layers.py --root ${PROJECT_SOURCE_DIR})
add_test(NAME layers_self_test
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check-layers.py --self-test)

# A campaign on a real Slurm that the test brings up (tests/slurm/slurm_test.sh, docs/scale-out.md):
# munged, slurmctld and slurmd on this host in a private folder, a dataset campaign as a 3-task
# array with its dependent merge, then one task cancelled mid-run and re-submitted; each merged
# dataset against a single-machine run, byte for byte. It fails, with the daemons' own logs,
# when they cannot start. Its own deadline (200 s) comes before this TIMEOUT, so that it always
# stops its daemons itself. `make test-slurm` runs it alone.
add_test(NAME slurm_campaign
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm_test.sh $<TARGET_FILE:mastsim> ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm_campaign PROPERTIES TIMEOUT 300 LABELS slurm COST 5000)
