#include "evaluation/panoptic_quality.h"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <unordered_map>

namespace pvdb::evaluation {

namespace {
// The segments of one side: a segment index per vertex (-1 = none / void) and per-segment label
// and size.
struct Segments {
  std::vector<int> of_vertex;
  std::vector<std::int32_t> label;
  std::vector<std::size_t> area;
};

Segments find_segments(const PanopticLabels& labels, const CategorySet& categories,
                       Protocol protocol, SegmentMinimum minimum) {
  const std::size_t n = labels.labels.size();
  Segments s;
  s.of_vertex.assign(n, -1);
  std::unordered_map<std::uint64_t, int> index_of_key;
  for (std::size_t v = 0; v < n; ++v) {
    const std::int32_t label = labels.labels[v];
    const std::uint32_t instance = static_cast<std::uint32_t>(labels.instances[v]);
    std::uint64_t key = instance;
    if (protocol == Protocol::kDefault) {
      if (!categories.find(label)) continue;
      key |= static_cast<std::uint64_t>(static_cast<std::uint32_t>(label)) << 32;
    }
    const auto [it, added] = index_of_key.emplace(key, static_cast<int>(s.label.size()));
    if (added) {  // kTut: the label of the segment's first vertex
      s.label.push_back(label);
      s.area.push_back(0);
    }
    s.of_vertex[v] = it->second;
    ++s.area[it->second];
  }
  std::vector<char> small(s.area.size());
  for (std::size_t i = 0; i < s.area.size(); ++i) {
    const Category* c = categories.find(s.label[i]);
    small[i] = s.area[i] < (c && !c->is_thing ? minimum.stuff : minimum.things);
  }
  for (int& segment : s.of_vertex) {
    if (segment >= 0 && small[segment]) segment = -1;
  }
  for (std::size_t i = 0; i < s.area.size(); ++i) {
    if (small[i]) s.area[i] = 0;  // ignored: no vertices left
  }
  return s;
}
}  // namespace

PanopticCounts count_matches(const PanopticLabels& gt, const PanopticLabels& prediction,
                             const CategorySet& categories, Protocol protocol,
                             SegmentMinimum minimum) {
  const std::size_t n = gt.labels.size();
  if (gt.instances.size() != n || prediction.labels.size() != n ||
      prediction.instances.size() != n) {
    throw std::invalid_argument("count_matches: label columns differ in length");
  }
  const Segments g = find_segments(gt, categories, protocol, minimum);
  const Segments p = find_segments(prediction, categories, protocol, minimum);

  // Intersections, and each prediction's overlap with GT void.
  std::unordered_map<std::uint64_t, std::size_t> intersection;
  std::vector<std::size_t> on_void(p.area.size(), 0);
  for (std::size_t v = 0; v < n; ++v) {
    const int ps = p.of_vertex[v];
    if (ps < 0) continue;
    const int gs = g.of_vertex[v];
    if (gs < 0) {
      ++on_void[ps];
    } else {
      ++intersection[(static_cast<std::uint64_t>(gs) << 32) | static_cast<std::uint32_t>(ps)];
    }
  }
  std::vector<std::pair<std::uint64_t, std::size_t>> pairs(intersection.begin(),
                                                           intersection.end());
  std::sort(pairs.begin(), pairs.end());  // deterministic summation order

  PanopticCounts counts;
  const auto record = [&](std::int32_t label) -> ClassCounts* {
    return categories.find(label) ? &counts[label] : nullptr;
  };
  std::vector<char> gt_matched(g.area.size(), 0), pred_matched(p.area.size(), 0);
  for (const auto& [key, common] : pairs) {
    const auto gs = static_cast<std::size_t>(key >> 32);
    const auto ps = static_cast<std::size_t>(key & 0xffffffffu);
    const bool same_class = g.label[gs] == p.label[ps];
    if (protocol == Protocol::kDefault && !same_class) continue;
    const double unioned = static_cast<double>(g.area[gs] + p.area[ps] - common) -
                           (protocol == Protocol::kDefault ? on_void[ps] : 0);
    const double iou = common / unioned;
    if (iou <= 0.5) continue;
    gt_matched[gs] = pred_matched[ps] = 1;
    if (!same_class) continue;  // kTut: matched across classes, counted nowhere
    if (ClassCounts* c = record(g.label[gs])) {
      ++c->tp;
      c->iou_sum += iou;
    }
  }
  for (std::size_t gs = 0; gs < g.area.size(); ++gs) {
    if (g.area[gs] == 0 || gt_matched[gs]) continue;
    if (ClassCounts* c = record(g.label[gs])) ++c->fn;
  }
  for (std::size_t ps = 0; ps < p.area.size(); ++ps) {
    if (p.area[ps] == 0 || pred_matched[ps]) continue;
    if (protocol == Protocol::kDefault && 2 * on_void[ps] > p.area[ps]) continue;
    if (ClassCounts* c = record(p.label[ps])) ++c->fp;
  }
  return counts;
}

void accumulate(PanopticCounts& total, const PanopticCounts& scene) {
  for (const auto& [label, c] : scene) {
    ClassCounts& t = total[label];
    t.tp += c.tp;
    t.fp += c.fp;
    t.fn += c.fn;
    t.iou_sum += c.iou_sum;
  }
}

PanopticSummary summarize(const PanopticCounts& counts, const CategorySet& categories,
                          Protocol protocol) {
  PanopticSummary summary;
  summary.protocol = protocol;
  struct Sum {
    double pq = 0, sq = 0, rq = 0;
    int classes = 0;
  } all, things, stuff;
  for (const Category& category : categories.all()) {
    ClassResult r;
    r.category = category;
    const auto it = counts.find(category.id);
    if (it != counts.end()) r.counts = it->second;
    const ClassCounts& c = r.counts;
    const double denominator = c.tp + 0.5 * c.fp + 0.5 * c.fn;
    if (protocol == Protocol::kDefault) {
      if (c.tp + c.fp + c.fn > 0) {
        r.quality.pq = 100.0 * c.iou_sum / denominator;
        r.quality.sq = c.tp > 0 ? 100.0 * c.iou_sum / c.tp : 0.0;
        r.quality.rq = 100.0 * c.tp / denominator;
        r.quality.classes = 1;
      }
    } else {
      const double sq = c.tp > 0 ? c.iou_sum / c.tp : 0.0;
      const double rq = c.tp > 0 ? c.tp / denominator : 0.0;
      r.quality.pq = 100.0 * sq * rq;
      r.quality.sq = 100.0 * sq;
      r.quality.rq = 100.0 * rq;
      r.quality.classes = 1;
    }
    if (r.quality.classes == 1) {
      for (Sum* s : {&all, category.is_thing ? &things : &stuff}) {
        s->pq += *r.quality.pq;
        s->sq += *r.quality.sq;
        s->rq += *r.quality.rq;
        ++s->classes;
      }
    }
    summary.classes.push_back(r);
  }
  const auto mean = [](const Sum& s) {
    Quality q;
    q.classes = s.classes;
    if (s.classes > 0) {
      q.pq = s.pq / s.classes;
      q.sq = s.sq / s.classes;
      q.rq = s.rq / s.classes;
    }
    return q;
  };
  summary.all = mean(all);
  summary.things = mean(things);
  summary.stuff = mean(stuff);
  return summary;
}

double transfer_limit(Protocol protocol, double given) {
  if (given > 0) return given;
  return protocol == Protocol::kTut ? std::numeric_limits<double>::infinity() : 0.10;
}

}  // namespace pvdb::evaluation
