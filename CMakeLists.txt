cmake_minimum_required(VERSION 3.25)
project(mastsim VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Static libraries also go into the OpenImageIO module (io/oiio/).
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(MASTSIM_WERROR "Treat warnings as errors (on in CI)" OFF)
option(MASTSIM_BUILD_TESTS "Build the tests" ON)
option(MASTSIM_BUILD_BENCH "Build the benchmarks" ON)
option(MASTSIM_BUILD_FUZZ "Build the libFuzzer targets (clang; scripts/fuzz.sh, docs/fuzzing.md)" OFF)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(apriltag 3 REQUIRED)
find_package(OpenImageIO REQUIRED)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)

# -Wno-restrict: GCC 12 reports false positives on std::string concatenation at -O3 (GCC PR 105329).
set(MASTSIM_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wno-restrict)
if(MASTSIM_WERROR)
  list(APPEND MASTSIM_WARNINGS -Werror)
endif()

# Build time (docs/building.md): a target's files are compiled a few at a time as one translation
# unit (CMake's unity build), so the headers they share (Eigen, Ceres, nlohmann/json, CLI11) are
# parsed and instantiated once per batch. Files that are each a long compile of their own stay
# alone (MASTSIM_UNITY_SKIP), so the two cores can share them.
set(MASTSIM_UNITY_BATCH 4 CACHE STRING "source files per translation unit (1: no unity build)")
set(MASTSIM_UNITY_SKIP calib/mast_fit.cpp calib/cahvor_fit.cpp scenes/gltf.cpp)
function(mastsim_unity target)
  set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${MASTSIM_UNITY_BATCH})
endfunction()
foreach(f ${MASTSIM_UNITY_SKIP})
  set_source_files_properties(${PROJECT_SOURCE_DIR}/${f} PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
endforeach()
# scenes/gltf.cpp compiles tinygltf's and stb's implementations: file I/O, not a hot loop, and
# half a minute at -O3.
set_source_files_properties(${PROJECT_SOURCE_DIR}/scenes/gltf.cpp PROPERTIES COMPILE_OPTIONS -O1)
# Optimisation: -O3 (Release) where the renderer's inner loop is (camera models, ray tables, the
# tracer), -O2 elsewhere: a fifth less compile time, and the calibration runs as fast (measured
# in docs/building.md). Neither changes floating-point results (no -ffast-math, no FMA contraction).
set(MASTSIM_O3_FOLDERS core geometry camera render)
function(mastsim_optimise target folder)
  if(NOT folder IN_LIST MASTSIM_O3_FOLDERS AND CMAKE_BUILD_TYPE STREQUAL "Release")
    target_compile_options(${target} PRIVATE -O2)
  endif()
endfunction()

# Installed layout (cmake/package.cmake): headers under include/mastsim/<folder>/, so a user's
# #include "camera/camera_model.hpp" reads as in this tree.
set(MASTSIM_INSTALL_INCLUDEDIR include/mastsim)

# One library target per top-level folder: mastsim_<folder>, built from <folder>/*.cpp.
# A folder depends only on the folders listed in DEPS (see docs/architecture.md for the layers).
function(mastsim_library folder)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/${folder}/*.cpp")
  set(target mastsim_${folder})
  if(sources)
    add_library(${target} STATIC ${sources})
    target_include_directories(${target} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                                                $<INSTALL_INTERFACE:${MASTSIM_INSTALL_INCLUDEDIR}>)
    target_link_libraries(${target} PUBLIC ${ARG_DEPS})
    target_compile_options(${target} PRIVATE ${MASTSIM_WARNINGS})
    # The hot folders stay one file per unit: in a unity unit GCC's inlining budget is shared, and
    # the renderer lost its texture lookup's inlining (Mesh::albedo_at, 12 % of a frame).
    if(NOT folder IN_LIST MASTSIM_O3_FOLDERS)
      mastsim_unity(${target})
    endif()
    mastsim_optimise(${target} ${folder})
  else()
    add_library(${target} INTERFACE)
    target_include_directories(${target} INTERFACE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                                                   $<INSTALL_INTERFACE:${MASTSIM_INSTALL_INCLUDEDIR}>)
    target_link_libraries(${target} INTERFACE ${ARG_DEPS})
  endif()
endfunction()

configure_file(core/version.hpp.in ${PROJECT_BINARY_DIR}/generated/core/version.hpp @ONLY)

mastsim_library(core DEPS)
target_include_directories(mastsim_core PUBLIC $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>)
mastsim_library(geometry DEPS mastsim_core Eigen3::Eigen)
mastsim_library(camera DEPS mastsim_geometry)
mastsim_library(rover DEPS mastsim_camera)
mastsim_library(io DEPS mastsim_rover nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
# OpenImageIO lives in a module loaded on first use (io/image_io.cpp explains why).
add_library(mastsim_oiio MODULE io/oiio/image_io_oiio.cpp)
target_link_libraries(mastsim_oiio PRIVATE mastsim_core OpenImageIO::OpenImageIO)
target_include_directories(mastsim_oiio PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(mastsim_oiio PRIVATE ${MASTSIM_WARNINGS})
set_target_properties(mastsim_oiio PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
# Where io/image_io.cpp looks for it: beside the executable, in <prefix>/lib/mastsim for
# <prefix>/bin/mastsim (the installed binary), on the program's run path (a user's program:
# mastsimConfig.cmake adds <prefix>/lib/mastsim to it), then in this build tree.
set(MASTSIM_INSTALL_MODULEDIR lib/mastsim)
target_compile_definitions(mastsim_io PRIVATE MASTSIM_OIIO_MODULE="${PROJECT_BINARY_DIR}/libmastsim_oiio.so"
  MASTSIM_OIIO_MODULE_DIR="${MASTSIM_INSTALL_MODULEDIR}")
add_dependencies(mastsim_io mastsim_oiio)
# The built-in plans (scenes/plans/*.json) are compiled into mastsim_scenes.
file(GLOB plan_files CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/scenes/plans/*.json")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${plan_files})
set(builtin_plans "")
foreach(f ${plan_files})
  get_filename_component(plan_name ${f} NAME_WE)
  file(READ ${f} plan_text)
  string(APPEND builtin_plans "{\"${plan_name}\", R\"mastsim_plan(${plan_text})mastsim_plan\"},\n")
endforeach()
file(CONFIGURE OUTPUT ${PROJECT_BINARY_DIR}/generated/scenes/builtin_plans.inc CONTENT "${builtin_plans}" @ONLY)
mastsim_library(scenes DEPS mastsim_io nlohmann_json::nlohmann_json)
# glTF I/O: tinygltf (with nlohmann json) and stb_image/stb_image_write, header-only; their
# implementations are compiled once, in scenes/gltf.cpp. tiny_gltf.h includes <stb_image.h>.
find_path(MASTSIM_TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)
find_path(MASTSIM_STB_INCLUDE_DIR stb_image.h PATH_SUFFIXES stb REQUIRED)
target_include_directories(mastsim_scenes SYSTEM PRIVATE
  ${MASTSIM_TINYGLTF_INCLUDE_DIR} ${MASTSIM_STB_INCLUDE_DIR})
target_link_libraries(mastsim_scenes PRIVATE nlohmann_json::nlohmann_json)
# The real AprilTag library (Debian libapriltag-dev ships a CMake config, imported target apriltag::apriltag):
# scenes/apriltag.cpp reads its tag36h11 family tables, and the tests run its detector.
if(TARGET mastsim_scenes)
  get_target_property(_scenes_type mastsim_scenes TYPE)
  if(_scenes_type STREQUAL "INTERFACE_LIBRARY")
    target_link_libraries(mastsim_scenes INTERFACE apriltag::apriltag)
  else()
    target_link_libraries(mastsim_scenes PUBLIC apriltag::apriltag)
  endif()
endif()
mastsim_library(render DEPS mastsim_scenes mastsim_io embree TBB::tbb)
find_package(Ceres REQUIRED)
mastsim_library(calib DEPS mastsim_camera mastsim_io Ceres::ceres)
# calib/detect.cpp: OpenCV (homographies) and the real AprilTag detector.
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d)
target_link_libraries(mastsim_calib PUBLIC ${OpenCV_LIBS} apriltag::apriltag)
target_include_directories(mastsim_calib SYSTEM PUBLIC $<BUILD_INTERFACE:${OpenCV_INCLUDE_DIRS}>)
mastsim_library(pointing DEPS mastsim_rover)
# The image matcher that pointing, handoff and tracking share (NCC search, Lucas-Kanade).
mastsim_library(match DEPS mastsim_camera ${OpenCV_LIBS})
target_include_directories(mastsim_match SYSTEM PUBLIC $<BUILD_INTERFACE:${OpenCV_INCLUDE_DIRS}>)
# Camera handoff: a solver (images, models, joints; never the renderer). OpenCV's StereoSGBM
# (calib3d) and findTransformECC (video).
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d video)
mastsim_library(handoff DEPS mastsim_match mastsim_pointing mastsim_io opencv_calib3d opencv_video)
# Visual target tracking: a solver (images, models, the rover's motion estimate; never the renderer).
mastsim_library(tracking DEPS mastsim_match mastsim_pointing mastsim_handoff)
mastsim_library(harness DEPS mastsim_render mastsim_calib mastsim_pointing mastsim_match mastsim_handoff mastsim_tracking mastsim_camera
  nlohmann_json::nlohmann_json)
# GoogleTest helpers for image-in-the-loop tests (docs/testing.md): above the renderer, beside
# the harness; a user's tests link mastsim::testing.
find_package(GTest REQUIRED)
mastsim_library(testing DEPS mastsim_render mastsim_scenes mastsim_io GTest::gtest GTest::gmock)

file(GLOB cli_sources CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/cli/*.cpp")
add_executable(mastsim ${cli_sources})
target_link_libraries(mastsim PRIVATE mastsim_harness CLI11::CLI11)
target_compile_options(mastsim PRIVATE ${MASTSIM_WARNINGS})
mastsim_unity(mastsim)
mastsim_optimise(mastsim cli)
set_target_properties(mastsim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

include(cmake/package.cmake)

# The `mastsim` Python module (python/, docs/python.md) for Debian's python3 (numpy and mrcal are
# its packages), into <build>/python. On by default when pybind11 and the Python headers are found.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module)
if(Python3_FOUND)
  find_package(pybind11 CONFIG)
endif()
if(Python3_FOUND AND pybind11_FOUND)
  set(_python_default ON)
else()
  set(_python_default OFF)
endif()
option(MASTSIM_BUILD_PYTHON "Build the mastsim Python module (pybind11)" ${_python_default})
if(MASTSIM_BUILD_PYTHON)
  if(NOT (Python3_FOUND AND pybind11_FOUND))
    message(FATAL_ERROR "MASTSIM_BUILD_PYTHON needs Python 3 development files and pybind11 "
                        "(Debian: python3-dev pybind11-dev; scripts/install-deps.sh)")
  endif()
  add_subdirectory(python)
endif()

if(MASTSIM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MASTSIM_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(MASTSIM_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
