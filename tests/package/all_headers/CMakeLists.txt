# Part of CTest downstream_package (tests/package/downstream_test.sh): every installed public
# header compiles with only the installed targets' usage requirements: one translation unit per
# layer, including all of the layer's headers, linked against that layer's target alone. A header
# that includes one not installed, or a dependency a target does not carry, fails here. (One unit
# per layer, not per header: 13 compiles instead of 74, a minute less of `make test`.)
cmake_minimum_required(VERSION 3.25)
project(mastsim_all_headers LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(mastsim 0.1 REQUIRED)
list(GET CMAKE_PREFIX_PATH 0 prefix)  # the install being checked
set(include_root ${prefix}/include/mastsim)
file(GLOB layers RELATIVE ${include_root} ${include_root}/*)
foreach(layer ${layers})
  file(GLOB headers RELATIVE ${include_root} ${include_root}/${layer}/*.hpp)
  set(text "")
  foreach(h ${headers})
    string(APPEND text "#include \"${h}\"\n")
  endforeach()
  file(WRITE ${CMAKE_BINARY_DIR}/tu/${layer}.cpp "${text}int main() { return 0; }\n")
  add_executable(headers_${layer} ${CMAKE_BINARY_DIR}/tu/${layer}.cpp)
  target_link_libraries(headers_${layer} PRIVATE mastsim::${layer})
endforeach()
