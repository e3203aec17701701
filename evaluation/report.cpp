#include "evaluation/report.h"

#include <cstdio>

namespace pvdb::evaluation {

namespace {
nlohmann::json value(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

nlohmann::json quality_json(const Quality& q) {
  return {{"PQ", value(q.pq)}, {"SQ", value(q.sq)}, {"RQ", value(q.rq)}, {"classes", q.classes}};
}

std::string cell(const std::optional<double>& v) {
  if (!v) return "-";
  char text[32];
  std::snprintf(text, sizeof(text), "%.2f", *v);
  return text;
}

const char* protocol_name(Protocol p) { return p == Protocol::kTut ? "tut" : "default"; }
}  // namespace

nlohmann::json report_json(const PanopticSummary& summary, const std::vector<std::string>& scenes) {
  nlohmann::json classes = nlohmann::json::array();
  for (const ClassResult& r : summary.classes) {
    classes.push_back({{"id", r.category.id},
                       {"name", r.category.name},
                       {"thing", r.category.is_thing},
                       {"TP", r.counts.tp},
                       {"FP", r.counts.fp},
                       {"FN", r.counts.fn},
                       {"PQ", value(r.quality.pq)},
                       {"SQ", value(r.quality.sq)},
                       {"RQ", value(r.quality.rq)}});
  }
  return {{"protocol", protocol_name(summary.protocol)},
          {"scenes", scenes},
          {"all", quality_json(summary.all)},
          {"things", quality_json(summary.things)},
          {"stuff", quality_json(summary.stuff)},
          {"classes", classes}};
}

std::string report_markdown(const PanopticSummary& summary) {
  std::string out =
      "| class | TP | FP | FN | PQ | SQ | RQ |\n|---|---:|---:|---:|---:|---:|---:|\n";
  for (const ClassResult& r : summary.classes) {
    out += "| " + r.category.name + " | " + std::to_string(r.counts.tp) + " | " +
           std::to_string(r.counts.fp) + " | " + std::to_string(r.counts.fn) + " | " +
           cell(r.quality.pq) + " | " + cell(r.quality.sq) + " | " + cell(r.quality.rq) + " |\n";
  }
  const std::pair<const char*, const Quality*> rows[] = {
      {"all", &summary.all}, {"things", &summary.things}, {"stuff", &summary.stuff}};
  for (const auto& [name, q] : rows) {
    out += std::string("| **") + name + "** (" + std::to_string(q->classes) +
           " classes) |  |  |  | " + cell(q->pq) + " | " + cell(q->sq) + " | " + cell(q->rq) +
           " |\n";
  }
  return out;
}

}  // namespace pvdb::evaluation
