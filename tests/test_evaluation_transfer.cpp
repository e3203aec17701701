// Prediction transfer (nearest neighbour within a distance) and the file-to-score pipeline.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <random>

#include "evaluation/panoptic_quality.h"
#include "evaluation/transfer.h"
#include "io/categories.h"
#include "io/error.h"
#include "io/label_table.h"
#include "io/ply.h"
#include "io/scannet_gt.h"

namespace fs = std::filesystem;
using namespace pvdb::evaluation;

TEST_CASE("transfer takes the nearest point's labels, as brute force does",
          "[evaluation][transfer]") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  LabelledPoints source;
  for (int i = 0; i < 500; ++i) {
    source.positions.emplace_back(u(rng), u(rng), u(rng));
    source.instances.push_back(i + 1);
    source.labels.push_back(1 + i % 7);
  }
  std::vector<Eigen::Vector3f> targets;
  for (int i = 0; i < 300; ++i) targets.emplace_back(u(rng) * 1.4f - 0.2f, u(rng), u(rng));
  const float max_distance = 0.08f;
  const Transfer t = transfer_labels(source, targets, max_distance);
  std::size_t beyond = 0;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    std::size_t best = 0;
    for (std::size_t j = 1; j < source.positions.size(); ++j) {
      if ((source.positions[j] - targets[i]).squaredNorm() <
          (source.positions[best] - targets[i]).squaredNorm())
        best = j;
    }
    if ((source.positions[best] - targets[i]).norm() > max_distance) {
      ++beyond;
      CHECK(t.labels.instances[i] == 0);
      CHECK(t.labels.labels[i] == 0);
    } else {
      CHECK(t.labels.instances[i] == source.instances[best]);
      CHECK(t.labels.labels[i] == source.labels[best]);
    }
  }
  CHECK(t.beyond_max_distance == beyond);
  CHECK(beyond > 0);               // the x range reaches past the source,
  CHECK(beyond < targets.size());  // so both cases occur

  const Transfer none = transfer_labels(LabelledPoints{}, targets, 1.f);
  CHECK(none.beyond_max_distance == targets.size());
  CHECK(none.labels.labels == std::vector<std::int32_t>(targets.size(), 0));
}

TEST_CASE("coloured GT mesh: geometry kept, labels set, unlabelled dark",
          "[evaluation][transfer]") {
  pvdb::Mesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.faces = {{{0, 1, 2}}};
  const PanopticLabels labels{{4, 4, 0}, {5, 5, 0}};
  const pvdb::Mesh c = colored_by_labels(mesh, labels);
  CHECK(c.vertices == mesh.vertices);
  CHECK(c.faces == mesh.faces);
  CHECK(c.instances == labels.instances);
  CHECK(c.labels == labels.labels);
  CHECK(c.colors[0] == c.colors[1]);
  CHECK(c.colors[2] == std::array<std::uint8_t, 3>{32, 32, 32});
  CHECK(c.colors[0] != c.colors[2]);
}

TEST_CASE("a prediction PLY without instance and label is refused", "[evaluation][transfer]") {
  pvdb::Mesh mesh;
  mesh.vertices = {{0, 0, 0}};
  const fs::path path = fs::temp_directory_path() / "pvdb_test_transfer_plain.ply";
  {
    std::ofstream out(path);
    out << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
           "property float z\nend_header\n0 0 0\n";
  }
  CHECK_THROWS_WITH(read_labelled_ply(path),
                    Catch::Contains(path.string()) && Catch::Contains("instance and label"));
}

TEST_CASE("files to score: a tiny ScanNet scene and a shifted, partial prediction",
          "[evaluation][pipeline]") {
  // GT: 600 vertices on a line, 1 cm apart: segment 0 = wall (300), segment 1 = chair (200),
  // segment 2 = table (100).
  const fs::path dir = fs::temp_directory_path() / "pvdb_test_evaluation_pipeline";
  fs::remove_all(dir);
  fs::create_directories(dir);
  pvdb::Mesh gt_mesh;
  std::string seg_indices;
  for (int i = 0; i < 600; ++i) {
    gt_mesh.vertices.emplace_back(0.01f * i, 0.f, 0.f);
    seg_indices += (i ? "," : "") + std::to_string(i < 300 ? 0 : i < 500 ? 1 : 2);
  }
  pvdb::write_ply(dir / "sceneT_vh_clean_2.ply", gt_mesh);
  std::ofstream(dir / "sceneT_vh_clean_2.0.010000.segs.json")
      << "{\"segIndices\": [" << seg_indices << "]}";
  std::ofstream(dir / "sceneT.aggregation.json")
      << R"({"segGroups": [{"objectId": 0, "label": "wall", "segments": [0]},
                           {"objectId": 1, "label": "chair", "segments": [1]},
                           {"objectId": 2, "label": "table", "segments": [2]}]})";
  std::ofstream(dir / "labels.tsv")
      << "id\tcategory\tnyu40id\n1\twall\t1\n2\tchair\t5\n3\ttable\t7\n";
  const pvdb::LabelTable table = pvdb::read_label_table(dir / "labels.tsv");
  const pvdb::ScanNetScene gt = pvdb::read_scannet_gt(dir, "sceneT", table);
  const pvdb::CategorySet categories = pvdb::CategorySet::scannet20();

  SECTION("GT written as a mesh and read back as prediction scores 100") {
    pvdb::write_ply(dir / "gt_as_prediction.ply", gt.mesh);
    const LabelledPoints prediction = read_labelled_ply(dir / "gt_as_prediction.ply");
    const Transfer t = transfer_labels(prediction, gt.mesh.vertices, 0.10f);
    CHECK(t.beyond_max_distance == 0);
    const PanopticSummary s = summarize(count_matches({gt.mesh.instances, gt.mesh.labels}, t.labels,
                                                      categories, Protocol::kDefault),
                                        categories, Protocol::kDefault);
    CHECK(*s.all.pq == Approx(100));
    CHECK(s.all.classes == 3);
  }
  SECTION("prediction 4 mm off, wall as one instance, chair only on its first 150 vertices") {
    // predicted points at x + 0.004 for GT vertices 0..449 (wall id 9, chair id 3)
    pvdb::Mesh p;
    for (int i = 0; i < 450; ++i) {
      p.vertices.emplace_back(0.01f * i + 0.004f, 0.f, 0.f);
      p.instances.push_back(i < 300 ? 9 : 3);
      p.labels.push_back(i < 300 ? 1 : 5);
    }
    pvdb::write_ply(dir / "prediction.ply", p);
    const Transfer t =
        transfer_labels(read_labelled_ply(dir / "prediction.ply"), gt.mesh.vertices, 0.10f);
    // vertices 450..459 are within 0.10 m of point 449 (at 4.494 m): vertex 459 is 0.096 away
    CHECK(t.beyond_max_distance == 140);
    const PanopticCounts c = count_matches({gt.mesh.instances, gt.mesh.labels}, t.labels,
                                           categories, Protocol::kDefault);
    CHECK(c.at(1).tp == 1);
    CHECK(c.at(1).iou_sum == Approx(1.0));
    // the predicted chair covers GT chair vertices 300..459 (160 of 200) and nothing else
    CHECK(c.at(5).tp == 1);
    CHECK(c.at(5).iou_sum == Approx(0.8));
    CHECK(c.at(7).fn == 1);
    const PanopticSummary s = summarize(c, categories, Protocol::kDefault);
    CHECK(*s.all.pq == Approx((100 + 80 + 0) / 3.0));
  }
}

TEST_CASE("real scene0000_00: GT against itself", "[evaluation][pipeline][data]") {
  const fs::path dir = fs::path(PVDB_SHARED_DATA) / "scannet-scene0000_00-gt";
  if (!fs::exists(dir)) {
    WARN("skipped: " << dir << " is absent");
    return;
  }
  const pvdb::LabelTable v1 = pvdb::read_label_table(dir / "scannet-labels.v1.combined.tsv");
  const pvdb::ScanNetScene gt = pvdb::read_scannet_gt(dir, "scene0000_00", v1);
  const LabelledPoints self{gt.mesh.vertices, gt.mesh.instances, gt.mesh.labels};
  const Transfer t = transfer_labels(self, gt.mesh.vertices, 0.10f);
  CHECK(t.beyond_max_distance == 0);
  const pvdb::CategorySet categories = pvdb::CategorySet::scannet20();
  const PanopticLabels truth{gt.mesh.instances, gt.mesh.labels};
  const PanopticSummary d =
      summarize(count_matches(truth, t.labels, categories, Protocol::kDefault), categories,
                Protocol::kDefault);
  CHECK(*d.all.pq == Approx(100));
  CHECK(*d.all.sq == Approx(100));
  CHECK(*d.all.rq == Approx(100));
  CHECK(*d.things.pq == Approx(100));
  CHECK(*d.stuff.pq == Approx(100));
  const PanopticSummary tut = summarize(count_matches(truth, t.labels, categories, Protocol::kTut),
                                        categories, Protocol::kTut);
  for (const ClassResult& r : tut.classes) {
    INFO(r.category.name);
    CHECK(r.counts.fp + r.counts.fn == 0);
    if (r.counts.tp > 0) CHECK(*r.quality.pq == Approx(100));
  }
  CHECK(*tut.stuff.pq == Approx(100));
}
