// ScanNet ground truth: per-vertex class and instance from mesh + segs + aggregation + table.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <set>

#include "io/categories.h"
#include "io/error.h"
#include "io/label_table.h"
#include "io/ply.h"
#include "io/scannet_gt.h"

namespace fs = std::filesystem;

namespace {
const char* const kTable =
    "id\traw_category\tcategory\tcount\tnyu40id\n"
    "1\twall\twall\t1\t1\n"
    "2\toffice chair\tchair\t1\t5\n"
    "3\tpillow\tpillow\t1\t18\n"
    "4\tkitchen cabinet\tcabinet\t1\t3\n";

// Writes a 12-vertex scene whose vertices pair up into segments 10 20 30 40 50 60.
struct TinyScene {
  fs::path dir;
  pvdb::LabelTable table;
};

void write(const fs::path& path, const std::string& text) { std::ofstream(path) << text; }

std::string default_aggregation() {
  return R"({"sceneId": "scene9", "segGroups": [
    {"id": 0, "objectId": 0, "label": "wall", "segments": [10]},
    {"id": 1, "objectId": 1, "label": "office chair", "segments": [20, 30]},
    {"id": 2, "objectId": 2, "label": "pillow", "segments": [40]},
    {"id": 3, "objectId": 3, "label": "wall", "segments": [50]},
    {"id": 4, "objectId": 4, "label": "kitchen cabinet", "segments": [30]},
    {"id": 5, "objectId": 5, "label": "not in the table", "segments": []}]})";
}

TinyScene make_scene(const std::string& folder, const std::string& aggregation,
                     const std::string& segs) {
  const fs::path dir = fs::temp_directory_path() / "pvdb_test_io_scannet_gt" / folder;
  fs::remove_all(dir);
  fs::create_directories(dir);
  pvdb::Mesh mesh;
  for (int i = 0; i < 12; ++i) mesh.vertices.emplace_back(static_cast<float>(i), 0.f, 0.f);
  mesh.faces = {{{0, 1, 2}}};
  pvdb::write_ply(dir / "scene9_vh_clean_2.ply", mesh);
  write(dir / "scene9_vh_clean_2.0.010000.segs.json", segs);
  write(dir / "scene9.aggregation.json", aggregation);
  write(dir / "labels.tsv", kTable);
  return {dir, pvdb::read_label_table(dir / "labels.tsv")};
}

const std::string kSegs =
    R"({"sceneId": "scene9", "segIndices": [10,10,20,20,30,30,40,40,50,50,60,60]})";

std::string error_of(const TinyScene& s) {
  try {
    pvdb::read_scannet_gt(s.dir, "scene9", s.table);
  } catch (const pvdb::InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST_CASE("per-vertex GT: benchmark classes, void, stuff merged, later groups overwrite",
          "[io][scannet_gt]") {
  const TinyScene s = make_scene("ok", default_aggregation(), kSegs);
  const pvdb::ScanNetScene gt = pvdb::read_scannet_gt(s.dir, "scene9", s.table);
  CHECK(gt.name == "scene9");
  CHECK(gt.mesh.vertices.size() == 12);
  CHECK(gt.mesh.faces.size() == 1);
  // wall (stuff) on segments 10 and 50 from two objects -> one id: max objectId 5 + 2 = 7;
  // segment 30 goes to the later cabinet group; pillow (nyu40 18) and segment 60 are void.
  CHECK(gt.mesh.labels == std::vector<std::int32_t>{1, 1, 5, 5, 3, 3, 0, 0, 1, 1, 0, 0});
  CHECK(gt.mesh.instances == std::vector<std::int32_t>{7, 7, 2, 2, 5, 5, 0, 0, 7, 7, 0, 0});
}

TEST_CASE("a scene folder inside the GT directory is found", "[io][scannet_gt]") {
  const TinyScene s = make_scene("nested/scene9", default_aggregation(), kSegs);
  CHECK(pvdb::scannet_scene_dir(s.dir.parent_path(), "scene9") == s.dir);
  const pvdb::ScanNetScene gt = pvdb::read_scannet_gt(s.dir.parent_path(), "scene9", s.table);
  CHECK(gt.mesh.labels.size() == 12);
}

TEST_CASE("malformed GT files give clear errors naming the file", "[io][scannet_gt]") {
  const std::string segs_name = "scene9_vh_clean_2.0.010000.segs.json";
  SECTION("segIndices not one per vertex") {
    const TinyScene s = make_scene("len", default_aggregation(), R"({"segIndices": [10, 20]})");
    CHECK_THAT(error_of(s), Catch::Contains(segs_name) &&
                                Catch::Contains("segIndices has 2 entries but the mesh has 12"));
  }
  SECTION("bad JSON") {
    const TinyScene s = make_scene("json", default_aggregation(), R"({"segIndices": [10,)");
    CHECK_THAT(error_of(s), Catch::Contains(segs_name) && Catch::Contains("malformed JSON"));
  }
  SECTION("missing segIndices") {
    const TinyScene s = make_scene("noseg", default_aggregation(), R"({"segs": []})");
    CHECK_THAT(error_of(s), Catch::Contains("segIndices"));
  }
  SECTION("missing file") {
    const TinyScene s = make_scene("missing", default_aggregation(), kSegs);
    fs::remove(s.dir / "scene9.aggregation.json");
    CHECK_THAT(error_of(s),
               Catch::Contains("scene9.aggregation.json: ground-truth file not found"));
  }
  SECTION("segment no vertex has") {
    const TinyScene s = make_scene(
        "seg", R"({"segGroups": [{"objectId": 0, "label": "wall", "segments": [99]}]})", kSegs);
    CHECK_THAT(error_of(s), Catch::Contains("scene9.aggregation.json") &&
                                Catch::Contains("segGroup 0: segment 99 does not occur"));
  }
  SECTION("negative objectId") {
    const TinyScene s = make_scene(
        "neg", R"({"segGroups": [{"objectId": -1, "label": "wall", "segments": [10]}]})", kSegs);
    CHECK_THAT(error_of(s), Catch::Contains("negative objectId -1"));
  }
  SECTION("group without a label") {
    const TinyScene s =
        make_scene("nolabel", R"({"segGroups": [{"objectId": 0, "segments": [10]}]})", kSegs);
    CHECK_THAT(error_of(s), Catch::Contains("segGroup 0: needs"));
  }
  SECTION("no segGroups") {
    const TinyScene s = make_scene("nogroups", R"({"groups": []})", kSegs);
    CHECK_THAT(error_of(s), Catch::Contains("segGroups"));
  }
  SECTION("truncated mesh") {
    const TinyScene s = make_scene("mesh", default_aggregation(), kSegs);
    const fs::path mesh = s.dir / "scene9_vh_clean_2.ply";
    fs::resize_file(mesh, fs::file_size(mesh) - 20);
    CHECK_THAT(error_of(s),
               Catch::Contains("scene9_vh_clean_2.ply") && Catch::Contains("truncated"));
  }
}

TEST_CASE("the real scene0000_00 GT agrees with its labels.ply", "[io][scannet_gt][data]") {
  const fs::path dir = fs::path(PVDB_SHARED_DATA) / "scannet-scene0000_00-gt";
  if (!fs::exists(dir)) {
    WARN("skipped: " << dir << " is absent");
    return;
  }
  const pvdb::LabelTable v1 = pvdb::read_label_table(dir / "scannet-labels.v1.combined.tsv");
  const pvdb::ScanNetScene gt = pvdb::read_scannet_gt(dir, "scene0000_00", v1);
  REQUIRE(gt.mesh.vertices.size() == 81369);
  const pvdb::Mesh labelled = pvdb::read_ply(dir / "scene0000_00_vh_clean_2.labels.ply");
  const pvdb::CategorySet categories = pvdb::CategorySet::scannet20();
  std::size_t agree = 0, annotated = 0;
  std::set<std::int32_t> wall_ids, floor_ids;
  for (std::size_t v = 0; v < gt.mesh.vertices.size(); ++v) {
    const int nyu40 = v1.nyu40_of_id(labelled.labels[v]);
    const int expected = categories.find(nyu40) ? nyu40 : 0;
    agree += expected == gt.mesh.labels[v];
    annotated += gt.mesh.labels[v] != 0;
    REQUIRE((gt.mesh.labels[v] == 0) == (gt.mesh.instances[v] == 0));
    if (gt.mesh.labels[v] == 1) wall_ids.insert(gt.mesh.instances[v]);
    if (gt.mesh.labels[v] == 2) floor_ids.insert(gt.mesh.instances[v]);
  }
  INFO("agree " << agree << ", annotated " << annotated);
  CHECK(agree == gt.mesh.vertices.size());
  CHECK(wall_ids.size() == 1);
  CHECK(floor_ids.size() == 1);
  CHECK(annotated > gt.mesh.vertices.size() / 2);
}
