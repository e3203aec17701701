#include "io/scannet_gt.h"

#include <algorithm>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <unordered_map>
#include <vector>

#include "io/categories.h"
#include "io/error.h"
#include "io/ply.h"

namespace pvdb {

namespace {
nlohmann::json read_json(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "cannot open file");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path.string(), "malformed JSON (" + std::string(e.what()).substr(0, 80) + ")");
  }
}

bool is_int_array(const nlohmann::json& j) {
  return j.is_array() &&
         std::all_of(j.begin(), j.end(), [](const auto& v) { return v.is_number_integer(); });
}
}  // namespace

std::filesystem::path scannet_scene_dir(const std::filesystem::path& dir,
                                        const std::string& scene) {
  return std::filesystem::is_directory(dir / scene) ? dir / scene : dir;
}

ScanNetScene read_scannet_gt(const std::filesystem::path& dir, const std::string& scene,
                             const LabelTable& table) {
  const std::filesystem::path root = scannet_scene_dir(dir, scene);
  const std::filesystem::path mesh_path = root / (scene + "_vh_clean_2.ply");
  const std::filesystem::path segs_path = root / (scene + "_vh_clean_2.0.010000.segs.json");
  const std::filesystem::path aggregation_path = root / (scene + ".aggregation.json");
  for (const auto& p : {mesh_path, segs_path, aggregation_path}) {
    if (!std::filesystem::exists(p))
      throw MissingInputError(p.string(), "ground-truth file not found");
  }

  ScanNetScene result;
  result.name = scene;
  result.mesh = read_ply(mesh_path);
  const std::size_t n = result.mesh.vertices.size();

  const nlohmann::json segs = read_json(segs_path);
  if (!segs.is_object() || !segs.contains("segIndices") || !is_int_array(segs["segIndices"])) {
    throw InputError(segs_path.string(), "expected an integer array \"segIndices\"");
  }
  const auto& seg_indices = segs["segIndices"];
  if (seg_indices.size() != n) {
    throw InputError(segs_path.string(), "segIndices has " + std::to_string(seg_indices.size()) +
                                             " entries but the mesh has " + std::to_string(n) +
                                             " vertices");
  }
  std::unordered_map<long long, std::vector<std::size_t>> vertices_of_segment;
  for (std::size_t v = 0; v < n; ++v) {
    vertices_of_segment[seg_indices[v].get<long long>()].push_back(v);
  }

  const nlohmann::json aggregation = read_json(aggregation_path);
  if (!aggregation.is_object() || !aggregation.contains("segGroups") ||
      !aggregation["segGroups"].is_array()) {
    throw InputError(aggregation_path.string(), "expected a \"segGroups\" array");
  }
  const CategorySet categories = CategorySet::scannet20();
  // Things get objectId + 1, stuff classes the ids after the largest: all must fit int32.
  const int stuff_classes =
      static_cast<int>(std::count_if(categories.all().begin(), categories.all().end(),
                                     [](const Category& c) { return !c.is_thing; }));
  const int max_object_id = std::numeric_limits<std::int32_t>::max() - 1 - stuff_classes;
  std::vector<int> object_of_vertex(n, -1);
  std::vector<std::int32_t> class_of_vertex(n, 0);
  int max_object = -1;
  for (std::size_t g = 0; g < aggregation["segGroups"].size(); ++g) {
    const auto& group = aggregation["segGroups"][g];
    const std::string at = "segGroup " + std::to_string(g) + ": ";
    if (!group.is_object() || !group.contains("objectId") ||
        !group["objectId"].is_number_integer() || !group.contains("label") ||
        !group["label"].is_string() || !group.contains("segments") ||
        !is_int_array(group["segments"])) {
      throw InputError(aggregation_path.string(),
                       at + "needs an integer \"objectId\", a string \"label\" and an integer "
                            "array \"segments\"");
    }
    const auto& object_id = group["objectId"];  // non-negative JSON integers are stored unsigned
    if (!object_id.is_number_unsigned() && object_id.get<long long>() < 0) {
      throw InputError(aggregation_path.string(),
                       at + "negative objectId " + std::to_string(object_id.get<long long>()));
    }
    if (object_id.get<unsigned long long>() > static_cast<unsigned long long>(max_object_id)) {
      throw InputError(aggregation_path.string(), at + "objectId " + object_id.dump() +
                                                      " exceeds " + std::to_string(max_object_id) +
                                                      " (instance ids are 32-bit)");
    }
    const int object = object_id.get<int>();
    max_object = std::max(max_object, object);
    const int nyu40 = table.nyu40_of_name(group["label"].get<std::string>());
    const std::int32_t cls = categories.find(nyu40) ? nyu40 : 0;
    for (const auto& segment : group["segments"]) {
      const auto it = vertices_of_segment.find(segment.get<long long>());
      if (it == vertices_of_segment.end()) {
        throw InputError(aggregation_path.string(),
                         at + "segment " + std::to_string(segment.get<long long>()) +
                             " does not occur in " + segs_path.filename().string());
      }
      for (std::size_t v : it->second) {
        object_of_vertex[v] = object;
        class_of_vertex[v] = cls;
      }
    }
  }

  std::unordered_map<int, std::int32_t> stuff_instance;  // class -> instance id
  std::int32_t next_id = max_object + 2;
  for (const Category& c : categories.all()) {
    if (!c.is_thing) stuff_instance[c.id] = next_id++;
  }
  result.mesh.labels = class_of_vertex;
  result.mesh.instances.assign(n, 0);
  for (std::size_t v = 0; v < n; ++v) {
    const std::int32_t cls = class_of_vertex[v];
    if (cls == 0) continue;
    result.mesh.instances[v] =
        categories.find(cls)->is_thing ? object_of_vertex[v] + 1 : stuff_instance.at(cls);
  }
  return result;
}

}  // namespace pvdb
