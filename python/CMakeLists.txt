# The `mastsim` Python module (docs/python.md), built into <build>/python so that
# `PYTHONPATH=<build>/python python3 -c "import mastsim"` works after `make build`.
file(GLOB python_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
# NO_EXTRAS: no link-time optimisation of the module's own files (it only doubles their compile
# time: the loops' code is the camera layer's templates, compiled here at -O3 like camera/) and no
# strip.
pybind11_add_module(mastsim_python NO_EXTRAS ${python_sources})
set_target_properties(mastsim_python PROPERTIES
  OUTPUT_NAME mastsim
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
target_link_libraries(mastsim_python PRIVATE mastsim_harness mastsim_testing TBB::tbb)
target_compile_options(mastsim_python PRIVATE ${MASTSIM_WARNINGS})
