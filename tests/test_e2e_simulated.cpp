// End to end through the command line on a simulated room (issue 5): simulate -> reconstruct with
// the exact 2D labels at 5 cm -> evaluate scores PQ >= 80; the simulated ground truth evaluated
// against itself scores 100; `render` draws the panoptic mesh.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "fixtures.h"
#include "io/ply.h"

namespace {
namespace fs = std::filesystem;
using pvdb::testing::fresh_dir;
using pvdb::testing::q;
using pvdb::testing::read_text;

// Runs `panopticvdb ARGS` with stdout and stderr in `log`; returns the exit status.
int run_cli(const std::string& args, const fs::path& log) {
  const std::string command =
      std::string("'") + PVDB_CLI + "' " + args + " >'" + log.string() + "' 2>&1";
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void require_cli(const std::string& args, const fs::path& log) {
  INFO("panopticvdb " << args << "\n" << read_text(log));
  REQUIRE(run_cli(args, log) == 0);
}

nlohmann::json read_json(const fs::path& path) { return nlohmann::json::parse(read_text(path)); }

}  // namespace

TEST_CASE("simulated room: exact labels at 5 cm reconstruct to PQ >= 80, render draws it") {
  const fs::path dir = fresh_dir("e2e_simulated");
  const fs::path seq = dir / "sequence", rec = dir / "recon", log = dir / "log.txt";
  const std::string scene = "e2e_room";
  const fs::path labels = seq / "labels.combined.tsv";

  require_cli("simulate --out " + q(seq) + " --seed 1 --size room --frames 40 --width 320 " +
                  "--height 240 --name " + scene,
              log);
  require_cli("reconstruct --sequence " + q(seq) + " --out " + q(rec) +
                  " --segmentation scannet-gt --label-map " + q(labels) + " --voxel-size 0.05",
              log);
  const std::string evaluate =
      "evaluate --gt " + q(seq) + " --scene " + scene + " --label-map " + q(labels);

  {  // the reconstruction scores PQ >= 80
    require_cli(evaluate + " --prediction " + q(rec / "mesh.ply") + " --json " + q(dir / "pq.json"),
                log);
    const nlohmann::json pq = read_json(dir / "pq.json");
    INFO(pq.dump(1));
    CHECK(pq["things"]["classes"].get<int>() >= 5);
    CHECK(pq["stuff"]["classes"].get<int>() == 2);  // wall, floor
    CHECK(pq["all"]["PQ"].get<double>() >= 80.0);
  }

  {  // render draws the panoptic mesh; a mesh without colours is refused
    require_cli("mesh " + q(rec / "map.vdb") + " " + q(dir / "instances.ply") + " --color instance",
                log);
    require_cli("render " + q(dir / "instances.ply") + " " + q(dir / "view.png") +
                    " --width 320 --height 240",
                log);
    const cv::Mat image = cv::imread((dir / "view.png").string(), cv::IMREAD_COLOR);
    REQUIRE(image.cols == 320);
    REQUIRE(image.rows == 240);
    cv::Mat background;
    cv::inRange(image, cv::Scalar(255, 255, 255), cv::Scalar(255, 255, 255), background);
    const double covered = 1.0 - cv::countNonZero(background) / double(image.total());
    CHECK(covered > 0.2);  // the room fills a good part of the view
    CHECK(covered < 0.9);  // and fits in it

    std::ofstream(dir / "bare.ply") << "ply\nformat ascii 1.0\nelement vertex 3\n"
                                       "property float x\nproperty float y\nproperty float z\n"
                                       "element face 1\nproperty list uchar int vertex_indices\n"
                                       "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    CHECK(run_cli("render " + q(dir / "bare.ply") + " " + q(dir / "bare.png"), log) != 0);
    CHECK_THAT(read_text(log), Catch::Contains("bare.ply: no red green blue vertex colours"));
    CHECK_FALSE(fs::exists(dir / "bare.png"));
  }
  fs::remove_all(dir);
}

// Every GT vertex takes the label of the nearest exported GT vertex, i.e. its own: PQ 100 in
// every class, provided no two GT vertices of different segments share a position.
TEST_CASE("simulated room: the ground truth evaluated against itself scores 100") {
  const fs::path dir = fresh_dir("e2e_simulated_self");
  const fs::path seq = dir / "sequence", log = dir / "log.txt";
  const std::string scene = "e2e_room";
  require_cli("simulate --out " + q(seq) + " --seed 1 --size room --frames 40 --width 320 " +
                  "--height 240 --name " + scene,
              log);
  const std::string evaluate = "evaluate --gt " + q(seq) + " --scene " + scene + " --label-map " +
                               q(seq / "labels.combined.tsv");
  require_cli(evaluate + " --export-gt " + q(dir / "gt.ply"), log);
  {  // the precondition: no position carries vertices of two different segments
    const pvdb::Mesh gt = pvdb::read_ply(dir / "gt.ply");
    REQUIRE(gt.instances.size() == gt.vertices.size());
    std::map<std::array<float, 3>, std::pair<int, int>> segment_at;
    std::size_t shared = 0;
    for (std::size_t i = 0; i < gt.vertices.size(); ++i) {
      const std::array<float, 3> p{gt.vertices[i].x(), gt.vertices[i].y(), gt.vertices[i].z()};
      const std::pair<int, int> segment{gt.instances[i], gt.labels[i]};
      const auto [it, fresh] = segment_at.emplace(p, segment);
      if (!fresh && it->second != segment) ++shared;
    }
    INFO(shared << " GT vertices share their position with a vertex of another segment");
    CHECK(shared == 0);
  }
  require_cli(evaluate + " --prediction " + q(dir / "gt.ply") + " --json " + q(dir / "self.json"),
              log);
  const nlohmann::json pq = read_json(dir / "self.json");
  INFO(pq.dump(1));
  CHECK(pq["things"]["classes"].get<int>() >= 5);
  for (const char* part : {"all", "things", "stuff"}) {
    CHECK(pq[part]["PQ"].get<double>() == Approx(100.0).margin(1e-9));
    CHECK(pq[part]["RQ"].get<double>() == Approx(100.0).margin(1e-9));
  }
  CHECK(pq["max_distance"] == 0.1);

  // The paper's evaluator has no distance limit: a copy moved 10 m away labels every GT vertex
  // under --protocol tut, none by default.
  pvdb::Mesh far = pvdb::read_ply(dir / "gt.ply");
  for (auto& v : far.vertices) v.x() += 10.0f;
  pvdb::write_ply(dir / "far.ply", far);
  const fs::path tut_log = dir / "tut.txt", default_log = dir / "default.txt";
  require_cli(evaluate + " --prediction " + q(dir / "far.ply") + " --protocol tut --json " +
                  q(dir / "tut.json"),
              tut_log);
  require_cli(evaluate + " --prediction " + q(dir / "far.ply") + " --json " + q(dir / "far.json"),
              default_log);
  CHECK(read_json(dir / "tut.json")["max_distance"].is_null());
  CHECK(read_text(tut_log).find(": " + std::to_string(far.vertices.size()) + " GT vertices, " +
                                std::to_string(far.vertices.size()) +
                                " predicted points, 0 GT vertices beyond the distance limit "
                                "(none") != std::string::npos);
  CHECK(read_text(default_log)
            .find(std::to_string(far.vertices.size()) +
                  " GT vertices beyond the distance limit (0.10 m)") != std::string::npos);
  CHECK(read_json(dir / "far.json")["all"]["PQ"].get<double>() == 0.0);
  fs::remove_all(dir);
}
