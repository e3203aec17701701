// Regression inputs under tests/data/bad/ (found by reading the readers or by the fuzz targets
// of tests/fuzz/): each gives an InputError naming the file and the problem, never a crash or
// another exception. Multi-file inputs keep the fuzz targets' layout: the files' bytes joined
// by pvdb::fuzz::kPartSeparator, replayed exactly as the target that found them reads them.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include "io/categories.h"
#include "io/error.h"
#include "io/label_table.h"
#include "io/ply.h"
#include "io/scannet_gt.h"
#include "tests/fuzz/fuzz_input.h"

namespace fs = std::filesystem;

namespace {
const fs::path kBad = fs::path(PVDB_SOURCE_DIR) / "tests" / "data" / "bad";

std::string read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The InputError message of `read`; fails the test when it returns or throws anything else.
std::string input_error_of(const std::function<void()>& read) {
  try {
    read();
  } catch (const pvdb::InputError& e) {
    return e.what();
  }
  FAIL("no InputError");
  return "";
}

// Writes the parts of a multi-file regression input into the scratch folder under `names`.
void unpack(const std::string& file, const std::vector<std::string>& names) {
  const std::string bytes = read_bytes(kBad / file);
  const auto parts = pvdb::fuzz::split_parts(reinterpret_cast<const std::uint8_t*>(bytes.data()),
                                             bytes.size(), names.size());
  for (std::size_t i = 0; i < names.size(); ++i) pvdb::fuzz::write_scratch(names[i], parts[i]);
}

struct Case {
  std::string file;
  std::string message;  // expected after "PATH: "
};

// Every file of tests/data/bad/ but the map_* ones must appear in one of these tables (checked
// below).
const std::vector<Case> kPlyCases = {
    {"ply_nan_face_index.ply", "face 0 has vertex index nan outside 0..3"},
    {"ply_huge_vertex_count.ply",
     "truncated ascii data in element 'vertex' row 1 of 1000000000000000, property 'x'"},
    {"ply_repeated_vertex_element.ply", "PLY header line 7: element 'vertex' repeated"},
    {"ply_instance_out_of_range.ply", "vertex 0 has instance 1e+20, not a 32-bit integer"},
    {"ply_huge_list_length.ply", "bad list length in element 'veace' row 1"},
};
const std::vector<Case> kCategoryCases = {
    {"categories_isthing_string.json", "category 1: \"isthing\" must be a boolean or an integer"},
    {"categories_name_number.json", "category 1: \"name\" must be a string"},
    {"categories_id_overflow.json", "category id 4294967297 out of range"},
};
// ScanNet 3D ground truth: mesh PLY, segs JSON, aggregation JSON (fuzz_scannet_gt's layout).
const std::vector<Case> kScanNetGtCases = {
    {"scannet_gt_object_id_overflow",
     "segGroup 0: objectId 2147483647 exceeds 2147483644 (instance ids are 32-bit)"},
};
const std::vector<std::string> kScanNetGtFiles = {"gt/scene0000_00_vh_clean_2.ply",
                                                  "gt/scene0000_00_vh_clean_2.0.010000.segs.json",
                                                  "gt/scene0000_00.aggregation.json"};
}  // namespace

TEST_CASE("bad PLY files give one clear InputError", "[io][bad]") {
  for (const Case& c : kPlyCases) {
    INFO(c.file);
    const fs::path path = kBad / c.file;
    CHECK(input_error_of([&] { pvdb::read_ply(path); }) == path.string() + ": " + c.message);
  }
}

TEST_CASE("bad categories JSON files give one clear InputError", "[io][bad]") {
  for (const Case& c : kCategoryCases) {
    INFO(c.file);
    const fs::path path = kBad / c.file;
    CHECK(input_error_of([&] { pvdb::CategorySet::read_json(path.string()); }) ==
          path.string() + ": " + c.message);
  }
}

TEST_CASE("bad ScanNet ground truth gives one clear InputError", "[io][bad]") {
  const pvdb::LabelTable table(pvdb::LabelTableVersion::kV2, {{1, 1}, {2, 5}, {3, 2}},
                               {{"wall", 1}, {"chair", 5}, {"floor", 2}});
  for (const Case& c : kScanNetGtCases) {
    INFO(c.file);
    unpack(c.file, kScanNetGtFiles);
    const std::string message = input_error_of(
        [&] { pvdb::read_scannet_gt(pvdb::fuzz::scratch_dir() / "gt", "scene0000_00", table); });
    CHECK_THAT(message, Catch::EndsWith(c.message));
    CHECK(message.find("scene0000_00") != std::string::npos);
  }
}

TEST_CASE("every regression input has a test", "[io][bad]") {
  std::set<std::string> listed;
  for (const auto* table : {&kPlyCases, &kCategoryCases, &kScanNetGtCases})
    for (const Case& c : *table) listed.insert(c.file);
  std::set<std::string> present;
  for (const auto& entry : fs::directory_iterator(kBad)) {
    const std::string name = entry.path().filename();
    // The .vdb maps need pvdb_grids: tests/test_grids_map_guard.cpp lists them the same way.
    if (name.rfind("map_", 0) != 0) present.insert(name);
  }
  CHECK(present == listed);
}
