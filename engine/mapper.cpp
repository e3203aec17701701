#include "engine/mapper.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "engine/detection_filter.h"
#include "engine/instance_pieces.h"
#include "engine/integrator.h"
#include "engine/point_integrator.h"
#include "engine/preprocess.h"
#include "grids/map_file.h"
#include "grids/mesh_extraction.h"
#include "io/error.h"

namespace pvdb {

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// A stable, well-spread colour for an id (golden-ratio hue walk).
std::array<std::uint8_t, 3> palette(std::int64_t id) {
  if (id <= 0) return {160, 160, 160};
  const double h = std::fmod(id * 0.618033988749895, 1.0) * 6.0;
  const double s = 0.65 + 0.35 * ((id * 7) % 3) / 2.0, v = 0.95;
  const int i = static_cast<int>(h);
  const double f = h - i, p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r = v, g = t, b = p;
  switch (i % 6) {
    case 1: r = q; g = v; b = p; break;
    case 2: r = p; g = v; b = t; break;
    case 3: r = p; g = q; b = v; break;
    case 4: r = t; g = p; b = v; break;
    case 5: r = v; g = p; b = q; break;
    default: break;
  }
  return {static_cast<std::uint8_t>(r * 255), static_cast<std::uint8_t>(g * 255),
          static_cast<std::uint8_t>(b * 255)};
}

}  // namespace

nlohmann::json MapperOptions::to_json() const {
  return {{"voxel_size", voxel_size},
          {"truncation", effective_truncation()},
          {"color", with_color},
          {"scale", scale},
          {"depth_min", depth_min},
          {"depth_max", depth_max},
          {"max_weight", max_weight},
          {"carve", carve},
          {"association", association::to_string(association.method)},
          {"likelihood", association::to_string(association.likelihood)},
          {"threshold_rule", association::to_string(association.rule)},
          {"threshold_value", association.value},
          {"threshold_multiplier", association.multiplier},
          {"greedy_iou", association.greedy_iou},
          {"min_likelihood", association.min_likelihood},
          {"outliers", association::to_string(outliers.filter)},
          {"lap_birth_iou", association.lap.birth_iou},
          {"lap_class_weight", association.lap.class_weight},
          {"lap_containment", association.lap.containment},
          {"lap_parted_ratio", association.lap.parted_ratio},
          {"lap_part_min_whole", association.lap.part_min_whole},
          {"lap_young_frames", association.lap.young_frames},
          {"lap_established_votes", association.lap.established_votes},
          {"lap_union", association::lap_union_name(association.lap)},
          {"merge_instances", merge_instances},
          {"merge_margin", merge.union_margin},
          {"merge_deficit", merge.deficit_share},
          {"merge_min_frames", merge.min_matched_frames},
          {"merge_min_age", merge.min_age_frames},
          {"merge_min_together", merge.min_together},
          {"merge_apart_ratio", merge.apart_ratio},
          {"merge_count_touching", merge.count_touching_apart},
          {"merge_min_contact", merge.min_contact_share},
          {"merge_unexcluded", merge.contact_unless_unexcluded},
          {"absorb_fragments", absorb_fragments},
          {"fragment_frames", fragment_frames},
          {"fragment_inside", fragment_inside},
          {"split_share", split_share},
          {"split_min_apart", split_min_apart},
          {"split_min_apart_share", split_min_apart_share},
          {"vote_weight", tsdf_vote_weight ? "tsdf" : "one"},
          {"label_band", label_band},
          {"min_segment_pixels", min_segment_pixels},
          {"class_threshold", class_threshold},
          {"vote_rule", released_vote ? "released" : "paper"},
          {"scores_as_votes", scores_as_votes},
          {"point_weighting", to_string(point_weighting)},
          {"point_integrator", to_string(point_integrator)},
          {"min_segment_points", min_segment_points}};
}

struct Mapper::Impl {
  MapperOptions options;
  MapGrids grids;
  InstanceTable instances;
  cv::Mat depth_scratch;  // the clipped depth of the current frame, reused across frames
  BandScratch band_scratch;
  SegmentBuffer segment_scratch;  // pass 1's voxel segments, lent from frame to frame
  cv::Mat segment_scratch_image;  // a frame's segment ids with out-of-range ones made void (-1)
  PointBand point_band_scratch;   // the point front end's band, reused across frames
  PointMergeScratch point_merge_scratch;  // and its merging of points by voxel
  // Observed (active) voxels, kept up to date by each frame's pass 1 instead of a count over the
  // whole map (what a per-frame log would otherwise pay on a map of 10^8 voxels).
  std::size_t observed_voxels = 0;
  // Per instance id, a box holding the leaf origins of all its voxels (kept by the votes and
  // merges), so that merging an id visits its leaves, not the whole map.
  std::vector<openvdb::CoordBBox> extents;
  std::size_t leaves = 0;  // allocated leaves, kept as observed_voxels is

  explicit Impl(const MapperOptions& o) : options(o) {
    MapSettings s;
    s.voxel_size = o.voxel_size;
    s.truncation = o.effective_truncation();
    s.with_color = o.with_color;
    grids = MapGrids::create(s);
  }

  // Takes a loaded map's grids and table, and counts once what the Mapper then keeps frame by
  // frame: voxels per id, observed voxels, per-id extents, leaves.
  void adopt(MapGrids g, InstanceTable t) {
    grids = std::move(g);
    instances = std::move(t);
    instances.set_voxel_counts(count_instance_voxels(grids));
    observed_voxels = grids.observed_voxel_count();
    extents = instance_extents(grids);
    leaves = grids.leaf_count();
  }

  // Prunes the frame's created leaves that stayed unobserved; returns how many it removed.
  std::size_t prune_created(const std::vector<openvdb::Coord>& created) {
    const std::size_t removed = grids.prune_unobserved(created);
    leaves += created.size() - removed;
    return removed;
  }

  openvdb::CoordBBox& extent(std::int32_t id) {
    if (static_cast<std::size_t>(id) >= extents.size()) extents.resize(std::size_t(id) + 1);
    return extents[id];
  }
  // Records that `from`'s voxels now hold `into`.
  void move_extent(std::int32_t from, std::int32_t into) {
    const openvdb::CoordBBox box = extent(from);
    extent(into).expand(box);
    extent(from) = openvdb::CoordBBox();
  }
};

namespace {

// Of this frame's pairs matched apart, those already covered together in some frame (the only
// ones a merge can follow) whose detections share a voxel face: counted on the pair. One pass
// over the frame's labelled voxels, only in frames with such a pair.
void count_touching_apart(Mapper::Impl& m, const std::vector<LeafSet>& leaves,
                          const IntegrationResult& pass1, const std::vector<std::int32_t>& carried,
                          const std::vector<int>& segment_of_detection,
                          const std::vector<association::IdPair>& apart) {
  std::vector<association::IdPair> watched;
  for (const association::IdPair& pair : apart)
    if (m.instances.together_pairs().count(pair)) watched.push_back(pair);
  if (watched.empty()) return;
  // The segments carrying each watched id (a part carries its host's id too).
  std::map<std::int32_t, std::vector<int>> segments_of;
  for (const auto& [a, b] : watched) segments_of[a], segments_of[b];
  for (std::size_t d = 0; d < carried.size(); ++d) {
    const auto it = segments_of.find(carried[d]);
    if (it != segments_of.end() && segment_of_detection[d] >= 0)
      it->second.push_back(segment_of_detection[d]);
  }
  std::vector<std::pair<int, int>> pairs;
  std::vector<std::size_t> pair_of;  // index into watched
  for (std::size_t k = 0; k < watched.size(); ++k)
    for (int sa : segments_of[watched[k].first])
      for (int sb : segments_of[watched[k].second]) {
        pairs.push_back({sa, sb});
        pair_of.push_back(k);
      }
  const std::vector<std::int64_t> contacts =
      segment_contacts(leaves, pass1.voxel_segment, pass1.labelled, pairs);
  std::vector<char> touching(watched.size(), 0);
  for (std::size_t p = 0; p < pairs.size(); ++p)
    if (contacts[p] > 0) touching[pair_of[p]] = 1;
  for (std::size_t k = 0; k < watched.size(); ++k)
    if (touching[k]) m.instances.count_apart_touching(watched[k].first, watched[k].second);
}

// Online merging: counts this frame's evidence, then merges every pair whose counts pass and
// whose ids are both unmerged; the id owning fewer voxels goes into the other (equal: the higher
// id into the lower), and the summed votes decide the class. The parts' classes are not
// compared: the class term of the LAP steers a mislabelled detection to the part that holds
// its wrong class, so the two parts of one object often vote apart (a car seen as a truck).
// A pair of one class that nothing ever set apart (MergeOptions::contact_unless_unexcluded)
// merges without the contact share. `carried`: the id of each detection, born ones included;
// `segment_of_detection` and pass 1's labels give the detections' voxels, for the frames apart
// whose detections touch (MergeOptions::count_touching_apart). Returns the number of merges.
int merge_covered_instances(Mapper::Impl& m, const std::vector<LeafSet>& leaves,
                            const IntegrationResult& pass1,
                            const std::vector<std::int32_t>& carried,
                            const std::vector<int>& segment_of_detection, int frame) {
  const association::Contingency& table = pass1.contingency;
  const association::MergeOptions& options = m.options.merge;
  const association::PairEvidence evidence = association::pair_evidence(table, carried, options);
  for (const auto& pair : evidence.together)
    m.instances.count_together(pair.first, pair.second,
                               std::binary_search(evidence.together_carried.begin(),
                                                  evidence.together_carried.end(), pair));
  for (const auto& [a, b] : evidence.apart) m.instances.count_apart(a, b);
  if (!options.count_touching_apart)
    count_touching_apart(m, leaves, pass1, carried, segment_of_detection, evidence.apart);
  // Whatever the classes now: they may agree later, when the exemption below asks.
  for (const auto& [a, b] : evidence.excluded) m.instances.count_excluded(a, b);
  auto candidate = [frame](const InstanceRecord* r) {
    return association::MergeCandidate{r->whole_frames + r->parted_frames, frame - r->first_frame};
  };
  int merges = 0;
  for (bool again = true; again;) {
    again = false;
    // should_merge needs covered-together frames: only those pairs can pass.
    for (const auto& pair : m.instances.together_pairs()) {
      const PairCounts& counts = m.instances.pair_counts().at(pair);
      const InstanceRecord* a = m.instances.find(pair.first);
      const InstanceRecord* b = m.instances.find(pair.second);
      const bool same_class = m.instances.class_of(a->id, 0.0) == m.instances.class_of(b->id, 0.0);
      const int apart = counts.apart - (options.count_touching_apart ? 0 : counts.apart_touching);
      if (!association::should_merge(counts.together, apart, candidate(a), candidate(b), same_class,
                                     options))
        continue;
      if (a->merged_into != 0 || b->merged_into != 0) continue;
      const bool b_absorbs = b->voxels > a->voxels;
      const std::int32_t from = b_absorbs ? a->id : b->id, into = b_absorbs ? b->id : a->id;
      const bool unexcluded = options.contact_unless_unexcluded && same_class &&
                              counts.apart == 0 && counts.excluded == 0 &&
                              2 * counts.together_carried >= counts.together;
      if (options.min_contact_share > 0 && !unexcluded) {
        // Measured only in a frame that covers the pair together: a pass over the smaller id's
        // leaves, not repeated every frame for a pair the geometry keeps apart.
        if (!std::binary_search(evidence.together.begin(), evidence.together.end(), pair)) continue;
        const InstanceContact contact = instance_contact(m.grids, from, into, m.extent(from));
        if (contact.with == 0 ||
            static_cast<double>(contact.with) <
                options.min_contact_share * static_cast<double>(contact.with_any))
          continue;
      }
      relabel_instance(m.grids, from, into, m.extent(from));
      m.move_extent(from, into);
      m.instances.merge(from, into);  // invalidates the pair iteration
      ++merges;
      again = true;
      break;
    }
  }
  return merges;
}

// The target holding the most voxels of detection d (ties: the first in table order) when they are
// at least `share` (> 0) of its N_d, else 0.
std::int32_t main_target(const association::Contingency& table, int d, double share) {
  if (!(share > 0)) return 0;
  const int best = association::largest_target(table, d);
  return best >= 0 && static_cast<double>(table.at(d, best)) >= share * table.detection_size[d]
             ? table.targets[best]
             : 0;
}

// The fields of a frame's SegmentLabels that come from the map and its options, the same for
// both front ends.
void set_map_labels(SegmentLabels& labels, const Mapper::Impl& m) {
  labels.is_thing_instance = &m.instances.thing_flags();
  labels.moments = m.options.association.likelihood == association::Likelihood::kBhattacharyya;
  labels.weight_cap = static_cast<float>(m.options.association.lap.established_votes);
}

// What association needs of a labelled frame, from either front end.
struct LabelledFrame {
  const std::vector<Segment>* segments = nullptr;
  const SegmentLabels* labels = nullptr;
  const std::vector<int>* support = nullptr;  // pixels / points of each segment with valid depth
  double min_support = 0;                     // stuff segments need this many
  int frame_number = 0;
};

// Association, instance votes and merging after pass 1: one code path for both front ends.
void associate_and_vote(Mapper::Impl& m, const std::vector<LeafSet>& leaves,
                        IntegrationResult& pass1, const LabelledFrame& f, FrameStats& stats) {
  const MapperOptions& o = m.options;
  // Associate thing detections; stuff segments take their class's persistent id.
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<Segment>& segments = *f.segments;
  const SegmentLabels& labels = *f.labels;
  stats.outlier_voxels = filter_detection_outliers(leaves, pass1.voxel_segment, labels,
                                                   pass1.contingency, o.outliers, o.voxel_size);
  association::MapEvidence evidence;
  for (std::size_t s = 0; s < segments.size(); ++s)
    if (labels.detection_of_segment[s] >= 0)
      evidence.detection_category.push_back(segments[s].category_id);
  for (std::int32_t id : pass1.contingency.targets) {
    const InstanceRecord* r = m.instances.find(id);
    evidence.target_votes.push_back(r->class_votes);
    evidence.target_whole_frames.push_back(r->whole_frames);
    evidence.target_parted_frames.push_back(r->parted_frames);
  }
  const association::AssociationResult matched =
      association::associate(pass1.contingency, o.association, &evidence);
  for (std::int32_t id : matched.whole_targets) m.instances.count_seen(id, true);
  for (std::int32_t id : matched.parted_targets) m.instances.count_seen(id, false);
  std::vector<int> segment_of_detection(labels.num_detections, -1);
  for (std::size_t s = 0; s < segments.size(); ++s)
    if (labels.detection_of_segment[s] >= 0)
      segment_of_detection[labels.detection_of_segment[s]] = static_cast<int>(s);
  if (!matched.parts.empty()) {
    // A part that touches the detection matching its target nowhere: evidence that the target
    // holds two objects, which split_pieces() acts on.
    std::vector<std::pair<int, int>> pairs;
    for (const auto& [part, host] : matched.parts)
      pairs.push_back({segment_of_detection[part], segment_of_detection[host]});
    const std::vector<std::int64_t> contacts =
        segment_contacts(leaves, pass1.voxel_segment, pass1.labelled, pairs);
    std::set<std::int32_t> apart;  // once per target and frame
    for (std::size_t k = 0; k < pairs.size(); ++k)
      if (contacts[k] == 0) apart.insert(matched.instance_for_detection[matched.parts[k].second]);
    for (std::int32_t id : apart) m.instances.count_apart_part(id);
  }
  std::vector<std::int32_t> instance_of_segment(segments.size(), 0);
  // The id each detection carries: its match, or the id created for it below.
  std::vector<std::int32_t> carried = matched.instance_for_detection;
  std::map<std::pair<std::int32_t, int>, double> thing_votes;  // (id, category) -> votes
  for (std::size_t s = 0; s < segments.size(); ++s) {
    const Segment& segment = segments[s];
    if (segment.is_thing) {
      const int d = labels.detection_of_segment[s];
      // A detection no voxel centre projects into (tiny or distant) has nothing to label.
      if (d < 0 || pass1.contingency.detection_size[d] == 0) continue;
      std::int32_t id = matched.instance_for_detection[d];
      if (id == 0) {
        id = m.instances.create_thing(f.frame_number);
        ++stats.new_instances;
        carried[d] = id;
        const std::int32_t host = main_target(pass1.contingency, d, o.fragment_inside);
        if (host != 0) m.instances.set_born_inside(id, host);
      }
      instance_of_segment[s] = id;
    } else if ((*f.support)[s] >= f.min_support) {
      instance_of_segment[s] = m.instances.stuff_id(segment.category_id, f.frame_number);
      ++stats.stuff_segments;
    }
    if (instance_of_segment[s] == 0) continue;
    const double votes = o.scores_as_votes ? segment.score : 1.0;
    if (segment.is_thing) {
      double& best = thing_votes[{instance_of_segment[s], segment.category_id}];
      best = std::max(best, votes);
    } else {
      m.instances.vote(instance_of_segment[s], segment.category_id, votes, f.frame_number);
    }
  }
  // Eq. 2 counts one vote per thing instance and frame: the parts of a split object that joined
  // their target (same category) vote once between them, with the best score.
  for (const auto& [key, votes] : thing_votes)
    m.instances.vote(key.first, key.second, votes, f.frame_number);
  stats.detections = labels.num_detections;
  stats.targets = static_cast<int>(pass1.contingency.targets.size());
  stats.matches = matched.matches;
  stats.associate_ms = ms_since(t0);

  const auto t1 = std::chrono::steady_clock::now();
  const auto changes =
      vote_instances(leaves, pass1.voxel_segment, pass1.labelled, instance_of_segment,
                     o.tsdf_vote_weight ? VoteWeight::kTsdf : VoteWeight::kOne,
                     o.released_vote ? VoteRule::kReleased : VoteRule::kPaper);
  for (const auto& [id, delta] : changes.counts) m.instances.add_voxels(id, delta);
  for (const auto& [id, box] : changes.gained) m.extent(id).expand(box);
  if (o.merge_instances)
    stats.merges =
        merge_covered_instances(m, leaves, pass1, carried, segment_of_detection, f.frame_number);
  stats.vote_ms = ms_since(t1);
}

}  // namespace

Mapper::Mapper(const MapperOptions& options) : impl_(std::make_unique<Impl>(options)) {
  if (!(options.voxel_size > 0) || !std::isfinite(options.voxel_size))
    throw std::invalid_argument("--voxel-size must be a positive number of metres");
  if (!(options.effective_truncation() > 0))
    throw std::invalid_argument("--truncation must be positive");
  if (!(options.scale > 0 && options.scale <= 1.0))
    throw std::invalid_argument("--scale must be in (0, 1]");
  association::AssociationOptions& a = impl_->options.association;
  a.covariance_regulariser = association::voxel_variance(options.voxel_size);
}
Mapper::Mapper(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Mapper::~Mapper() = default;
Mapper::Mapper(Mapper&&) noexcept = default;
Mapper& Mapper::operator=(Mapper&&) noexcept = default;

int Mapper::absorb_fragments() {
  Impl& m = *impl_;
  if (m.options.association.method != association::Method::kLap) return 0;
  std::vector<char> fragment(m.instances.size() + 1, 0);
  for (const InstanceRecord& r : m.instances.records())
    fragment[r.id] = r.is_thing && r.merged_into == 0 && r.voxels > 0 &&
                     r.whole_frames + r.parted_frames <= m.options.fragment_frames;
  // Per fragment: (contacts, host id) of the best host; pairs come sorted, so ties keep the lower.
  // The instance a fragment was born inside is a host whatever the classes: the detection lay on
  // that object, and the LAP set it apart mostly for its (swapped) class.
  std::map<std::int32_t, std::pair<std::int64_t, std::int32_t>> host;
  for (const auto& [pair, contacts] : instance_contacts(m.grids, fragment)) {
    const auto [id, other] = pair;
    const InstanceRecord* h = m.instances.find(other);
    if (h == nullptr || !h->is_thing || h->merged_into != 0 || fragment[other]) continue;
    const bool born_inside = m.instances.surviving(m.instances.find(id)->born_inside) == other;
    if (!born_inside && m.instances.class_of(id, 0.0) != m.instances.class_of(other, 0.0)) continue;
    auto& best = host[id];
    if (contacts > best.first) best = {contacts, other};
  }
  // One pass over the leaves for all fragments (hosts are never fragments: no chains).
  std::vector<std::int32_t> into(fragment.size(), 0);
  for (const auto& [id, best] : host) {
    into[id] = best.second;
    m.instances.merge(id, best.second);
    m.move_extent(id, best.second);
  }
  if (!host.empty()) relabel_instances(m.grids, into);
  return static_cast<int>(host.size());
}

int Mapper::split_pieces() {
  Impl& m = *impl_;
  if (m.options.association.method != association::Method::kLap || m.options.split_share <= 0)
    return 0;
  std::vector<char> split(m.instances.size() + 1, 0);
  for (const InstanceRecord& r : m.instances.records())
    split[r.id] =
        r.is_thing && r.merged_into == 0 && r.voxels > 0 &&
        r.apart_part_frames >= m.options.split_min_apart &&
        r.apart_part_frames >= m.options.split_min_apart_share * (r.whole_frames + r.parted_frames);
  const std::vector<SplitPiece> pieces =
      split_disconnected_instances(m.grids, split, m.options.split_share,
                                   [&m](std::int32_t id) { return m.instances.split_off(id); });
  for (const SplitPiece& p : pieces) {
    m.instances.add_voxels(p.from, -p.voxels);
    m.instances.add_voxels(p.into, p.voxels);
    m.extent(p.into).expand(p.origins);
  }
  return static_cast<int>(pieces.size());
}

Mapper::FinishCounts Mapper::finish() {
  FinishCounts counts;
  if (impl_->options.absorb_fragments) counts.fragments_absorbed = absorb_fragments();
  counts.pieces_split = split_pieces();
  return counts;
}

const MapperOptions& Mapper::options() const { return impl_->options; }
const InstanceTable& Mapper::instances() const { return impl_->instances; }
std::size_t Mapper::leaf_count() const { return impl_->leaves; }
std::size_t Mapper::observed_voxel_count() const { return impl_->observed_voxels; }
std::size_t Mapper::core_memory_bytes() const { return impl_->grids.core_memory_bytes(); }
std::size_t Mapper::memory_bytes() const { return impl_->grids.memory_bytes(); }

FrameStats Mapper::integrate(const FrameInput& in) {
  Impl& m = *impl_;
  const MapperOptions& o = m.options;
  FrameStats stats;
  if (!in.camera_to_world.allFinite()) throw std::invalid_argument("pose is not finite");
  if (in.depth.type() != CV_32F || in.depth.cols != in.intrinsics.width ||
      in.depth.rows != in.intrinsics.height)
    throw std::invalid_argument("depth image does not match the intrinsics' size");
  if (!in.intrinsics.valid()) throw std::invalid_argument("intrinsics need positive focal lengths and size");
  if (!in.color.empty() && (in.color.size() != in.depth.size() || in.color.type() != CV_8UC3))
    throw std::invalid_argument("colour image is not 8-bit RGB on the depth grid");

  // Preprocess: resolution, depth range, labels onto the integration grid.
  auto t0 = std::chrono::steady_clock::now();
  DepthFrame frame;
  frame.k = o.scale == 1.0 ? in.intrinsics : in.intrinsics.scaled(o.scale);
  const SegmentationFrame* seg = in.segmentation;
  if (seg && (seg->segment_index.type() != CV_32S || seg->segment_index.size() != in.depth.size()))
    throw std::invalid_argument("segmentation is not on the depth grid");
  // Read in place; copied (into a buffer kept across frames) only when an id is out of range,
  // which then reads as void: the copy was a third of this stage's memory traffic.
  const cv::Mat resampled =
      seg ? resample_nearest(seg->segment_index, in.intrinsics, frame.k) : cv::Mat();
  const int n = seg ? static_cast<int>(seg->segments.size()) : 0;
  const PixelCounts counts =
      clip_depth(resample_nearest(in.depth, in.intrinsics, frame.k), o.depth_min, o.depth_max,
                 m.depth_scratch, seg ? &resampled : nullptr, n);
  frame.depth = m.depth_scratch;
  if (o.with_color && !in.color.empty()) frame.color = resample_nearest(in.color, in.intrinsics, frame.k);
  frame.camera_to_world = in.camera_to_world;
  stats.valid_pixels = counts.valid;

  cv::Mat segment_index;
  LabelPass labels;
  double min_pixels = 0;  // --min-segment-pixels on the integration grid
  if (seg) {
    min_pixels = o.min_segment_pixels * frame.k.width * frame.k.height /
                 (static_cast<double>(in.intrinsics.width) * in.intrinsics.height);
    if (counts.out_of_range) {
      m.segment_scratch_image.create(resampled.rows, resampled.cols, CV_32S);
      segment_index = m.segment_scratch_image;
      const unsigned num = static_cast<unsigned>(n);
      tbb::parallel_for(tbb::blocked_range<int>(0, resampled.rows, 16), [&](const auto& rows) {
        for (int v = rows.begin(); v != rows.end(); ++v) {
          const int* in_row = resampled.ptr<int>(v);
          int* row = segment_index.ptr<int>(v);
          for (int u = 0; u < resampled.cols; ++u)
            row[u] = static_cast<unsigned>(in_row[u]) < num ? in_row[u] : -1;
        }
      });
    } else {
      segment_index = resampled;
    }
    labels.segment_index = &segment_index;
    labels.detection_of_segment.assign(n, -1);
    for (int s = 0; s < n; ++s) {
      if (!seg->segments[s].is_thing) continue;
      if (counts.segment[s] < min_pixels) continue;
      labels.detection_of_segment[s] = labels.num_detections++;
    }
    set_map_labels(labels, m);
  }
  stats.preprocess_ms = ms_since(t0);

  t0 = std::chrono::steady_clock::now();
  IntegrationOptions io;
  io.max_weight = o.max_weight;
  io.carve = o.carve;
  io.label_band = static_cast<float>(o.label_band);
  const BandLeaves band = find_band(frame, m.grids, io, &m.band_scratch);
  std::vector<openvdb::Coord> created;
  const std::vector<LeafSet> leaves = m.grids.touch_leaves(band.origins, &created);
  stats.band_leaves = leaves.size();
  stats.band_ms = ms_since(t0);

  t0 = std::chrono::steady_clock::now();
  IntegrationResult pass1 = integrate_depth(m.grids, leaves, frame, io, seg ? &labels : nullptr,
                                            &band.boxes, std::move(m.segment_scratch));
  stats.integrate_ms = ms_since(t0);
  m.observed_voxels += pass1.newly_observed;
  if (!seg) {
    stats.band_leaves -= m.prune_created(created);
    return stats;
  }

  associate_and_vote(m, leaves, pass1,
                     {&seg->segments, &labels, &counts.segment, min_pixels, in.frame_number},
                     stats);
  m.segment_scratch = std::move(pass1.voxel_segment);
  stats.band_leaves -= m.prune_created(created);
  return stats;
}

FrameStats Mapper::integrate(const PointFrameInput& in) {
  Impl& m = *impl_;
  const MapperOptions& o = m.options;
  FrameStats stats;
  if (!in.sensor_to_world.allFinite()) throw std::invalid_argument("pose is not finite");
  const PointSegmentation* seg = in.segmentation;
  if (seg && seg->segment_of_point.size() != in.points.size())
    throw std::invalid_argument("segmentation has " + std::to_string(seg->segment_of_point.size()) +
                                " entries for " + std::to_string(in.points.size()) + " points");

  // Preprocess: points to world, their segments alongside.
  auto t0 = std::chrono::steady_clock::now();
  PointFrame frame;
  const Eigen::Matrix3d R = in.sensor_to_world.topLeftCorner<3, 3>();
  frame.origin = in.sensor_to_world.topRightCorner<3, 1>();
  frame.points.reserve(in.points.size());
  std::vector<std::int32_t> segment_of_point;
  const int num_segments = seg ? static_cast<int>(seg->segments.size()) : 0;
  std::vector<int> points_of_segment(num_segments, 0);
  for (std::size_t i = 0; i < in.points.size(); ++i) {
    const Eigen::Vector3f& p = in.points[i];
    if (!p.allFinite() || !(p.squaredNorm() > 1e-12f)) continue;
    frame.points.push_back(R * p.cast<double>() + frame.origin);
    if (!seg) continue;
    std::int32_t s = seg->segment_of_point[i];
    if (s >= num_segments || s < -1) s = -1;  // out-of-range ids are void
    segment_of_point.push_back(s);
    if (s >= 0) ++points_of_segment[s];
  }
  stats.valid_pixels = frame.points.size();
  if (o.point_integrator == PointIntegrator::kMerged)
    merge_points(frame, seg ? &segment_of_point : nullptr, o.voxel_size, m.point_merge_scratch);
  PointLabelPass labels;
  if (seg) {
    labels.segment_of_point = &segment_of_point;
    labels.detection_of_segment.assign(num_segments, -1);
    for (int s = 0; s < num_segments; ++s)
      if (seg->segments[s].is_thing && points_of_segment[s] >= o.min_segment_points)
        labels.detection_of_segment[s] = labels.num_detections++;
    set_map_labels(labels, m);
  }
  stats.preprocess_ms = ms_since(t0);

  t0 = std::chrono::steady_clock::now();
  PointIntegrationOptions po;
  po.max_weight = o.max_weight;
  po.carve = o.carve;
  po.label_band = static_cast<float>(o.label_band);
  po.weighting = o.point_weighting;
  PointBand& band = m.point_band_scratch;
  point_band(frame, m.grids, po, band);
  std::vector<openvdb::Coord> created;
  const std::vector<LeafSet> leaves = m.grids.touch_leaves(band.origins, &created);
  stats.band_leaves = leaves.size();
  stats.band_ms = ms_since(t0);

  t0 = std::chrono::steady_clock::now();
  IntegrationResult pass1 = integrate_points(m.grids, leaves, band, frame, po,
                                             seg ? &labels : nullptr, std::move(m.segment_scratch));
  stats.integrate_ms = ms_since(t0);
  m.observed_voxels += pass1.newly_observed;
  if (seg)
    associate_and_vote(m, leaves, pass1,
                       {&seg->segments, &labels, &points_of_segment,
                        static_cast<double>(o.min_segment_points), in.frame_number},
                       stats);
  m.segment_scratch = std::move(pass1.voxel_segment);
  stats.band_leaves -= m.prune_created(created);
  return stats;
}

Mesh Mapper::mesh(MeshColor color) const {
  Mesh mesh = extract_mesh(impl_->grids);
  const double theta = impl_->options.class_threshold;
  mesh.labels.resize(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    mesh.labels[i] = impl_->instances.class_of(mesh.instances[i], theta);
    if (color == MeshColor::kSemantic) mesh.colors[i] = palette(mesh.labels[i]);
    if (color == MeshColor::kInstance) mesh.colors[i] = palette(mesh.instances[i]);
  }
  return mesh;
}

nlohmann::json Mapper::instances_json() const {
  return impl_->instances.to_json(impl_->options.class_threshold, true);
}

void Mapper::save(const std::filesystem::path& path) const {
  MapFile file{impl_->grids, impl_->options.to_json().dump(),
               impl_->instances.to_json(impl_->options.class_threshold).dump()};
  save_map(path, file);
}

Mapper Mapper::load(const std::filesystem::path& path) {
  MapFile file = load_map(path);
  MapperOptions o;
  nlohmann::json opts, table;
  try {
    opts = nlohmann::json::parse(file.options_json);
    table = nlohmann::json::parse(file.instances_json);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path.string(), std::string("malformed map metadata: ") + e.what());
  }
  o.voxel_size = file.grids.settings.voxel_size;
  o.truncation = file.grids.settings.truncation;
  o.with_color = file.grids.settings.with_color;
  o.class_threshold = opts.value("class_threshold", o.class_threshold);
  o.scale = opts.value("scale", o.scale);
  o.depth_min = opts.value("depth_min", o.depth_min);
  o.depth_max = opts.value("depth_max", o.depth_max);
  o.max_weight = opts.value("max_weight", o.max_weight);
  o.carve = opts.value("carve", o.carve);
  InstanceTable instances = table.contains("instances")
                                ? InstanceTable::from_json(table, path.string())
                                : InstanceTable();
  auto impl = std::make_unique<Impl>(o);
  impl->adopt(std::move(file.grids), std::move(instances));
  return Mapper(std::move(impl));
}

Mapper Mapper::resume(const std::filesystem::path& path, const MapperOptions& options) {
  MapFile file = load_map(path);
  const MapSettings& s = file.grids.settings;
  if (s.voxel_size != options.voxel_size || s.truncation != options.effective_truncation() ||
      s.with_color != options.with_color)
    throw InputError(path.string(),
                     "map was built with another voxel size, truncation or colour setting");
  nlohmann::json table;
  try {
    table = nlohmann::json::parse(file.instances_json);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path.string(), std::string("malformed instance table: ") + e.what());
  }
  Mapper mapper(options);
  mapper.impl_->adopt(std::move(file.grids), InstanceTable::from_json(table, path.string()));
  return mapper;
}

Mapper::VoxelSample Mapper::sample(const Eigen::Vector3d& world) const {
  const double vs = impl_->options.voxel_size;
  const openvdb::Coord ijk(static_cast<int>(std::floor(world.x() / vs + 0.5)),
                           static_cast<int>(std::floor(world.y() / vs + 0.5)),
                           static_cast<int>(std::floor(world.z() / vs + 0.5)));
  VoxelSample s;
  const MapGrids& g = impl_->grids;
  s.weight = g.weight->tree().getValue(ijk);
  s.observed = s.weight > 0;
  s.tsdf = g.tsdf->tree().getValue(ijk);
  s.instance = g.instance->tree().getValue(ijk);
  s.instance_weight = g.instance_weight->tree().getValue(ijk);
  return s;
}

PointWeighting parse_point_weighting(const std::string& text) {
  if (text == "constant") return PointWeighting::kConstant;
  if (text == "linear") return PointWeighting::kLinear;
  throw std::invalid_argument("--weighting must be constant or linear, not '" + text + "'");
}

PointIntegrator parse_point_integrator(const std::string& text) {
  if (text == "merged") return PointIntegrator::kMerged;
  if (text == "simple") return PointIntegrator::kSimple;
  throw std::invalid_argument("--point-integrator must be merged or simple, not '" + text + "'");
}

const char* to_string(PointIntegrator integrator) {
  return integrator == PointIntegrator::kMerged ? "merged" : "simple";
}

const char* to_string(PointWeighting weighting) {
  return weighting == PointWeighting::kLinear ? "linear" : "constant";
}

MeshColor parse_mesh_color(const std::string& text) {
  if (text == "rgb") return MeshColor::kRgb;
  if (text == "semantic") return MeshColor::kSemantic;
  if (text == "instance") return MeshColor::kInstance;
  throw std::invalid_argument("--color must be rgb, semantic or instance, not '" + text + "'");
}

}  // namespace pvdb
