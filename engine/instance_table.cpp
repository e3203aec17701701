#include "engine/instance_table.h"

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

const InstanceRecord* InstanceTable::find(std::int32_t id) const {
  if (id <= 0 || id > static_cast<std::int32_t>(records_.size())) return nullptr;
  return &records_[id - 1];
}

nlohmann::json InstanceTable::to_json(double threshold,
                                      const std::vector<std::int64_t>& voxel_counts) const {
  nlohmann::json list = nlohmann::json::array();
  for (const InstanceRecord& r : records_) {
    nlohmann::json votes = nlohmann::json::object();
    for (const auto& [category, v] : r.class_votes) votes[std::to_string(category)] = v;
    nlohmann::json item = {{"id", r.id},
                           {"class", class_of(r.id, threshold)},
                           {"thing", r.is_thing},
                           {"class_votes", votes},
                           {"first_frame", r.first_frame},
                           {"last_frame", r.last_frame}};
    if (static_cast<std::size_t>(r.id) < voxel_counts.size()) item["voxels"] = voxel_counts[r.id];
    list.push_back(item);
  }
  return {{"class_threshold", threshold}, {"instances", list}};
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
      if (!thing) {
        if (r.class_votes.size() != 1) throw InputError(source, "a stuff instance needs one class");
        table.stuff_ids_[r.class_votes.begin()->first] = id;
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(source, std::string("malformed instance table: ") + e.what());
  } catch (const std::invalid_argument&) {
    throw InputError(source, "malformed instance table: non-numeric class id");
  }
  return table;
}

}  // namespace pvdb
