#pragma once
// The map's instances: ids (0 = none, never reused), thing/stuff, class votes (paper eq. 2) and
// when each was seen. Stuff classes own one persistent id each.
#include <cstdint>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace pvdb {

struct InstanceRecord {
  std::int32_t id = 0;
  bool is_thing = true;
  std::map<int, double> class_votes;  // category id -> summed votes (counts or scores)
  int first_frame = -1, last_frame = -1;
  std::int64_t voxels = 0;       // map voxels holding this id (kept up to date by the Mapper)
  std::int32_t merged_into = 0;  // the id that absorbed this one (0 = not merged)
  int whole_frames = 0, parted_frames = 0;  // frames matched whole / with a part (gated LAP)
  int apart_part_frames = 0;  // of the parted frames, those whose part touched the match nowhere
  // The instance holding most of the voxels of the detection that created this one, when that
  // share reached MapperOptions::fragment_inside (0 = none): a new id for a detection of an
  // existing instance the LAP did not match (mostly a class swap on a split).
  std::int32_t born_inside = 0;
};

// Per pair of thing ids: frames where one detection covered both, where two held them, where
// one was carried by a detection while the other was in view outside it, where the detection
// covering both carried one of them, and, of the frames two held them, those whose two detections
// shared a voxel face once the pair had been covered together.
struct PairCounts {
  int together = 0, apart = 0, excluded = 0, together_carried = 0, apart_touching = 0;
};

class InstanceTable {
 public:
  // A fresh thing id.
  std::int32_t create_thing(int frame);
  // A fresh thing id with the votes, frames and counts of thing `id` (no voxels, no pairs).
  std::int32_t split_off(std::int32_t id);
  // The persistent id of a stuff class, created on first use.
  std::int32_t stuff_id(int category, int frame);
  // Adds `votes` for `category` to instance `id` and marks it seen in `frame`.
  void vote(std::int32_t id, int category, double votes, int frame);
  // Records that `id` was born from a detection lying mostly on instance `host`.
  void set_born_inside(std::int32_t id, std::int32_t host);
  // Counts one frame in which `id` was matched whole (or with a part).
  void count_seen(std::int32_t id, bool whole);
  // Counts one parted frame of `id` whose part shared no voxel face with the detection matching it.
  void count_apart_part(std::int32_t id);
  // Adds `delta` to the voxel count of `id` (ids outside the table are ignored).
  void add_voxels(std::int32_t id, std::int64_t delta);
  // Replaces every voxel count: counts[id] (missing entries = 0).
  void set_voxel_counts(const std::vector<std::int64_t>& counts);

  // Merge evidence between thing ids (first < second), kept across frames and checkpoints.
  // A frame whose detection covered a and b (and carried one of them when `carried`).
  void count_together(std::int32_t a, std::int32_t b, bool carried);
  void count_apart(std::int32_t a, std::int32_t b);
  void count_excluded(std::int32_t a, std::int32_t b);
  void count_apart_touching(std::int32_t a, std::int32_t b);
  const std::map<std::pair<std::int32_t, std::int32_t>, PairCounts>& pair_counts() const {
    return pairs_;
  }
  // The pairs with together > 0 (sorted): the only ones a merge rule needing covered-together
  // frames has to look at, a few among the many pairs only ever seen apart.
  const std::set<std::pair<std::int32_t, std::int32_t>>& together_pairs() const {
    return together_;
  }
  // Moves `from` into `into`: class votes summed, voxel count moved, frames widened, `from`
  // marked merged_into; pair counts of `from` go to `into` (the larger of the two pairs' counts,
  // a lower bound of their distinct frames), the pair itself dropped.
  // O(pairs) for the scan, O(pairs of `from` x log pairs) for the moves.
  void merge(std::int32_t from, std::int32_t into);

  // Paper eq. 2: the category with the most votes when its share exceeds `threshold`, else 0.
  int class_of(std::int32_t id, double threshold) const;
  bool is_thing(std::int32_t id) const;
  // `id` after following merged_into to the id that holds its voxels now (0 stays 0).
  std::int32_t surviving(std::int32_t id) const;
  // is_thing flags indexed by id (index 0 false), for the integration pass.
  const std::vector<char>& thing_flags() const { return thing_flags_; }
  std::size_t size() const { return records_.size(); }
  const InstanceRecord* find(std::int32_t id) const;
  const std::vector<InstanceRecord>& records() const { return records_; }

  // JSON object {"instances": [...], "pairs": [...]}: every record with id, class (at
  // `threshold`), thing, votes, frames, voxels, merged_into, born_inside; and the pair counts. The
  // full state, for map files and checkpoints. With `owners_only`, records that own no voxels and
  // were not merged (ghosts: ids given once whose voxels never flipped to them) are left out, as in
  // instances.json.
  nlohmann::json to_json(double threshold, bool owners_only = false) const;
  // Inverse of to_json; throws InputError naming `source` on malformed content.
  static InstanceTable from_json(const nlohmann::json& j, const std::string& source);

 private:
  std::int32_t add(bool is_thing, int frame);
  std::vector<InstanceRecord> records_;  // records_[id - 1]
  std::vector<char> thing_flags_{0};
  std::map<int, std::int32_t> stuff_ids_;
  std::map<std::pair<std::int32_t, std::int32_t>, PairCounts> pairs_;
  std::set<std::pair<std::int32_t, std::int32_t>> together_;  // keys of pairs_ with together > 0
};

}  // namespace pvdb
