#pragma once
// The mapping options shared by reconstruct and bench: CLI11 flags -> MapperOptions.
#include <string>

#include <CLI/CLI.hpp>

#include "engine/mapper.h"

namespace pvdb::apps {

struct MapperCliOptions {
  MapperOptions base;
  bool no_color = false;
  int pixel_stride = 0;
  std::string association = "lap", likelihood = "iou", threshold = "paper", outliers = "none";
  std::string merge = "auto", vote_weight = "one";
  bool released_vote = false;

  void add_to(CLI::App& cmd);
  // Validates and converts; throws std::invalid_argument with a one-line message.
  MapperOptions resolve() const;
};

}  // namespace pvdb::apps
