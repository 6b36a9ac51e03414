# filter_fairspline: fairspline's bridge plugin for MeshLab, built out of MeshLab's tree.
# Laid out like MeshLab's filter_sample; the catalogue header is generated from fairspline.app.catalogue.
#   cmake -S plugin/meshlab -B build/meshlab-plugin -DMESHLAB_SRC=<meshlab source> \
#         -DMESHLAB_COMMON_LIB=<libmeshlab-common.so> -DFAIRSPLINE_PYTHON=<python>
# (scripts/install-meshlab-plugin does all of this.)
cmake_minimum_required(VERSION 3.13)
project(filter_fairspline CXX)

set(MESHLAB_SRC "" CACHE PATH "MeshLab source tree (with src/common and vcglib)")
set(MESHLAB_COMMON_LIB "" CACHE FILEPATH "the installed libmeshlab-common.so")
set(MESHLAB_API 2020 CACHE STRING "MeshLab plugin API: 2020 (MeshFilterInterface) or 2022 (FilterPlugin)")
set(FAIRSPLINE_PYTHON "python3" CACHE STRING "interpreter the plugin runs by default (FAIRSPLINE_PYTHON overrides at run time)")
set(FAIRSPLINE_PYTHONPATH "${CMAKE_CURRENT_SOURCE_DIR}/.." CACHE PATH "folder holding the fairspline package")
set(FAIRSPLINE_TIMEOUT 600 CACHE STRING "default timeout of one run in seconds (FAIRSPLINE_TIMEOUT overrides)")
if(NOT EXISTS "${MESHLAB_SRC}/src/common/interfaces.h" AND NOT EXISTS "${MESHLAB_SRC}/src/common/plugins/interfaces/filter_plugin.h")
  message(FATAL_ERROR "MESHLAB_SRC=${MESHLAB_SRC} is not a MeshLab source tree")
endif()

set(MESHLAB_SCALAR float CACHE STRING "float (Debian's 2020.09 build) or double (MeshLab 2023.12+/PyMeshLab builds)")
# vcglib sits at the top of the 2020.09 source, under src/ from 2022.02 on
if(EXISTS "${MESHLAB_SRC}/src/vcglib/vcg")
  set(VCGLIB "${MESHLAB_SRC}/src/vcglib")
else()
  set(VCGLIB "${MESHLAB_SRC}/vcglib")
endif()
set(EXTRA_DEFS "")
if(MESHLAB_API GREATER_EQUAL 2022 AND EXISTS "${MESHLAB_SRC}/ML_VERSION")
  file(READ "${MESHLAB_SRC}/ML_VERSION" ML_VERSION)
  string(STRIP "${ML_VERSION}" ML_VERSION)
  set(EXTRA_DEFS MESHLAB_VERSION=${ML_VERSION})
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_AUTOMOC ON)
find_package(Qt5 REQUIRED COMPONENTS Core Gui Widgets OpenGL Xml)
find_package(Eigen3 REQUIRED NO_MODULE)

set(CATALOGUE_H "${CMAKE_CURRENT_BINARY_DIR}/fairspline_catalogue.h")
file(GLOB_RECURSE CATALOGUE_DEPS "${FAIRSPLINE_PYTHONPATH}/fairspline/*.py")
add_custom_command(
  OUTPUT "${CATALOGUE_H}"
  COMMAND "${FAIRSPLINE_PYTHON}" "${CMAKE_CURRENT_SOURCE_DIR}/gen_catalogue.py"
          --python "${FAIRSPLINE_PYTHON}" --pythonpath "${FAIRSPLINE_PYTHONPATH}" --output "${CATALOGUE_H}"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/gen_catalogue.py" ${CATALOGUE_DEPS}
  COMMENT "Generating fairspline_catalogue.h from fairspline.app.catalogue")

set(SOURCES filter_fairspline.cpp "${VCGLIB}/wrap/ply/plylib.cpp")
set(HEADERS filter_fairspline.h "${CATALOGUE_H}")

add_library(filter_fairspline MODULE ${SOURCES} ${HEADERS})
target_include_directories(filter_fairspline PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR} "${MESHLAB_SRC}/src" "${MESHLAB_SRC}/src/common" "${VCGLIB}")
target_compile_definitions(filter_fairspline PRIVATE
  MESHLAB_SCALAR=${MESHLAB_SCALAR} FAIRSPLINE_MESHLAB_API=${MESHLAB_API} ${EXTRA_DEFS}
  FAIRSPLINE_DEFAULT_PYTHON="${FAIRSPLINE_PYTHON}"
  FAIRSPLINE_DEFAULT_PYTHONPATH="${FAIRSPLINE_PYTHONPATH}"
  FAIRSPLINE_DEFAULT_TIMEOUT=${FAIRSPLINE_TIMEOUT})
target_link_libraries(filter_fairspline PRIVATE "${MESHLAB_COMMON_LIB}"
  Qt5::Core Qt5::Gui Qt5::Widgets Qt5::OpenGL Qt5::Xml Eigen3::Eigen GLEW)
# vcglib and Qt 5.15 deprecations are not ours to fix
target_compile_options(filter_fairspline PRIVATE -Wall -Wno-deprecated-declarations -Wno-deprecated-copy -Wno-class-memaccess -Wno-unused-parameter -Wno-sign-compare)
