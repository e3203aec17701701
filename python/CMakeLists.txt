# The Python module `panopticvdb`: the Mapper, sequence readers and evaluation on numpy arrays.
# Built into build/python/ (importable with PYTHONPATH=build/python) for Debian's interpreter,
# whose numpy and pytest the tests use.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

pybind11_add_module(pvdb_python arrays.cpp bind_mapper.cpp bind_sequence.cpp bind_evaluate.cpp
                    module.cpp)
set_target_properties(pvdb_python PROPERTIES OUTPUT_NAME panopticvdb
                                             LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(pvdb_python PRIVATE pvdb_mapper_flags pvdb_engine pvdb_evaluation)
target_compile_definitions(pvdb_python PRIVATE PVDB_VERSION="${PROJECT_VERSION}")

set(PVDB_PYTHON_DIR ${CMAKE_BINARY_DIR}/python PARENT_SCOPE)
set(PVDB_PYTHON_EXECUTABLE ${Python_EXECUTABLE} PARENT_SCOPE)
set(PVDB_PYTHON_VERSION ${Python_VERSION_MAJOR}.${Python_VERSION_MINOR} PARENT_SCOPE)
