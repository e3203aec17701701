#include "io/categories.h"

#include <algorithm>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "io/error.h"

namespace pvdb {

CategorySet::CategorySet(std::vector<Category> categories) : categories_(std::move(categories)) {
  for (const Category& c : categories_) {
    if (c.id <= 0 || c.id > 1 << 20) {
      throw InputError("categories", "category id " + std::to_string(c.id) + " out of range");
    }
    if (c.id >= static_cast<int>(index_by_id_.size())) index_by_id_.resize(c.id + 1, -1);
    if (index_by_id_[c.id] != -1) {
      throw InputError("categories", "category id " + std::to_string(c.id) + " repeated");
    }
    index_by_id_[c.id] = static_cast<int>(&c - categories_.data());
  }
}

CategorySet CategorySet::scannet20() {
  return CategorySet({{1, "wall", false},         {2, "floor", false},
                      {3, "cabinet", true},       {4, "bed", true},
                      {5, "chair", true},         {6, "sofa", true},
                      {7, "table", true},         {8, "door", true},
                      {9, "window", true},        {10, "bookshelf", true},
                      {11, "picture", true},      {12, "counter", true},
                      {14, "desk", true},         {16, "curtain", true},
                      {24, "refrigerator", true}, {28, "shower curtain", true},
                      {33, "toilet", true},       {34, "sink", true},
                      {36, "bathtub", true},      {39, "otherfurniture", true}});
}

CategorySet CategorySet::read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open categories file");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path, "malformed JSON (" + std::string(e.what()).substr(0, 80) + ")");
  }
  if (!j.is_object() || !j.contains("categories") || !j["categories"].is_array()) {
    throw InputError(path, "expected an object with a \"categories\" array");
  }
  std::vector<Category> categories;
  for (const auto& c : j["categories"]) {
    if (!c.is_object() || !c.contains("id") || !c["id"].is_number_integer()) {
      throw InputError(path, "every category needs an integer \"id\"");
    }
    const auto& id = c["id"];  // non-negative JSON integers are stored unsigned
    constexpr long long kMin = std::numeric_limits<int>::min(),
                        kMax = std::numeric_limits<int>::max();
    const bool fits_int =
        id.is_number_unsigned()
            ? id.get<unsigned long long>() <= static_cast<unsigned long long>(kMax)
            : id.get<long long>() >= kMin && id.get<long long>() <= kMax;
    if (!fits_int) throw InputError(path, "category id " + id.dump() + " out of range");
    Category cat;
    cat.id = static_cast<int>(id.get<long long>());
    const std::string at = "category " + std::to_string(cat.id) + ": ";
    if (c.contains("name") && !c["name"].is_string()) {
      throw InputError(path, at + "\"name\" must be a string");
    }
    cat.name = c.value("name", std::to_string(cat.id));
    const auto thing = c.value("isthing", nlohmann::json(1));
    if (!thing.is_boolean() && !thing.is_number_integer()) {
      throw InputError(path, at + "\"isthing\" must be a boolean or an integer");
    }
    cat.is_thing = thing.is_boolean() ? thing.get<bool>() : thing.get<long long>() != 0;
    categories.push_back(cat);
  }
  try {
    return CategorySet(std::move(categories));
  } catch (const InputError& e) {
    throw InputError(path, std::string(e.what()).substr(std::string("categories: ").size()));
  }
}

const Category* CategorySet::find(int id) const {
  if (id <= 0 || id >= static_cast<int>(index_by_id_.size()) || index_by_id_[id] < 0)
    return nullptr;
  return &categories_[index_by_id_[id]];
}

int CategorySet::max_id() const {
  int m = 0;
  for (const auto& c : categories_) m = std::max(m, c.id);
  return m;
}

}  // namespace pvdb
