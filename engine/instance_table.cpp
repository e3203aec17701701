#include "engine/instance_table.h"

#include <algorithm>
#include <nlohmann/json.hpp>

#include "io/error.h"

namespace pvdb {

std::int32_t InstanceTable::add(bool is_thing, int frame) {
  InstanceRecord r;
  r.id = static_cast<std::int32_t>(records_.size() + 1);
  r.is_thing = is_thing;
  r.first_frame = r.last_frame = frame;
  records_.push_back(r);
  thing_flags_.push_back(is_thing ? 1 : 0);
  return r.id;
}

std::int32_t InstanceTable::create_thing(int frame) { return add(true, frame); }

std::int32_t InstanceTable::split_off(std::int32_t id) {
  const InstanceRecord source = records_.at(id - 1);
  const std::int32_t piece = add(true, source.first_frame);
  InstanceRecord& r = records_.back();
  r.class_votes = source.class_votes;
  r.last_frame = source.last_frame;
  r.whole_frames = source.whole_frames;
  r.parted_frames = source.parted_frames;
  r.apart_part_frames = source.apart_part_frames;
  return piece;
}

std::int32_t InstanceTable::stuff_id(int category, int frame) {
  auto it = stuff_ids_.find(category);
  if (it != stuff_ids_.end()) return it->second;
  const std::int32_t id = add(false, frame);
  stuff_ids_[category] = id;
  return id;
}

void InstanceTable::vote(std::int32_t id, int category, double votes, int frame) {
  InstanceRecord& r = records_.at(id - 1);
  r.class_votes[category] += votes;
  if (r.first_frame < 0) r.first_frame = frame;
  r.last_frame = frame;
}

void InstanceTable::add_voxels(std::int32_t id, std::int64_t delta) {
  if (id > 0 && id <= static_cast<std::int32_t>(records_.size())) records_[id - 1].voxels += delta;
}

void InstanceTable::count_seen(std::int32_t id, bool whole) {
  InstanceRecord& r = records_.at(id - 1);
  ++(whole ? r.whole_frames : r.parted_frames);
}

void InstanceTable::count_apart_part(std::int32_t id) { ++records_.at(id - 1).apart_part_frames; }

void InstanceTable::set_born_inside(std::int32_t id, std::int32_t host) {
  records_.at(id - 1).born_inside = host;
}

void InstanceTable::set_voxel_counts(const std::vector<std::int64_t>& counts) {
  for (InstanceRecord& r : records_)
    r.voxels = static_cast<std::size_t>(r.id) < counts.size() ? counts[r.id] : 0;
}

void InstanceTable::count_together(std::int32_t a, std::int32_t b, bool carried) {
  PairCounts& counts = pairs_[{a, b}];
  ++counts.together;
  if (carried) ++counts.together_carried;
  together_.insert({a, b});
}

void InstanceTable::count_apart(std::int32_t a, std::int32_t b) { ++pairs_[{a, b}].apart; }

void InstanceTable::count_excluded(std::int32_t a, std::int32_t b) { ++pairs_[{a, b}].excluded; }

void InstanceTable::count_apart_touching(std::int32_t a, std::int32_t b) {
  ++pairs_[{a, b}].apart_touching;
}

void InstanceTable::merge(std::int32_t from, std::int32_t into) {
  InstanceRecord& f = records_.at(from - 1);
  InstanceRecord& t = records_.at(into - 1);
  for (const auto& [category, votes] : f.class_votes) t.class_votes[category] += votes;
  f.class_votes.clear();
  t.voxels += f.voxels;
  f.voxels = 0;
  t.whole_frames += f.whole_frames;
  t.parted_frames += f.parted_frames;
  t.apart_part_frames += f.apart_part_frames;
  t.first_frame = std::min(t.first_frame, f.first_frame);
  t.last_frame = std::max(t.last_frame, f.last_frame);
  f.merged_into = into;
  std::vector<std::pair<std::pair<std::int32_t, std::int32_t>, PairCounts>> of_from;
  for (auto it = pairs_.begin(); it != pairs_.end();) {
    if (it->first.first != from && it->first.second != from) {
      ++it;
      continue;
    }
    of_from.emplace_back(*it);
    together_.erase(it->first);
    it = pairs_.erase(it);
  }
  for (const auto& [pair, counts] : of_from) {
    std::pair<std::int32_t, std::int32_t> p = pair;
    if (p.first == from) p.first = into;
    if (p.second == from) p.second = into;
    if (p.first == p.second) continue;
    if (p.first > p.second) std::swap(p.first, p.second);
    // The larger of the two counts, not their sum: a frame in which one detection covered
    // `from`, `into` and the third id (or three detections held them) counted for both pairs,
    // and the sum would count it twice.
    PairCounts& c = pairs_[p];
    c.together = std::max(c.together, counts.together);
    c.apart = std::max(c.apart, counts.apart);
    c.excluded = std::max(c.excluded, counts.excluded);
    c.together_carried = std::max(c.together_carried, counts.together_carried);
    c.apart_touching = std::max(c.apart_touching, counts.apart_touching);
    if (c.together > 0) together_.insert(p);
  }
}

int InstanceTable::class_of(std::int32_t id, double threshold) const {
  const InstanceRecord* r = find(id);
  if (!r || r->class_votes.empty()) return 0;
  double total = 0, best = -1;
  int best_class = 0;
  for (const auto& [category, votes] : r->class_votes) {
    total += votes;
    if (votes > best) {  // ties: the smaller category id (map order)
      best = votes;
      best_class = category;
    }
  }
  return total > 0 && best / total > threshold ? best_class : 0;
}

bool InstanceTable::is_thing(std::int32_t id) const {
  const InstanceRecord* r = find(id);
  return r && r->is_thing;
}

std::int32_t InstanceTable::surviving(std::int32_t id) const {
  // merge() only ever moves an id into an unmerged one, so the chain ends.
  for (const InstanceRecord* r = find(id); r && r->merged_into != 0; r = find(id))
    id = r->merged_into;
  return id;
}

const InstanceRecord* InstanceTable::find(std::int32_t id) const {
  if (id <= 0 || id > static_cast<std::int32_t>(records_.size())) return nullptr;
  return &records_[id - 1];
}

nlohmann::json InstanceTable::to_json(double threshold, bool owners_only) const {
  nlohmann::json list = nlohmann::json::array();
  for (const InstanceRecord& r : records_) {
    if (owners_only && r.voxels == 0 && r.merged_into == 0) continue;
    nlohmann::json votes = nlohmann::json::object();
    for (const auto& [category, v] : r.class_votes) votes[std::to_string(category)] = v;
    nlohmann::json item = {{"id", r.id},
                           {"class", class_of(r.id, threshold)},
                           {"thing", r.is_thing},
                           {"class_votes", votes},
                           {"first_frame", r.first_frame},
                           {"last_frame", r.last_frame},
                           {"voxels", r.voxels},
                           {"whole_frames", r.whole_frames},
                           {"parted_frames", r.parted_frames},
                           {"apart_part_frames", r.apart_part_frames}};
    if (r.merged_into != 0) item["merged_into"] = r.merged_into;
    if (r.born_inside != 0) item["born_inside"] = r.born_inside;
    list.push_back(item);
  }
  nlohmann::json pairs = nlohmann::json::array();
  for (const auto& [pair, counts] : pairs_)
    pairs.push_back({pair.first, pair.second, counts.together, counts.apart, counts.excluded,
                     counts.together_carried, counts.apart_touching});
  return {{"class_threshold", threshold}, {"instances", list}, {"pairs", pairs}};
}

InstanceTable InstanceTable::from_json(const nlohmann::json& j, const std::string& source) {
  InstanceTable table;
  try {
    for (const auto& item : j.at("instances")) {
      const std::int32_t id = item.at("id").get<std::int32_t>();
      if (id != static_cast<std::int32_t>(table.records_.size() + 1))
        throw InputError(source, "instance ids must run 1..N in order");
      const bool thing = item.at("thing").get<bool>();
      table.add(thing, item.at("first_frame").get<int>());
      InstanceRecord& r = table.records_.back();
      r.last_frame = item.at("last_frame").get<int>();
      for (const auto& [category, v] : item.at("class_votes").items())
        r.class_votes[std::stoi(category)] = v.get<double>();
      r.voxels = item.value("voxels", std::int64_t{0});
      r.merged_into = item.value("merged_into", std::int32_t{0});
      r.whole_frames = item.value("whole_frames", 0);
      r.parted_frames = item.value("parted_frames", 0);
      r.apart_part_frames = item.value("apart_part_frames", 0);
      if (r.merged_into < 0 || r.merged_into == id ||
          r.merged_into > static_cast<std::int32_t>(j.at("instances").size()))
        throw InputError(source, "instance " + std::to_string(id) + " merged into an invalid id");
      r.born_inside = item.value("born_inside", std::int32_t{0});
      if (r.born_inside < 0 || r.born_inside == id ||
          r.born_inside > static_cast<std::int32_t>(j.at("instances").size()))
        throw InputError(source, "instance " + std::to_string(id) + " born inside an invalid id");
      if (!thing) {
        if (r.class_votes.size() != 1) throw InputError(source, "a stuff instance needs one class");
        table.stuff_ids_[r.class_votes.begin()->first] = id;
      }
    }
    for (const auto& p : j.value("pairs", nlohmann::json::array())) {
      const auto a = p.at(0).get<std::int32_t>(), b = p.at(1).get<std::int32_t>();
      if (!(a > 0 && a < b && b <= static_cast<std::int32_t>(table.records_.size())))
        throw InputError(source, "malformed instance table: pair of ids out of range");
      // Tables written before exclusions (touching frames) were counted hold four (six) entries.
      table.pairs_[{a, b}] = {
          p.at(2).get<int>(), p.at(3).get<int>(), p.size() > 4 ? p.at(4).get<int>() : 0,
          p.size() > 5 ? p.at(5).get<int>() : 0, p.size() > 6 ? p.at(6).get<int>() : 0};
      if (p.at(2).get<int>() > 0) table.together_.insert({a, b});
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(source, std::string("malformed instance table: ") + e.what());
  } catch (const std::invalid_argument&) {
    throw InputError(source, "malformed instance table: non-numeric class id");
  }
  return table;
}

}  // namespace pvdb
