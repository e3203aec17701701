#pragma once
// Shared by the libFuzzer targets: the fuzz input written as files into one private scratch
// folder per process, and the contract every target checks (a reader returns or throws
// pvdb::InputError; any other exception escapes, and libFuzzer reports it as a crash).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "io/error.h"

namespace pvdb::fuzz {

// Separates the files of a multi-file input (e.g. a segment JSON and its PNG).
inline const std::string kPartSeparator = "\n--8<--\n";

// Splits the input at kPartSeparator into exactly `n` parts: missing parts are empty, and
// further separators stay inside the last part.
inline std::vector<std::string> split_parts(const std::uint8_t* data, std::size_t size,
                                            std::size_t n) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> parts;
  std::size_t start = 0;
  while (parts.size() + 1 < n) {
    const std::size_t cut = input.find(kPartSeparator, start);
    if (cut == std::string::npos) break;
    parts.push_back(input.substr(start, cut - start));
    start = cut + kPartSeparator.size();
  }
  parts.push_back(input.substr(start));
  parts.resize(n);
  return parts;
}

// The process's scratch folder ($TMPDIR or /tmp, then pvdb-fuzz-PID), created on first use
// and removed at exit.
inline const std::filesystem::path& scratch_dir() {
  struct Dir {
    std::filesystem::path path;
    Dir()
        : path(std::filesystem::temp_directory_path() /
               ("pvdb-fuzz-" + std::to_string(::getpid()))) {
      std::filesystem::create_directories(path);
    }
    ~Dir() {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  };
  static const Dir dir;
  return dir.path;
}

// Writes `bytes` to scratch_dir()/name (creating parent folders) and returns the path.
inline std::filesystem::path write_scratch(const std::string& name, const std::string& bytes) {
  const std::filesystem::path path = scratch_dir() / name;
  std::filesystem::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(bytes.data(), bytes.size());
  return path;
}

inline std::filesystem::path write_scratch(const std::string& name, const std::uint8_t* data,
                                           std::size_t size) {
  return write_scratch(name, std::string(reinterpret_cast<const char*>(data), size));
}

// Runs `read`; an InputError is the expected answer to bad input and is swallowed.
template <typename Read>
void returns_or_input_error(Read&& read) {
  try {
    read();
  } catch (const InputError&) {
  }
}

}  // namespace pvdb::fuzz
