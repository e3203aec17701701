#pragma once
// Number checks for CLI11 options whose failure message fits on one line. CLI11's own
// NonNegativeNumber and PositiveNumber are ranges up to DBL_MAX and print its 309 digits.
#include <CLI/CLI.hpp>
#include <string>

namespace pvdb::apps {

// A check that accepts the numbers `accepts` holds true for; otherwise the option's error reads
// "--option: must be a NEED number, not TEXT"; --help shows it as HELP_TAG.
inline CLI::Validator number_check(bool (*accepts)(double), const std::string& need,
                                   const std::string& help_tag) {
  return CLI::Validator(
      [accepts, need](std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value) || !accepts(value))
          return "must be a " + need + " number, not " + text;
        return {};
      },
      help_tag, need + " number");
}

// Numbers >= 0 (infinity included; NaN refused).
inline CLI::Validator non_negative_number() {
  return number_check([](double v) { return v >= 0; }, "non-negative", "NONNEGATIVE");
}

// Numbers > 0 (NaN refused).
inline CLI::Validator positive_number() {
  return number_check([](double v) { return v > 0; }, "positive", "POSITIVE");
}

}  // namespace pvdb::apps
