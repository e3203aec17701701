#include "io/semantic_kitti.h"

#include <array>
#include <utility>

namespace pvdb {

CategorySet semantic_kitti_categories() {
  static const char* const names[] = {
      "car",          "bicycle", "motorcycle", "truck",    "other-vehicle", "person",   "bicyclist",
      "motorcyclist", "road",    "parking",    "sidewalk", "other-ground",  "building", "fence",
      "vegetation",   "trunk",   "terrain",    "pole",     "traffic-sign"};
  std::vector<Category> categories;
  for (int id = 1; id <= 19; ++id) categories.push_back({id, names[id - 1], id <= 8});
  return CategorySet(std::move(categories));
}

int semantic_kitti_train_id(std::uint32_t raw) {
  // learning_map of semantic-kitti.yaml: raw id -> train id.
  static const std::pair<std::uint32_t, int> map[] = {
      {0, 0},   {1, 0},   {10, 1},  {11, 2},  {13, 5},  {15, 3},  {16, 5},  {18, 4},  {20, 5},
      {30, 6},  {31, 7},  {32, 8},  {40, 9},  {44, 10}, {48, 11}, {49, 12}, {50, 13}, {51, 14},
      {52, 0},  {60, 9},  {70, 15}, {71, 16}, {72, 17}, {80, 18}, {81, 19}, {99, 0},  {252, 1},
      {253, 7}, {254, 6}, {255, 8}, {256, 5}, {257, 5}, {258, 4}, {259, 5}};
  static const std::array<int, 260> table = [] {
    std::array<int, 260> t;
    t.fill(-1);
    for (const auto& [from, to] : map) t[from] = to;
    return t;
  }();
  return raw < table.size() ? table[raw] : -1;
}

}  // namespace pvdb
