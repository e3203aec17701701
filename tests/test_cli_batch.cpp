// scripts/batch end to end on two tiny simulated rooms: every scene reconstructed and
// evaluated, the resume path (finished scenes skipped, an unfinished one redone), the pooled PQ
// against a hand-computed table, bad scene lists rejected with the list line named; and the
// per-frame CSV of `reconstruct --frame-log` that scripts/bench_scaling reads.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "fixtures.h"

namespace fs = std::filesystem;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

CommandResult batch(const fs::path& list, const fs::path& out, const fs::path& scratch) {
  return run_command(q(fs::path(PVDB_SOURCE_DIR) / "scripts" / "batch") + " --cli " + q(PVDB_CLI) +
                         " --jobs 2 " + q(list) + " " + q(out),
                     scratch);
}

// Two simulated rooms (15 frames, 160x120), generated once: <root>/room1..2, scenes sim_room_S.
const fs::path& rooms() {
  static const fs::path root = [] {
    const fs::path d = fresh_dir("batch_rooms");
    for (int seed = 1; seed <= 2; ++seed) {
      const CommandResult r = run_command(q(PVDB_CLI) + " simulate --seed " + std::to_string(seed) +
                                              " --frames 15 --width 160 --height 120 --out " +
                                              q(d / ("room" + std::to_string(seed))),
                                          d / "log");
      INFO(r.err);
      REQUIRE(r.exit_code == 0);
    }
    return d;
  }();
  return root;
}

const json& pooled_class(const json& pooled, const std::string& name) {
  for (const json& c : pooled["classes"])
    if (c["name"] == name) return c;
  FAIL("class " << name << " missing from pooled.json");
  throw;
}

}  // namespace

TEST_CASE("batch: reconstructs and evaluates every scene, then resumes without redoing them") {
  const fs::path dir = fresh_dir("batch_run"), out = dir / "out", list = rooms() / "list.txt";
  // Relative paths (to the list's folder), a comment, an explicit GT dir + scene name.
  write_text(list, "room1   # trailing comment\n# a comment line\n\nroom2 room2 sim_room_2\n");
  const std::vector<std::string> scenes = {"sim_room_1", "sim_room_2"};

  const CommandResult first = batch(list, out, dir / "first");
  INFO(first.out << first.err);
  REQUIRE(first.exit_code == 0);
  CHECK(first.out.find("2 scenes, 0 already evaluated") != std::string::npos);
  json sum_counts = json::object();
  for (const std::string& s : scenes) {
    const fs::path sd = out / "scenes" / s;
    REQUIRE(fs::exists(sd / "pq.json"));
    CHECK(fs::exists(sd / "recon" / "map.vdb"));
    CHECK(read_text(sd / "log.txt").find("frames integrated") != std::string::npos);
    const json pq = read_json(sd / "pq.json");
    CHECK(pq["scenes"] == json::array({s}));
    for (const json& c : pq["classes"]) {
      json& t = sum_counts[c["name"].get<std::string>()];
      for (const char* k : {"TP", "FP", "FN"})
        t[k] = (t.contains(k) ? t[k].get<int>() : 0) + c[k].get<int>();
    }
  }
  // Pooled counts are the per-scene sums; the simulated rooms all have walls and floors.
  const json pooled = read_json(out / "pooled.json");
  CHECK(pooled["scenes"].size() == 2);
  for (const json& c : pooled["classes"])
    for (const char* k : {"TP", "FP", "FN"})
      CHECK(c[k] == sum_counts[c["name"].get<std::string>()][k]);
  CHECK(pooled_class(pooled, "wall")["TP"].get<int>() >= 2);
  CHECK(read_text(out / "pooled.md").find("pooled over 2 of 2 scenes") != std::string::npos);

  // Resume: scene 2 lost its marker (as if killed before evaluate finished); scene 1 is kept.
  const auto stamp1 = fs::last_write_time(out / "scenes" / scenes[0] / "pq.json");
  const std::string log1 = read_text(out / "scenes" / scenes[0] / "log.txt");
  fs::remove(out / "scenes" / scenes[1] / "pq.json");
  const CommandResult second = batch(list, out, dir / "second");
  INFO(second.out << second.err);
  REQUIRE(second.exit_code == 0);
  CHECK(second.out.find("2 scenes, 1 already evaluated") != std::string::npos);
  CHECK(second.out.find("sim_room_1: already evaluated, skipped") != std::string::npos);
  CHECK(second.out.find("sim_room_2: done") != std::string::npos);
  CHECK(fs::last_write_time(out / "scenes" / scenes[0] / "pq.json") == stamp1);
  CHECK(read_text(out / "scenes" / scenes[0] / "log.txt") == log1);
  REQUIRE(fs::exists(out / "scenes" / scenes[1] / "pq.json"));

  const CommandResult third = batch(list, out, dir / "third");
  REQUIRE(third.exit_code == 0);
  CHECK(third.out.find("2 scenes, 2 already evaluated") != std::string::npos);
  CHECK(third.out.find(": done") == std::string::npos);
}

TEST_CASE("batch: pools per-class counts and IoU sums over scenes (hand-computed table)") {
  // Two finished scenes with hand-written pq.json files; batch skips them and only pools.
  //   wall : A TP1 FP0 FN1 SQ80, B TP1 FP1 FN0 SQ60 -> TP2 FP1 FN1, IoU 1.4:
  //          PQ = 1.4 / 3 = 46.67, SQ = 70, RQ = 2 / 3 = 66.67
  //   chair: A TP0 FP2 FN0,      B TP3 FP0 FN1 SQ90 -> TP3 FP2 FN1, IoU 2.7:
  //          PQ = 2.7 / 4.5 = 60, SQ = 90, RQ = 3 / 4.5 = 66.67
  //   bed  : no counts anywhere -> not scored.   all = (46.67 + 60) / 2 = 53.33
  const fs::path dir = fresh_dir("batch_pool"), out = dir / "out", list = dir / "list.txt";
  write_text(list, (rooms() / "room1").string() + " " + (rooms() / "room1").string() + " A\n" +
                       (rooms() / "room2").string() + " " + (rooms() / "room2").string() + " B\n");
  const auto cls = [](const char* name, bool thing, int tp, int fp, int fn, json sq) {
    return json{{"name", name},   {"id", std::string(name).size()},
                {"thing", thing}, {"TP", tp},
                {"FP", fp},       {"FN", fn},
                {"SQ", sq},       {"PQ", nullptr},
                {"RQ", nullptr}};
  };
  const json a = {{"protocol", "default"},
                  {"scenes", {"A"}},
                  {"all", {{"PQ", 1}, {"SQ", 1}, {"RQ", 1}}},
                  {"classes",
                   {cls("wall", false, 1, 0, 1, 80.0), cls("chair", true, 0, 2, 0, nullptr),
                    cls("bed", true, 0, 0, 0, nullptr)}}};
  json b = a;
  b["scenes"] = {"B"};
  b["classes"] = {cls("wall", false, 1, 1, 0, 60.0), cls("chair", true, 3, 0, 1, 90.0),
                  cls("bed", true, 0, 0, 0, nullptr)};
  for (const auto& [name, report] : {std::pair{"A", a}, std::pair{"B", b}}) {
    write_text(out / "scenes" / name / "pq.json", report.dump());
    write_text(out / "scenes" / name / "recon" / "report.json", R"({"frames_per_second": 12.5})");
  }
  const CommandResult r = batch(list, out, dir / "run");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("2 scenes, 2 already evaluated") != std::string::npos);
  const json pooled = read_json(out / "pooled.json");
  const json& wall = pooled_class(pooled, "wall");
  CHECK(wall["TP"] == 2);
  CHECK(wall["FP"] == 1);
  CHECK(wall["FN"] == 1);
  CHECK(wall["PQ"].get<double>() == Approx(100 * 1.4 / 3));
  CHECK(wall["SQ"].get<double>() == Approx(70));
  CHECK(wall["RQ"].get<double>() == Approx(200.0 / 3));
  const json& chair = pooled_class(pooled, "chair");
  CHECK(chair["PQ"].get<double>() == Approx(60));
  CHECK(chair["SQ"].get<double>() == Approx(90));
  CHECK(chair["RQ"].get<double>() == Approx(300 / 4.5));
  CHECK(pooled_class(pooled, "bed")["PQ"].is_null());
  CHECK(pooled["all"]["classes"] == 2);
  CHECK(pooled["all"]["PQ"].get<double>() == Approx((100 * 1.4 / 3 + 60) / 2));
  CHECK(pooled["things"]["PQ"].get<double>() == Approx(60));
  CHECK(pooled["stuff"]["PQ"].get<double>() == Approx(100 * 1.4 / 3));
  CHECK(r.out.find("| A | 1.0 | 1.0 | 1.0 | 12.5 |") != std::string::npos);
}

TEST_CASE("batch: a bad scene list is rejected naming the list line") {
  const fs::path dir = fresh_dir("batch_bad"), list = dir / "list.txt";
  const fs::path room = rooms() / "room1";
  SECTION("missing sequence") {
    write_text(list, room.string() + "\n" + (dir / "nowhere").string() + "\n");
    const CommandResult r = batch(list, dir / "out", dir / "run");
    CHECK(r.exit_code == 2);
    CHECK(r.err.find(list.string() + ":2: sequence") != std::string::npos);
  }
  SECTION("one scene twice") {
    write_text(list, room.string() + "\n" + room.string() + "\n");
    const CommandResult r = batch(list, dir / "out", dir / "run");
    CHECK(r.exit_code == 2);
    CHECK(r.err.find(":2: scene sim_room_1 listed twice") != std::string::npos);
  }
  SECTION("a scene that fails: exit 1, its log named, nothing pooled") {
    fs::create_directories(dir / "no_frames");
    write_text(list, (dir / "no_frames").string() + " " + room.string() + " broken\n");
    const CommandResult r = batch(list, dir / "out", dir / "run");
    CHECK(r.exit_code == 1);
    CHECK(r.err.find("broken: FAILED, see " +
                     (dir / "out" / "scenes" / "broken" / "log.txt").string()) !=
          std::string::npos);
    CHECK_FALSE(fs::exists(dir / "out" / "scenes" / "broken" / "pq.json"));
    CHECK_FALSE(read_text(dir / "out" / "scenes" / "broken" / "log.txt").empty());
  }
  SECTION("GT folder without a scene mesh and no scene name") {
    fs::create_directories(dir / "empty_gt");
    write_text(list, room.string() + " " + (dir / "empty_gt").string() + "\n");
    const CommandResult r = batch(list, dir / "out", dir / "run");
    CHECK(r.exit_code == 2);
    CHECK(r.err.find(":1: give SCENE") != std::string::npos);
  }
}

TEST_CASE("reconstruct --frame-log: one CSV row per frame that adds up to report.json") {
  // The per-frame log scripts/bench_scaling reads: stage times, band leaves, map size, RSS.
  const fs::path dir = fresh_dir("frame_log"), out = dir / "recon", log = dir / "frames.csv";
  const CommandResult r = run_command(
      q(PVDB_CLI) + " reconstruct --sequence " + q(rooms() / "room1") + " --out " + q(out) +
          " --segmentation panoptic --voxel-size 0.05" + " --frame-log " + q(log),
      dir / "run");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  std::istringstream csv(read_text(log));
  std::string line;
  std::getline(csv, line);
  CHECK(line ==
        "frame,read_ms,preprocess_ms,band_ms,integrate_ms,associate_ms,vote_ms,band_leaves,valid_"
        "pixels,"
        "observed_voxels,leaves,rss_bytes");
  std::vector<std::vector<double>> rows;
  while (std::getline(csv, line)) {
    std::vector<double> v;
    std::istringstream fields(line);
    for (std::string f; std::getline(fields, f, ',');) v.push_back(std::stod(f));
    REQUIRE(v.size() == 12);
    rows.push_back(v);
  }
  REQUIRE(rows.size() == 15);
  const json report = read_json(out / "report.json");
  double integrate = 0, vote = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    CHECK(rows[i][0] == static_cast<double>(i));       // frame numbers 0..14
    CHECK(rows[i][7] > 0);                             // band leaves
    CHECK(rows[i][8] > 0);                             // valid pixels
    CHECK(rows[i][11] > 1e6);                          // RSS of a process holding a map: > 1 MB
    integrate += rows[i][4];
    vote += rows[i][6];
  }
  CHECK(rows.back()[9] == report["map"]["observed_voxels"].get<double>());
  CHECK(rows.back()[10] == report["map"]["leaves"].get<double>());
  CHECK(integrate / 15 ==
        Approx(report["timings_ms_per_frame"]["integrate"].get<double>()).margin(1e-3));
  CHECK(vote / 15 == Approx(report["timings_ms_per_frame"]["vote"].get<double>()).margin(1e-3));
}
