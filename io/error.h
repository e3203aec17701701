#pragma once
// The one exception type for bad outside input: its message is a single line naming the file
// (or option) and the problem, ready to print as "error: <message>".
#include <stdexcept>
#include <string>

namespace pvdb {

class InputError : public std::runtime_error {
 public:
  InputError(const std::string& where, const std::string& problem)
      : std::runtime_error(where + ": " + problem) {}
};

// An input file or directory that does not exist (Python sees FileNotFoundError).
class MissingInputError : public InputError {
 public:
  using InputError::InputError;
};

}  // namespace pvdb
