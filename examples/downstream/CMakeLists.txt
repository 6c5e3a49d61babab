# A project that uses mastsim the way another team would: only the installed package, found with
# CMAKE_PREFIX_PATH=<prefix> (or nothing, after `apt install ./mastsim_*.deb`).
cmake_minimum_required(VERSION 3.25)
project(mastsim_downstream LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(mastsim 0.1 REQUIRED)
# The code under test: OpenCV's own dot-grid detector (calib3d, with features2d's blob detector).
find_package(OpenCV REQUIRED COMPONENTS core imgproc features2d calib3d)
find_package(GTest REQUIRED)

enable_testing()
add_executable(board_test board_test.cpp)
target_link_libraries(board_test PRIVATE mastsim::testing opencv_calib3d opencv_features2d GTest::gtest_main)
# For the package's own check (the last test): the module the installed package names.
target_compile_definitions(board_test PRIVATE MASTSIM_EXPECTED_OIIO_MODULE="${mastsim_OIIO_MODULE}")
include(GoogleTest)
gtest_discover_tests(board_test)
