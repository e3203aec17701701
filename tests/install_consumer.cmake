# The install_consumer test (cmake -P): installs the build tree into WORK_DIR/prefix, checks that
# exactly the library headers were installed, then configures, builds and runs the out-of-tree
# project tests/consumer against that prefix only. Any failing step fails the test.
# With PYTHON and PYTHON_DIR (the module's install directory under the prefix), the installed
# Python module must import from there and integrate a frame.
# Inputs (-D): BUILD_DIR, SOURCE_DIR, WORK_DIR, CXX_COMPILER, BUILD_TYPE, CCACHE (may be empty),
# PYTHON and PYTHON_DIR (may be empty).
foreach(var BUILD_DIR SOURCE_DIR WORK_DIR CXX_COMPILER BUILD_TYPE)
  if(NOT ${var})
    message(FATAL_ERROR "install_consumer: -D${var}= is required")
  endif()
endforeach()
set(prefix ${WORK_DIR}/prefix)
set(consumer_build ${WORK_DIR}/consumer-build)
file(REMOVE_RECURSE ${WORK_DIR})

function(step name)
  string(TIMESTAMP start "%s")
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE status)
  string(TIMESTAMP end "%s")
  math(EXPR seconds "${end} - ${start}")
  if(NOT status EQUAL 0)
    string(REPLACE ";" " " command "${ARGN}")
    message(FATAL_ERROR "install_consumer: ${name} failed (${status}) after ${seconds} s: ${command}")
  endif()
  message(STATUS "install_consumer: ${name} ${seconds} s")
endfunction()

step(install ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})

# The installed headers are the library folders' headers, in the same places.
set(folders io association grids engine evaluation simulation)
set(expected "")
foreach(folder ${folders})
  file(GLOB found RELATIVE ${SOURCE_DIR} ${SOURCE_DIR}/${folder}/*.h)
  list(APPEND expected ${found})
endforeach()
file(GLOB_RECURSE installed RELATIVE ${prefix}/include/panopticvdb ${prefix}/include/panopticvdb/*)
list(SORT expected)
list(SORT installed)
if(NOT installed STREQUAL expected OR NOT expected)
  message(FATAL_ERROR "install_consumer: installed headers\n  ${installed}\ndiffer from\n  ${expected}")
endif()

# Configure against the fresh prefix only (no package registry), with the project's ccache set-up
# (paths relative to the source tree, so a fresh clone hits the cache too; the environment
# reaches the compiles of the build step below).
set(launcher "")
if(CCACHE)
  set(ENV{CCACHE_BASEDIR} ${SOURCE_DIR})
  set(ENV{CCACHE_NOHASHDIR} true)
  set(launcher -DCMAKE_CXX_COMPILER_LAUNCHER=${CCACHE})
endif()
step(configure ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/consumer -B ${consumer_build}
     -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF
     -DCMAKE_BUILD_TYPE=${BUILD_TYPE} -DCMAKE_CXX_COMPILER=${CXX_COMPILER} ${launcher})
file(STRINGS ${consumer_build}/CMakeCache.txt package_dir REGEX "^PanopticVDB_DIR:")
string(FIND "${package_dir}" "${prefix}/" at)
if(NOT at GREATER -1)
  message(FATAL_ERROR "install_consumer: the consumer found ${package_dir}, not the package in ${prefix}")
endif()
step(build ${CMAKE_COMMAND} --build ${consumer_build} --parallel 2)
step(run ${consumer_build}/consumer ${WORK_DIR}/run)

if(PYTHON)
  set(check [=[
import sys, numpy as np, panopticvdb
prefix = sys.argv[1]
assert panopticvdb.__file__.startswith(prefix + "/"), panopticvdb.__file__
mapper = panopticvdb.Mapper(voxel_size=0.05)
k = np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])
mapper.integrate(np.full((48, 64), 1.0, np.float32), k, np.eye(4))
z = mapper.mesh().vertices[:, 2]
assert len(z) > 100 and abs(z - 1.0).max() < 0.01, (len(z), abs(z - 1.0).max())
]=])
  step(python ${CMAKE_COMMAND} -E env PYTHONPATH=${prefix}/${PYTHON_DIR} ${PYTHON} -c "${check}" ${prefix})
endif()
