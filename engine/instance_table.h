#pragma once
// The map's instances: ids (0 = none, never reused), thing/stuff, class votes (paper eq. 2) and
// when each was seen. Stuff classes own one persistent id each.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace pvdb {

struct InstanceRecord {
  std::int32_t id = 0;
  bool is_thing = true;
  std::map<int, double> class_votes;  // category id -> summed votes (counts or scores)
  int first_frame = -1, last_frame = -1;
};

class InstanceTable {
 public:
  // A fresh thing id.
  std::int32_t create_thing(int frame);
  // The persistent id of a stuff class, created on first use.
  std::int32_t stuff_id(int category, int frame);
  // Adds `votes` for `category` to instance `id` and marks it seen in `frame`.
  void vote(std::int32_t id, int category, double votes, int frame);

  // Paper eq. 2: the category with the most votes when its share exceeds `threshold`, else 0.
  int class_of(std::int32_t id, double threshold) const;
  bool is_thing(std::int32_t id) const;
  // is_thing flags indexed by id (index 0 false), for the integration pass.
  const std::vector<char>& thing_flags() const { return thing_flags_; }
  std::size_t size() const { return records_.size(); }
  const InstanceRecord* find(std::int32_t id) const;
  const std::vector<InstanceRecord>& records() const { return records_; }

  // JSON object {"instances": [...]} with id, class (at `threshold`), thing, votes, frames, plus
  // voxel counts when given (indexed by id).
  nlohmann::json to_json(double threshold, const std::vector<std::int64_t>& voxel_counts = {}) const;
  // Inverse of to_json; throws InputError naming `source` on malformed content.
  static InstanceTable from_json(const nlohmann::json& j, const std::string& source);

 private:
  std::int32_t add(bool is_thing, int frame);
  std::vector<InstanceRecord> records_;  // records_[id - 1]
  std::vector<char> thing_flags_{0};
  std::map<int, std::int32_t> stuff_ids_;
};

}  // namespace pvdb
