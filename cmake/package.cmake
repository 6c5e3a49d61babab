# The installed CMake package and the Debian package (docs/testing.md, "The package").
#
# `cmake --install build --prefix P` gives
#   P/bin/mastsim                      the command-line tool
#   P/lib/libmastsim_<layer>.a         one static library per exported layer
#   P/lib/mastsim/libmastsim_oiio.so   the OpenImageIO module (loaded at run time, io/image_io.cpp)
#   P/include/mastsim/<layer>/*.hpp    the public headers
#   P/lib/cmake/mastsim/               mastsimConfig.cmake, its version file, the exported targets
# A user writes find_package(mastsim 0.1 REQUIRED) and links mastsim::<layer>.
include(CMakePackageConfigHelpers)

# The exported layers: the ones a user links (camera, rover, render, calib, pointing, handoff,
# tracking, testing) and those they are built on. The harness and the CLI stay internal: the
# binary is installed, its campaign code is not a library API.
set(MASTSIM_EXPORTED_LAYERS core geometry camera rover io scenes render match calib pointing handoff tracking testing)

# Public headers: every header of an exported layer except the internals behind its API, which
# say so in their first lines ("// Internal to <folder>/: ..."; scripts/check-layers.py checks
# that no public header includes one).
foreach(layer ${MASTSIM_EXPORTED_LAYERS})
  set_target_properties(mastsim_${layer} PROPERTIES EXPORT_NAME ${layer})
  file(GLOB headers CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/${layer}/*.hpp")
  foreach(h ${headers})
    file(STRINGS ${h} head LIMIT_COUNT 4)
    if(NOT head MATCHES "// Internal to ")
      install(FILES ${h} DESTINATION ${MASTSIM_INSTALL_INCLUDEDIR}/${layer})
    endif()
  endforeach()
  list(APPEND MASTSIM_EXPORTED_TARGETS mastsim_${layer})
endforeach()
# Generated public header (the version); the built-in plans (.inc) are compiled into
# mastsim_scenes and included by no header, so they are not installed.
install(FILES ${PROJECT_BINARY_DIR}/generated/core/version.hpp DESTINATION ${MASTSIM_INSTALL_INCLUDEDIR}/core)

install(TARGETS ${MASTSIM_EXPORTED_TARGETS} EXPORT mastsimTargets
  ARCHIVE DESTINATION lib
  INCLUDES DESTINATION ${MASTSIM_INSTALL_INCLUDEDIR})
install(TARGETS mastsim RUNTIME DESTINATION bin)
install(TARGETS mastsim_oiio LIBRARY DESTINATION ${MASTSIM_INSTALL_MODULEDIR})
install(EXPORT mastsimTargets NAMESPACE mastsim:: DESTINATION lib/cmake/mastsim FILE mastsimTargets.cmake)

configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/mastsimConfig.cmake.in
  ${PROJECT_BINARY_DIR}/package/mastsimConfig.cmake
  INSTALL_DESTINATION lib/cmake/mastsim
  PATH_VARS MASTSIM_INSTALL_MODULEDIR)
# 0.x: a minor version may change the API, so 0.1 accepts 0.1.* only.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/package/mastsimConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/package/mastsimConfig.cmake ${PROJECT_BINARY_DIR}/package/mastsimConfigVersion.cmake
  DESTINATION lib/cmake/mastsim)

# The Debian package (`make package`): the same install tree under /usr. Its dependencies are the
# packages scripts/install-deps.sh lists in RUNTIME_PACKAGES, read here so the list is kept once.
file(STRINGS ${PROJECT_SOURCE_DIR}/scripts/install-deps.sh deps_text)
set(in_runtime OFF)
set(MASTSIM_DEB_DEPENDS "")
foreach(line IN LISTS deps_text)
  if(line MATCHES "^RUNTIME_PACKAGES=\\(")
    set(in_runtime ON)
  elseif(in_runtime AND line MATCHES "^\\)")
    set(in_runtime OFF)
  elseif(in_runtime)
    string(REGEX REPLACE "#.*" "" line "${line}")
    string(REGEX MATCHALL "[a-z0-9][a-z0-9.+-]+" names "${line}")
    list(APPEND MASTSIM_DEB_DEPENDS ${names})
  endif()
endforeach()
if(NOT MASTSIM_DEB_DEPENDS)
  message(FATAL_ERROR "scripts/install-deps.sh: no RUNTIME_PACKAGES list found")
endif()
list(JOIN MASTSIM_DEB_DEPENDS ", " CPACK_DEBIAN_PACKAGE_DEPENDS)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME mastsim)
set(CPACK_PACKAGE_VENDOR "mastsim")
set(CPACK_PACKAGE_CONTACT "mastsim maintainers")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Synthetic images with exact truth for rover mast cameras (CAHV/CAHVOR/CAHVORE)")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
include(CPack)
