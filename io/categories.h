#pragma once
// Category sets: which category ids exist, their names, and which are things (countable
// instances) or stuff (one segment per class). Ids are those of the segmentation's own set
// (for ScanNet: nyu40 ids of the 20 benchmark classes). A set never holds an id twice; lookups
// of unknown ids return nullptr rather than throw.
#include <string>
#include <vector>

namespace pvdb {

struct Category {
  int id = 0;
  std::string name;
  bool is_thing = true;
};

class CategorySet {
 public:
  CategorySet() = default;
  explicit CategorySet(std::vector<Category> categories);

  // The 20 ScanNet benchmark classes (nyu40 ids 1 2 3 4 5 6 7 8 9 10 11 12 14 16 24 28 33 34 36
  // 39); wall (1) and floor (2) are stuff, the rest things.
  static CategorySet scannet20();
  // A COCO-panoptic categories JSON: {"categories": [{"id", "name", "isthing"}]}. Throws
  // InputError naming the file when it is missing, malformed, or repeats an id.
  static CategorySet read_json(const std::string& path);

  // The category with this id, or nullptr when the id is not in the set.
  const Category* find(int id) const;
  const std::vector<Category>& all() const { return categories_; }
  int max_id() const;

 private:
  std::vector<Category> categories_;
  std::vector<int> index_by_id_;  // id -> position in categories_, -1 when absent
};

}  // namespace pvdb
