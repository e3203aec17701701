#pragma once
// The Python Mapper: the engine's Mapper plus what a Python loop needs beside it (the next
// frame number, every frame's stats). One lock serialises calls from several Python threads,
// since integrate() and mesh() run without the GIL.
#include <pybind11/pybind11.h>

#include <mutex>
#include <vector>

#include "engine/mapper.h"

namespace pvdb::python {

struct MapperHandle {
  explicit MapperHandle(Mapper m) : mapper(std::move(m)) {}
  Mapper mapper;
  int next_frame = 0;
  std::vector<pybind11::dict> stats;  // one per integrated frame
  std::mutex lock;
};

}  // namespace pvdb::python
