// `reconstruct` limits and the remaining bad-input cases through the command line: --max-voxels
// stops a growing map before any output is written; a full disk (a tiny tmpfs, where mounting
// is permitted) reports the write error and keeps the previous outputs; a panoptic label image
// at twice the depth resolution gives the same instances and mesh as one on the depth grid.
#include <sys/mount.h>

#include <catch2/catch.hpp>
#include <cerrno>
#include <cstring>
#include <nlohmann/json.hpp>

#include "fixtures.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

// A tmpfs of `bytes` mounted on `dir` while this object lives (mounted() false when the
// process may not mount).
class TinyDisk {
 public:
  TinyDisk(const fs::path& dir, std::size_t bytes) : dir_(dir) {
    fs::create_directories(dir);
    const std::string options = "size=" + std::to_string(bytes);
    mounted_ = ::mount("tmpfs", dir.c_str(), "tmpfs", 0, options.c_str()) == 0;
    if (!mounted_) error_ = std::strerror(errno);
  }
  ~TinyDisk() {
    if (mounted_) ::umount(dir_.c_str());
  }
  bool mounted() const { return mounted_; }
  const std::string& error() const { return error_; }

 private:
  fs::path dir_;
  bool mounted_ = false;
  std::string error_;
};

// Fills `dir`'s file system up to `keep` free bytes with one file.
void fill_disk(const fs::path& dir, std::size_t keep) {
  const std::size_t free = fs::space(dir).available;
  REQUIRE(free > keep);
  write_text(dir / "filler", std::string(free - keep, 'x'));
}

}  // namespace

TEST_CASE("limits: --max-voxels stops the run with one line and writes no map") {
  const fs::path seq = fresh_dir("limits_seq");
  write_room_sequence(seq, 4, 160, 120, false);
  const fs::path out = fresh_dir("limits_out");
  const CommandResult full =
      cli("reconstruct --sequence " + q(seq) + " --out " + q(out), out / "log");
  REQUIRE(full.exit_code == 0);
  const std::size_t allocated =
      read_json(out / "report.json")["map"]["leaves"].get<std::size_t>() * 512;
  REQUIRE(allocated > 0);

  SECTION("a limit of exactly the allocated voxels passes") {
    const fs::path o = fresh_dir("limits_exact");
    const CommandResult r = cli("reconstruct --sequence " + q(seq) + " --out " + q(o) +
                                    " --max-voxels " + std::to_string(allocated),
                                o / "log");
    CHECK(r.exit_code == 0);
    CHECK(fs::exists(o / "map.vdb"));
  }
  SECTION("one voxel less stops at the frame that reached it") {
    const fs::path o = fresh_dir("limits_one_less");
    const std::string limit = std::to_string(allocated - 1);
    const CommandResult r =
        cli("reconstruct --sequence " + q(seq) + " --out " + q(o) + " --max-voxels " + limit,
            o / "log");
    CHECK(r.exit_code == 1);
    CHECK_THAT(r.err, Catch::StartsWith("error: " + (seq / "pose").string() + "/"));
    CHECK_THAT(r.err, Catch::EndsWith(": the map grew to " + std::to_string(allocated) +
                                      " allocated voxels, over --max-voxels " + limit +
                                      " (runaway pose?); run stopped, no map written\n"));
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK_FALSE(fs::exists(o / "map.vdb"));
    CHECK_FALSE(fs::exists(o / "mesh.ply"));
    CHECK_FALSE(fs::exists(o / "report.json"));
  }
  SECTION("a tiny limit stops after the first frame") {
    const fs::path o = fresh_dir("limits_tiny");
    const CommandResult r =
        cli("reconstruct --sequence " + q(seq) + " --out " + q(o) + " --max-voxels 512", o / "log");
    CHECK(r.exit_code == 1);
    CHECK_THAT(r.err, Catch::StartsWith("error: " + pose_file(seq, Layout::kScanNet, 0).string() +
                                        ": the map grew to "));
    CHECK_FALSE(fs::exists(o / "map.vdb"));
  }
}

TEST_CASE("bad input: a full disk reports the write error and keeps the previous outputs") {
  const fs::path seq = fresh_dir("disk_seq");
  write_room_sequence(seq, 3, 160, 120, false);
  const fs::path out = scratch_root() / "disk_full";
  const TinyDisk disk(out, 4 << 20);
  if (!disk.mounted()) {
    WARN("cannot mount a tmpfs here (" << disk.error() << "); disk-full case skipped");
    return;
  }
  const CommandResult first =
      cli("reconstruct --sequence " + q(seq) + " --out " + q(out), out / "log");
  INFO(first.err);
  REQUIRE(first.exit_code == 0);
  const std::map<std::string, std::string> before{{"map.vdb", read_text(out / "map.vdb")},
                                                  {"mesh.ply", read_text(out / "mesh.ply")},
                                                  {"report.json", read_text(out / "report.json")}};
  fill_disk(out, 16 << 10);  // room for the mesh's first bytes, not for the whole output set

  const CommandResult second = cli(
      "reconstruct --sequence " + q(seq) + " --out " + q(out) + " --voxel-size 0.04", out / "log");
  CHECK(second.exit_code == 1);
  CHECK_THAT(second.err, Catch::StartsWith("error: " + (out / ".outputs.tmp").string() + "/"));
  CHECK_THAT(second.err, Catch::Contains("disk full"));
  CHECK(std::count(second.err.begin(), second.err.end(), '\n') == 1);
  for (const auto& [name, bytes] : before) {
    INFO(name);
    CHECK(read_text(out / name) == bytes);
  }
  CHECK_FALSE(fs::exists(out / ".outputs.tmp"));
}

TEST_CASE(
    "bad input: a checkpoint that does not fit on the disk keeps the previous one, which resumes") {
  const fs::path seq = fresh_dir("disk_ck_seq");
  write_room_sequence(seq, 3, 160, 120, false);
  const fs::path ref1 = fresh_dir("disk_ck_ref1"), ref2 = fresh_dir("disk_ck_ref2"),
                 logs = fresh_dir("disk_ck_log");
  auto reconstruct = [&](const fs::path& out, const std::string& extra) {
    return cli("reconstruct --sequence " + q(seq) + " --out " + q(out) + " " + extra, logs);
  };
  REQUIRE(reconstruct(ref1, "--max-frames 1").exit_code == 0);
  REQUIRE(reconstruct(ref2, "--max-frames 2").exit_code == 0);
  // A checkpoint holds the map of its frames: room for the one after frame 1, not for the one
  // after frame 2 beside it.
  const std::size_t map1 = fs::file_size(ref1 / "map.vdb"), map2 = fs::file_size(ref2 / "map.vdb");
  REQUIRE(map2 > 64 << 10);
  const fs::path out = scratch_root() / "disk_ck";
  const TinyDisk disk(out, map1 + map2 / 2);
  if (!disk.mounted()) {
    WARN("cannot mount a tmpfs here (" << disk.error() << "); disk-full checkpoint case skipped");
    return;
  }
  const CommandResult r = reconstruct(out, "--max-frames 2 --checkpoint-every 1");
  CHECK(r.exit_code == 1);
  // (The map itself is cut short without an error: OpenVDB's io::File ignores stream failures;
  // the checkpoint's next file reports the full disk.)
  CHECK_THAT(r.err, Catch::StartsWith("error: " + (out / ".checkpoint.tmp").string() + "/"));
  CHECK_THAT(r.err, Catch::EndsWith(": write failed (disk full?)\n"));
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK_FALSE(fs::exists(out / ".checkpoint.tmp"));
  CHECK_FALSE(fs::exists(out / "map.vdb"));
  REQUIRE(read_json(out / "checkpoint" / "checkpoint.json")["next_position"] == 1);

  const fs::path moved = fresh_dir("disk_ck_moved");
  fs::copy(out / "checkpoint", moved / "checkpoint");
  const CommandResult resumed = reconstruct(moved, "--max-frames 2 --resume");
  INFO(resumed.err);
  REQUIRE(resumed.exit_code == 0);
  CHECK(read_text(moved / "mesh.ply") == read_text(ref2 / "mesh.ply"));
  CHECK(read_json(moved / "report.json")["frames"] == read_json(ref2 / "report.json")["frames"]);
}

TEST_CASE(
    "bad input: a panoptic label image at twice the depth resolution gives the same instances") {
  const fs::path seq = fresh_dir("label_2x_seq");
  write_room_sequence(seq, 4, 160, 120, true);
  const fs::path same = fresh_dir("label_1x_out"), twice = fresh_dir("label_2x_out");
  const CommandResult a =
      cli("reconstruct --sequence " + q(seq) + " --out " + q(same) + " --segmentation panoptic",
          same / "log");
  REQUIRE(a.exit_code == 0);
  for (int n = 0; n < 4; ++n) {
    const fs::path png = seq / "panoptic" / (std::to_string(n) + ".png");
    cv::Mat big;
    cv::resize(cv::imread(png.string(), cv::IMREAD_UNCHANGED), big, cv::Size(320, 240), 0, 0,
               cv::INTER_NEAREST);
    REQUIRE(cv::imwrite(png.string(), big));
  }
  const CommandResult b =
      cli("reconstruct --sequence " + q(seq) + " --out " + q(twice) + " --segmentation panoptic",
          twice / "log");
  INFO(b.err);
  REQUIRE(b.exit_code == 0);
  CHECK(b.err.empty());
  CHECK(read_text(same / "instances.json") == read_text(twice / "instances.json"));
  CHECK(read_text(same / "mesh.ply") == read_text(twice / "mesh.ply"));
}
