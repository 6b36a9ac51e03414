# filter_fairspline: fairspline's bridge plugin for MeshLab, built out of MeshLab's tree.
# Laid out like MeshLab's filter_sample; the catalogue header is generated from fairspline.app.catalogue.
# One source, three flavours (FAIRSPLINE_FLAVOUR):
#   2020.09  Debian's MeshLab 2020.09: MESHLAB_SRC = its source, MESHLAB_COMMON_LIB = the installed
#            libmeshlab-common.so
#   single   the MeshLab 2025.07 GUI: MESHLAB_SRC = MeshLab d876376, MESHLAB_COMMON_LIB = that build's
#            libmeshlab-common.so (also builds fairspline-meshlab-run, a meshlabserver-like host)
#   double   the pymeshlab 2025.7 wheel: MESHLAB_SRC = MeshLab d876376, MESHLAB_COMMON_LIB = the wheel's
#            pymeshlab/lib/libmeshlab-common.so; links the wheel's own Qt 5.15 libraries beside it
#   cmake -S plugin/meshlab -B build -DFAIRSPLINE_FLAVOUR=double -DMESHLAB_SRC=... -DMESHLAB_COMMON_LIB=...
# (scripts/install-meshlab-plugin does all of this.)
cmake_minimum_required(VERSION 3.13)
project(filter_fairspline CXX)

set(FAIRSPLINE_FLAVOUR "2020.09" CACHE STRING "2020.09, single (MeshLab 2025.07 GUI) or double (pymeshlab wheel)")
set_property(CACHE FAIRSPLINE_FLAVOUR PROPERTY STRINGS 2020.09 single double)
set(MESHLAB_SRC "" CACHE PATH "MeshLab source tree (with src/common and vcglib)")
set(MESHLAB_COMMON_LIB "" CACHE FILEPATH "the libmeshlab-common.so the plugin will be loaded by")
set(FAIRSPLINE_PYTHON "python3" CACHE STRING "interpreter the plugin runs by default (FAIRSPLINE_PYTHON overrides at run time)")
set(FAIRSPLINE_PYTHONPATH "${CMAKE_CURRENT_SOURCE_DIR}/.." CACHE PATH "folder holding the fairspline package (FAIRSPLINE_PYTHONPATH overrides)")
set(FAIRSPLINE_TIMEOUT 600 CACHE STRING "default timeout of one run in seconds (FAIRSPLINE_TIMEOUT overrides)")
set(FAIRSPLINE_GENERATOR_PYTHON "${FAIRSPLINE_PYTHON}" CACHE STRING "interpreter that generates the catalogue header")

if(FAIRSPLINE_FLAVOUR STREQUAL "2020.09")
  set(MESHLAB_API 2020)
  set(MESHLAB_SCALAR float)
elseif(FAIRSPLINE_FLAVOUR STREQUAL "single")
  set(MESHLAB_API 2022)
  set(MESHLAB_SCALAR float)
elseif(FAIRSPLINE_FLAVOUR STREQUAL "double")
  set(MESHLAB_API 2022)
  set(MESHLAB_SCALAR double)
else()
  message(FATAL_ERROR "FAIRSPLINE_FLAVOUR=${FAIRSPLINE_FLAVOUR}: choose 2020.09, single or double")
endif()
if(MESHLAB_API EQUAL 2022 AND NOT EXISTS "${MESHLAB_SRC}/src/common/plugins/interfaces/filter_plugin.h")
  message(FATAL_ERROR "MESHLAB_SRC=${MESHLAB_SRC} is not a MeshLab 2022+ source tree")
endif()
if(MESHLAB_API EQUAL 2020 AND NOT EXISTS "${MESHLAB_SRC}/src/common/interfaces.h")
  message(FATAL_ERROR "MESHLAB_SRC=${MESHLAB_SRC} is not a MeshLab 2020.09 source tree")
endif()
if(NOT EXISTS "${MESHLAB_COMMON_LIB}")
  message(FATAL_ERROR "MESHLAB_COMMON_LIB=${MESHLAB_COMMON_LIB} does not exist")
endif()

# vcglib sits at the top of the 2020.09 source, under src/ from 2022.02 on
if(EXISTS "${MESHLAB_SRC}/src/vcglib/vcg")
  set(VCGLIB "${MESHLAB_SRC}/src/vcglib")
else()
  set(VCGLIB "${MESHLAB_SRC}/vcglib")
endif()
set(EXTRA_DEFS "")
if(MESHLAB_API EQUAL 2022)
  # the plugin manager compares the first 6 characters of this with its own, and the precision
  file(READ "${MESHLAB_SRC}/ML_VERSION" ML_VERSION)
  string(STRIP "${ML_VERSION}" ML_VERSION)
  if(MESHLAB_SCALAR STREQUAL "double")
    set(ML_VERSION "${ML_VERSION}d")
  endif()
  set(EXTRA_DEFS MESHLAB_VERSION=${ML_VERSION})
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_AUTOMOC ON)
find_package(Qt5 REQUIRED COMPONENTS Core Gui Widgets OpenGL Xml)
find_package(Eigen3 REQUIRED NO_MODULE)

set(CATALOGUE_H "${CMAKE_CURRENT_BINARY_DIR}/fairspline_catalogue.h")
file(GLOB_RECURSE CATALOGUE_DEPS "${FAIRSPLINE_PYTHONPATH}/fairspline/app/*.py")
add_custom_command(
  OUTPUT "${CATALOGUE_H}"
  COMMAND "${FAIRSPLINE_GENERATOR_PYTHON}" "${CMAKE_CURRENT_SOURCE_DIR}/gen_catalogue.py"
          --python "${FAIRSPLINE_GENERATOR_PYTHON}" "--pythonpath=${FAIRSPLINE_PYTHONPATH}" --output "${CATALOGUE_H}"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/gen_catalogue.py" ${CATALOGUE_DEPS}
  COMMENT "Generating fairspline_catalogue.h from fairspline.app.catalogue")

# the filters (filter_fairspline), the engine runners: in-process Python (fairspline_inprocess) or a
# subprocess (fairspline_bridge), and the spellings that differ between MeshLab versions (fairspline_compat.h)
set(SOURCES filter_fairspline.cpp fairspline_bridge.cpp fairspline_inprocess.cpp "${VCGLIB}/wrap/ply/plylib.cpp")
set(HEADERS filter_fairspline.h fairspline_bridge.h fairspline_compat.h "${CATALOGUE_H}")

add_library(filter_fairspline MODULE ${SOURCES} ${HEADERS})
set(ML_INCLUDES "${MESHLAB_SRC}/src" "${MESHLAB_SRC}/src/common" "${VCGLIB}")
if(EXISTS "${MESHLAB_SRC}/src/external/glew-2.2.0/include")
  list(APPEND ML_INCLUDES "${MESHLAB_SRC}/src/external/glew-2.2.0/include")
endif()
target_include_directories(filter_fairspline PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR} ${ML_INCLUDES})
set(PLUGIN_DEFS MESHLAB_SCALAR=${MESHLAB_SCALAR} FAIRSPLINE_MESHLAB_API=${MESHLAB_API} ${EXTRA_DEFS}
  FAIRSPLINE_DEFAULT_PYTHON="${FAIRSPLINE_PYTHON}"
  FAIRSPLINE_DEFAULT_PYTHONPATH="${FAIRSPLINE_PYTHONPATH}"
  FAIRSPLINE_DEFAULT_TIMEOUT=${FAIRSPLINE_TIMEOUT})
target_compile_definitions(filter_fairspline PRIVATE ${PLUGIN_DEFS})
# vcglib and Qt 5.15 deprecations are not ours to fix
set(QUIET_WARNINGS -Wall -Wno-deprecated-declarations -Wno-deprecated-copy -Wno-class-memaccess
    -Wno-unused-parameter -Wno-sign-compare -Wno-unused-variable -Wno-unused-but-set-variable
    -Wno-misleading-indentation -Wno-ignored-attributes -Wno-int-in-bool-context)
target_compile_options(filter_fairspline PRIVATE ${QUIET_WARNINGS})

if(FAIRSPLINE_FLAVOUR STREQUAL "double")
  # Debian's Qt 5.15 headers, the wheel's Qt 5.15 libraries (Qt checks major.minor only), nothing of
  # the system Qt at run time: pymeshlab has already loaded its own
  get_filename_component(WHEEL_LIB "${MESHLAB_COMMON_LIB}" DIRECTORY)
  foreach(m Core Gui Widgets OpenGL Xml)
    if(NOT EXISTS "${WHEEL_LIB}/libQt5${m}.so.5")
      message(FATAL_ERROR "${WHEEL_LIB}/libQt5${m}.so.5 is missing: MESHLAB_COMMON_LIB must be the wheel's pymeshlab/lib/libmeshlab-common.so")
    endif()
    target_include_directories(filter_fairspline SYSTEM PRIVATE ${Qt5${m}_INCLUDE_DIRS})
    target_compile_definitions(filter_fairspline PRIVATE ${Qt5${m}_DEFINITIONS})
    list(APPEND WHEEL_QT "${WHEEL_LIB}/libQt5${m}.so.5")
  endforeach()
  target_compile_options(filter_fairspline PRIVATE -fPIC)
  target_link_libraries(filter_fairspline PRIVATE "${MESHLAB_COMMON_LIB}" ${WHEEL_QT} Eigen3::Eigen ${CMAKE_DL_LIBS})
  target_link_options(filter_fairspline PRIVATE -Wl,--no-undefined)
  set_target_properties(filter_fairspline PROPERTIES BUILD_RPATH "${WHEEL_LIB}" INSTALL_RPATH "${WHEEL_LIB}"
                        SKIP_BUILD_RPATH FALSE BUILD_WITH_INSTALL_RPATH TRUE)
else()
  target_link_libraries(filter_fairspline PRIVATE "${MESHLAB_COMMON_LIB}"
    Qt5::Core Qt5::Gui Qt5::Widgets Qt5::OpenGL Qt5::Xml Eigen3::Eigen ${CMAKE_DL_LIBS})
  if(MESHLAB_API EQUAL 2020)
    target_link_libraries(filter_fairspline PRIVATE GLEW)
  endif()
endif()

if(FAIRSPLINE_FLAVOUR STREQUAL "single")
  # a small meshlabserver for MeshLab 2025.07 (which has none): loads plugins through the built
  # libmeshlab-common's PluginManager, opens a mesh, applies filters or a FilterScript, saves layers
  get_filename_component(ML_LIB_DIR "${MESHLAB_COMMON_LIB}" DIRECTORY)
  add_executable(fairspline-meshlab-run host/fairspline_meshlab_run.cpp)
  target_include_directories(fairspline-meshlab-run PRIVATE ${ML_INCLUDES})
  target_compile_definitions(fairspline-meshlab-run PRIVATE MESHLAB_SCALAR=${MESHLAB_SCALAR} ${EXTRA_DEFS})
  target_compile_options(fairspline-meshlab-run PRIVATE ${QUIET_WARNINGS})
  target_link_libraries(fairspline-meshlab-run PRIVATE "${MESHLAB_COMMON_LIB}"
    Qt5::Core Qt5::Gui Qt5::Widgets Qt5::OpenGL Qt5::Xml Eigen3::Eigen)
  set_target_properties(fairspline-meshlab-run PROPERTIES BUILD_RPATH "${ML_LIB_DIR}")
endif()
