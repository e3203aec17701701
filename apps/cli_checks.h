#pragma once
// Number checks for CLI11 options whose failure message fits on one line. CLI11's own
// NonNegativeNumber and PositiveNumber are ranges up to DBL_MAX and print its 309 digits.
#include <CLI/CLI.hpp>
#include <string>

namespace pvdb::apps {

// Accepts a number >= 0 (infinity included); otherwise "--option: must be a non-negative number".
inline CLI::Validator non_negative_number() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value) || !(value >= 0))
          return "must be a non-negative number, not " + text;
        return {};
      },
      "NONNEGATIVE", "non-negative number");
}

// Accepts a number > 0; otherwise "--option: must be a positive number".
inline CLI::Validator positive_number() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value) || !(value > 0))
          return "must be a positive number, not " + text;
        return {};
      },
      "POSITIVE", "positive number");
}

}  // namespace pvdb::apps
