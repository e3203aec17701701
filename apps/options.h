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
  std::string merge = "auto", vote_weight = "one", lap_union = "weighted";
  std::string weighting = "constant";  // point frames
  std::string point_integrator = "simple";
  // "released": the authors' released configuration for every option not given explicitly
  // (see kReleasedPreset in options.cpp); "none": this project's defaults.
  std::string preset = "none";
  bool released_vote = false;

  void add_to(CLI::App& cmd);
  // Validates and converts; throws std::invalid_argument with a one-line message.
  MapperOptions resolve() const;
  bool released_preset() const { return preset == "released"; }

 private:
  MapperOptions resolve_as_given() const;
  const CLI::App* app_ = nullptr;  // the command holding these flags, to see which were given
};

}  // namespace pvdb::apps
