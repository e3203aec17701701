#pragma once
// Panoptic quality reports: a JSON document (`all`, `things`, `stuff` with PQ/SQ/RQ in percent,
// and `classes`) and a markdown table. Pure functions of the summary: the same summary gives the
// same bytes.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "evaluation/panoptic_quality.h"

namespace pvdb::evaluation {

// {"protocol", "scenes", "all"|"things"|"stuff": {"PQ","SQ","RQ","classes"},
//  "classes": [{"id","name","thing","TP","FP","FN","PQ","SQ","RQ"}]}; an undefined value is null.
nlohmann::json report_json(const PanopticSummary& summary, const std::vector<std::string>& scenes);

// One row per class (TP FP FN PQ SQ RQ, two decimals, "-" when undefined), then all/things/stuff.
std::string report_markdown(const PanopticSummary& summary);

}  // namespace pvdb::evaluation
