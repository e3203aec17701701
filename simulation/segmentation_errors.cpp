#include "simulation/segmentation_errors.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>

namespace pvdb::sim {

namespace {

// Classes a segmenter plausibly confuses (nyu40 ids); others swap to a random thing class.
int confusable(int category, const CategorySet& categories, Rng& rng) {
  static const std::map<int, std::vector<int>> partners = {
      {3, {10, 12, 39}}, {4, {6}},   {5, {6, 39}}, {6, {5, 4}},    {7, {14, 12}}, {8, {16, 3}},
      {9, {11, 16}},     {10, {3}},  {11, {9}},    {12, {7, 3}},   {14, {7}},     {16, {9, 8}},
      {24, {3}},         {28, {16}}, {33, {34}},   {34, {33, 36}}, {36, {34}},    {39, {3, 5}}};
  std::vector<int> options;
  const auto it = partners.find(category);
  if (it != partners.end()) {
    for (int c : it->second) {
      if (categories.find(c) && categories.find(c)->is_thing) options.push_back(c);
    }
  }
  if (options.empty()) {
    for (const Category& c : categories.all()) {
      if (c.is_thing && c.id != category) options.push_back(c.id);
    }
  }
  return options.empty() ? category : options[rng.integer(0, static_cast<int>(options.size()) - 1)];
}

int find(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

enum Purpose : std::uint64_t {
  kEpisodeOffset = 11,
  kObjectEpisode = 12,
  kPairEpisode = 13,
  kClutter = 14,
  kClutterClass = 15,
  kTruncation = 16,
  kBorder = 17,
  kMissedStuff = 18
};

// The episode of `object` at the coherence's frame; boundaries are offset per object.
std::uint64_t episode_of(const ErrorCoherence& c, int object) {
  const auto length = static_cast<std::uint32_t>(c.episode_frames);
  const std::uint32_t offset = stream_seed(c.seed, kEpisodeOffset, object) % length;
  return (static_cast<std::uint64_t>(c.frame) + offset) / length;
}

// The draws of one object during its current episode.
Rng object_episode(const ErrorCoherence& c, int object) {
  return Rng(stream_seed(c.seed, kObjectEpisode,
                         (static_cast<std::uint64_t>(object) << 32) | episode_of(c, object)));
}

// The merge draw of a touching pair (a < b) during a's current episode.
Rng pair_episode(const ErrorCoherence& c, int a, int b) {
  return Rng(stream_seed(c.seed, kPairEpisode,
                         (static_cast<std::uint64_t>(a) << 42) ^
                             (static_cast<std::uint64_t>(b) << 21) ^ episode_of(c, a)));
}

// The detector errors' draws of `key` (an object or a pair, led by `object`) in this frame, or in
// `object`'s current episode under the coherent model.
Rng detector_draws(const ErrorCoherence& c, Purpose purpose, int object, std::uint64_t key) {
  const std::uint64_t when =
      c.episode_frames > 0 ? episode_of(c, object) : static_cast<std::uint64_t>(c.frame);
  return Rng(stream_seed(c.seed, purpose, (key << 24) ^ when));
}

// A disc of the given radius in pixels, for cv::dilate.
cv::Mat disc(int radius) {
  return cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * radius + 1, 2 * radius + 1));
}

// Gives segment `part` every pixel of `label` within `kernel` of its mask whose current segment
// `may_take` accepts.
template <typename MayTake>
void grow_segment(cv::Mat& label, int part, const cv::Mat& kernel, const MayTake& may_take) {
  cv::Mat grown;
  cv::dilate(label == part, grown, kernel);
  for (int v = 0; v < label.rows; ++v) {
    const std::uint8_t* g = grown.ptr<std::uint8_t>(v);
    std::int32_t* out = label.ptr<std::int32_t>(v);
    for (int u = 0; u < label.cols; ++u)
      if (g[u] && may_take(out[u])) out[u] = part;
  }
}

}  // namespace

unsigned parse_error_kinds(const std::string& list) {
  static const std::pair<const char*, unsigned> kNames[] = {
      {"merge", kMergeErrors},     {"miss", kMissErrors},         {"class", kClassErrors},
      {"split", kSplitErrors},     {"boundary", kBoundaryErrors}, {"bleed", kBleedErrors},
      {"clutter", kClutterErrors}, {"truncate", kTruncateErrors}, {"border", kBorderErrors},
      {"all", kAllErrors}};
  unsigned kinds = 0;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = list.find(',', start);
    const std::string name = list.substr(start, comma == std::string::npos ? comma : comma - start);
    const auto* found = std::find_if(std::begin(kNames), std::end(kNames),
                                     [&](const auto& entry) { return name == entry.first; });
    if (found == std::end(kNames))
      throw std::invalid_argument("unknown error kind '" + name +
                                  "' (merge, miss, class, split, boundary, bleed, clutter, "
                                  "truncate, border, all)");
    kinds |= found->second;
    if (comma == std::string::npos) return kinds;
    start = comma + 1;
  }
}

PanopticImage predict_panoptic(const cv::Mat& object_map, const std::vector<int>& object_category,
                               const CategorySet& categories, double strength, Rng& rng,
                               const ErrorCoherence& coherence) {
  const bool coherent = coherence.episode_frames > 0;
  auto applies = [&coherence](unsigned kind) { return (coherence.kinds & kind) != 0; };
  const int rows = object_map.rows, cols = object_map.cols;
  const double image_area = static_cast<double>(rows) * cols;
  const int objects = static_cast<int>(object_category.size());

  // Proto segments: one per thing object, one per stuff class; -1 = void.
  std::vector<int> proto_of_object(objects, -1);
  std::vector<int> proto_category;
  std::vector<bool> proto_thing;
  std::vector<int> proto_object;  // the object of a thing proto, -1 for stuff
  std::map<int, int> stuff_proto;
  std::vector<int> object_pixels(objects, 0);
  std::vector<const Category*> things;
  if (coherence.detector) {
    for (int v = 0; v < rows; ++v)
      for (const std::int32_t* o = object_map.ptr<std::int32_t>(v);
           o != object_map.ptr<std::int32_t>(v) + cols; ++o)
        if (*o >= 0 && *o < objects) ++object_pixels[*o];
    for (const Category& c : categories.all())
      if (c.is_thing) things.push_back(&c);
  }
  for (int o = 0; o < objects; ++o) {
    const Category* c = categories.find(object_category[o]);
    // Clutter: a void object detected as a thing, always the same class.
    if (!c && !things.empty() && applies(kClutterErrors) &&
        object_pixels[o] >= 0.002 * image_area &&
        detector_draws(coherence, kClutter, o, static_cast<std::uint64_t>(o))
            .chance(0.3 * strength)) {
      Rng pick(stream_seed(coherence.seed, kClutterClass, static_cast<std::uint64_t>(o)));
      c = things[pick.integer(0, static_cast<int>(things.size()) - 1)];
    }
    if (!c) continue;
    if (c->is_thing) {
      proto_of_object[o] = static_cast<int>(proto_category.size());
      proto_category.push_back(c->id);
      proto_thing.push_back(true);
      proto_object.push_back(o);
    } else {
      auto [it, added] = stuff_proto.emplace(c->id, static_cast<int>(proto_category.size()));
      if (added)
        proto_category.push_back(c->id), proto_thing.push_back(false), proto_object.push_back(-1);
      proto_of_object[o] = it->second;
    }
  }
  const int protos = static_cast<int>(proto_category.size());

  // Under-segmentation: union touching same-class thing objects.
  std::vector<int> parent(protos);
  std::iota(parent.begin(), parent.end(), 0);
  std::set<std::pair<int, int>> touching;
  auto proto_at = [&](int v, int u) {
    const int o = object_map.ptr<std::int32_t>(v)[u];
    return o >= 0 && o < objects ? proto_of_object[o] : -1;
  };
  for (int v = 0; v < rows; ++v) {
    for (int u = 0; u < cols; ++u) {
      const int a = proto_at(v, u);
      if (a < 0 || !proto_thing[a]) continue;
      for (const auto& [dv, du] : {std::pair{0, 1}, std::pair{1, 0}}) {
        if (v + dv >= rows || u + du >= cols) continue;
        const int b = proto_at(v + dv, u + du);
        if (b >= 0 && b != a && proto_thing[b] && proto_category[a] == proto_category[b]) {
          touching.insert({std::min(a, b), std::max(a, b)});
        }
      }
    }
  }
  for (const auto& [a, b] : touching) {
    const bool merge =
        coherent ? pair_episode(coherence, proto_object[a], proto_object[b]).chance(0.4 * strength)
                 : rng.chance(0.4 * strength);
    if (merge && applies(kMergeErrors)) parent[find(parent, a)] = find(parent, b);
  }

  // Segment per pixel after merging, with areas, centroids and second moments.
  cv::Mat seg(rows, cols, CV_32S, cv::Scalar(-1));
  std::vector<double> area(protos, 0), sx(protos, 0), sy(protos, 0), sxx(protos, 0), syy(protos, 0),
      sxy(protos, 0);
  for (int v = 0; v < rows; ++v) {
    std::int32_t* out = seg.ptr<std::int32_t>(v);
    for (int u = 0; u < cols; ++u) {
      const int p = proto_at(v, u);
      if (p < 0) continue;
      const int s = find(parent, p);
      out[u] = s;
      area[s] += 1, sx[s] += u, sy[s] += v, sxx[s] += double(u) * u, syy[s] += double(v) * v,
          sxy[s] += double(u) * v;
    }
  }

  // Per segment: missed, class, split direction. Segments are visited in index order.
  struct Decision {
    bool missed = false;
    int category = 0;
    bool split = false;
    bool bleed = false;
    bool truncated = false;
    double cut = 0, tx = 0, ty = 0;  // truncation: pixels with (p - centroid) . t > cut are lost
    double cx = 0, cy = 0, ax = 0, ay = 0;
    int second = -1;  // index of the split-off half
    int fill = -1;    // a missed segment's pixels go to this stuff segment (-1: void)
  };
  std::vector<Decision> decision(protos);
  int next_index = protos;
  for (int s = 0; s < protos; ++s) {
    Decision& d = decision[s];
    d.category = proto_category[s];
    if (find(parent, s) != s || area[s] == 0) continue;
    const bool thing = proto_thing[s];
    std::optional<Rng> episode;  // the object's episode draws under the coherent model
    if (coherent && thing) episode.emplace(object_episode(coherence, proto_object[s]));
    Rng& draws = episode ? *episode : rng;
    const double p_miss = strength * (0.05 + 0.6 * std::exp(-area[s] / (0.004 * image_area)));
    const bool missed = draws.chance(p_miss);
    const bool swapped = draws.chance(0.12 * strength);
    const bool split = draws.chance(0.15 * strength);
    if (!thing) continue;
    d.missed = missed && applies(kMissErrors);
    if (swapped) {
      const int confused = confusable(d.category, categories, draws);  // drawn either way
      if (applies(kClassErrors)) d.category = confused;
    }
    d.bleed = coherent && draws.chance(0.2 * strength) && applies(kBleedErrors);
    d.cx = sx[s] / area[s], d.cy = sy[s] / area[s];
    const double cxx = sxx[s] / area[s] - d.cx * d.cx, cyy = syy[s] / area[s] - d.cy * d.cy;
    const double cxy = sxy[s] / area[s] - d.cx * d.cy;
    if (coherence.detector && applies(kTruncateErrors)) {
      Rng truncation = detector_draws(coherence, kTruncation, proto_object[s],
                                      static_cast<std::uint64_t>(proto_object[s]));
      if (truncation.chance(0.25 * strength)) {
        const double direction = truncation.uniform(0.0, 2.0 * M_PI);
        const double k = truncation.uniform(0.0, 0.8);
        d.truncated = true;
        d.tx = std::cos(direction), d.ty = std::sin(direction);
        const double variance = cxx * d.tx * d.tx + 2.0 * cxy * d.tx * d.ty + cyy * d.ty * d.ty;
        d.cut = k * std::sqrt(std::max(0.0, variance));
      }
    }
    if (split && applies(kSplitErrors) && area[s] >= 0.01 * image_area) {
      d.split = true;
      const double angle = 0.5 * std::atan2(2 * cxy, cxx - cyy);  // major axis
      d.ax = std::cos(angle), d.ay = std::sin(angle);
      d.second = next_index++;
    }
  }
  // Missed things filled with the stuff around them, as a panoptic head's semantic branch fills
  // the pixels no mask claims: the stuff segment most common within 6 pixels of the mask.
  if (coherence.missed_stuff > 0) {
    const cv::Mat ring = disc(6);
    for (int s = 0; s < protos; ++s) {
      Decision& d = decision[s];
      if (!d.missed) continue;
      Rng draws = detector_draws(coherence, kMissedStuff, proto_object[s],
                                 static_cast<std::uint64_t>(proto_object[s]));
      if (!draws.chance(coherence.missed_stuff)) continue;
      cv::Mat mask = seg == s, grown;
      cv::dilate(mask, grown, ring);
      std::map<int, int> around;
      for (int v = 0; v < rows; ++v) {
        const std::uint8_t* g = grown.ptr<std::uint8_t>(v);
        const std::uint8_t* m = mask.ptr<std::uint8_t>(v);
        const std::int32_t* in = seg.ptr<std::int32_t>(v);
        for (int u = 0; u < cols; ++u)
          if (g[u] && !m[u] && in[u] >= 0 && !proto_thing[in[u]]) ++around[in[u]];
      }
      int best = -1, most = 0;
      for (const auto& [stuff, count] : around)
        if (count > most) best = stuff, most = count;
      d.fill = best;
    }
  }
  // Final segment index per pixel (-1 void).
  cv::Mat label(rows, cols, CV_32S, cv::Scalar(-1));
  for (int v = 0; v < rows; ++v) {
    const std::int32_t* in = seg.ptr<std::int32_t>(v);
    std::int32_t* out = label.ptr<std::int32_t>(v);
    for (int u = 0; u < cols; ++u) {
      if (in[u] < 0) continue;
      const Decision& d = decision[in[u]];
      if (d.missed) {
        out[u] = d.fill;
        continue;
      }
      if (d.truncated && (u - d.cx) * d.tx + (v - d.cy) * d.ty > d.cut) continue;
      out[u] = d.split && (u - d.cx) * d.ax + (v - d.cy) * d.ay > 0 ? d.second : in[u];
    }
  }
  // Shifted borders (detector errors): one of a touching pair takes the other's nearby pixels.
  if (coherence.detector && applies(kBorderErrors)) {
    const cv::Mat reach = disc(static_cast<int>(std::lround(4 + 12 * strength)));
    for (const auto& [a, b] : touching) {
      const int ra = find(parent, a), rb = find(parent, b);
      if (ra == rb || decision[ra].missed || decision[rb].missed) continue;
      Rng draws = detector_draws(coherence, kBorder, proto_object[a],
                                 (static_cast<std::uint64_t>(proto_object[a]) << 20) ^
                                     static_cast<std::uint64_t>(proto_object[b]));
      if (!draws.chance(0.3 * strength)) continue;
      const bool a_takes = draws.chance(0.5);
      const int taker = a_takes ? ra : rb, giver = a_takes ? rb : ra;
      grow_segment(label, taker, reach, [giver](int current) { return current == giver; });
    }
  }
  // Bleeding masks (coherent model): grown into void and stuff pixels, segments in index order.
  const cv::Mat bleed = disc(static_cast<int>(std::lround(1 + 3 * strength)));
  for (int s = 0; s < protos; ++s) {
    const Decision& d = decision[s];
    if (!d.bleed || d.missed) continue;
    for (const int part : {s, d.second}) {
      if (part < 0) continue;
      // Into void and stuff pixels only.
      grow_segment(label, part, bleed, [&](int current) {
        return current < 0 || (current < protos && !proto_thing[current]);
      });
    }
  }
  // Boundary jitter: sample the labels through a smooth random displacement field.
  const double radius = 4.0 * strength;
  const int grid = 24;
  const int gw = cols / grid + 2, gh = rows / grid + 2;
  std::vector<double> fx(gw * gh), fy(gw * gh);
  for (int k = 0; k < gw * gh; ++k) {
    fx[k] = rng.uniform(-radius, radius);
    fy[k] = rng.uniform(-radius, radius);
  }
  cv::Mat jittered = label;
  if (radius > 0 && applies(kBoundaryErrors)) {
    jittered = cv::Mat(rows, cols, CV_32S);
    for (int v = 0; v < rows; ++v) {
      const int j = v / grid;
      const double b = double(v % grid) / grid;
      std::int32_t* out = jittered.ptr<std::int32_t>(v);
      for (int u = 0; u < cols; ++u) {
        const int i = u / grid;
        const double a = double(u % grid) / grid;
        auto lerp = [&](const std::vector<double>& f) {
          return (1 - b) * ((1 - a) * f[j * gw + i] + a * f[j * gw + i + 1]) +
                 b * ((1 - a) * f[(j + 1) * gw + i] + a * f[(j + 1) * gw + i + 1]);
        };
        const int su = std::clamp(static_cast<int>(std::lround(u + lerp(fx))), 0, cols - 1);
        const int sv = std::clamp(static_cast<int>(std::lround(v + lerp(fy))), 0, rows - 1);
        out[u] = label.ptr<std::int32_t>(sv)[su];
      }
    }
  }
  // Random ids and areas.
  std::vector<int> final_area(next_index, 0);
  for (int v = 0; v < rows; ++v) {
    const std::int32_t* in = jittered.ptr<std::int32_t>(v);
    for (int u = 0; u < cols; ++u) {
      if (in[u] >= 0) ++final_area[in[u]];
    }
  }
  std::vector<std::uint32_t> id_of(next_index, 0);
  std::set<std::uint32_t> used;
  PanopticImage result;
  for (int s = 0; s < next_index; ++s) {
    if (final_area[s] == 0) continue;
    std::uint32_t id;
    do {
      id = rng.bits() & 0xFFFFFFu;
    } while (id == 0 || used.count(id));
    used.insert(id);
    id_of[s] = id;
    const int origin =
        s < protos
            ? s
            : static_cast<int>(std::find_if(decision.begin(), decision.end(),
                                            [&](const Decision& d) { return d.second == s; }) -
                               decision.begin());
    result.segments.push_back(
        {id, decision[origin].category, static_cast<bool>(proto_thing[origin]), final_area[s]});
  }
  result.ids = cv::Mat(rows, cols, CV_32S, cv::Scalar(0));
  for (int v = 0; v < rows; ++v) {
    const std::int32_t* in = jittered.ptr<std::int32_t>(v);
    std::int32_t* out = result.ids.ptr<std::int32_t>(v);
    for (int u = 0; u < cols; ++u)
      out[u] = in[u] >= 0 ? static_cast<std::int32_t>(id_of[in[u]]) : 0;
  }
  return result;
}

}  // namespace pvdb::sim
