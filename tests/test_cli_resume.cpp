// `reconstruct --checkpoint-every N` and `--resume`: a run killed after a checkpoint resumes to
// exactly the map of an uninterrupted run (every active voxel of every grid, the instance table,
// the mesh bytes, the report's counters); resuming with other options or without a checkpoint
// is refused with a one-line message.
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "fixtures.h"
#include "grids/map_file.h"
#include "map_compare.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

// Starts the CLI with `args` in the background, stdout and stderr to `log`.
pid_t spawn_cli(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::vector<char*> argv{const_cast<char*>(PVDB_CLI)};
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(PVDB_CLI, argv.data());
    ::_exit(127);
  }
  return pid;
}

// next_position of OUT/checkpoint/checkpoint.json, -1 while there is none.
long checkpoint_position(const fs::path& out) {
  const fs::path file = out / "checkpoint" / "checkpoint.json";
  if (!fs::exists(file)) return -1;
  return read_json(file).at("next_position").get<long>();
}

// Every active voxel of `a` is active in `b` with the same value, and both have as many.
void require_same_map(const fs::path& a_path, const fs::path& b_path) {
  const MapFile a = load_map(a_path), b = load_map(b_path);
  REQUIRE(a.grids.tsdf->activeVoxelCount() > 1000);
  REQUIRE(a.grids.color);
  require_same_grids(a.grids, b.grids);
  CHECK(a.instances_json == b.instances_json);
  CHECK(a.options_json == b.options_json);
}

// The 12-frame room with COCO panoptic files, and its uninterrupted reconstruction.
const fs::path& room() {
  static const fs::path dir = [] {
    const fs::path d = fresh_dir("resume_room");
    write_room_sequence(d, 12, 160, 120, true);
    return d;
  }();
  return dir;
}
const std::string kOptions = "--segmentation panoptic";
const fs::path& uninterrupted() {
  static const fs::path out = [] {
    const fs::path o = fresh_dir("resume_full");
    const CommandResult r =
        cli("reconstruct --sequence " + q(room()) + " --out " + q(o) + " " + kOptions, o / "log");
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    return o;
  }();
  return out;
}

}  // namespace

TEST_CASE("resume: a run killed after its checkpoint at frame 6 ends with the uninterrupted map") {
  const fs::path full = uninterrupted();
  const fs::path out = fresh_dir("resume_killed");

  // Frame 8's depth becomes a FIFO: the run checkpoints at 3 and 6, integrates 6 and 7, then
  // blocks opening frame 8 until it is killed.
  const fs::path depth8 = depth_file(room(), Layout::kScanNet, 8), held = room() / "held_8.png";
  fs::rename(depth8, held);
  REQUIRE(::mkfifo(depth8.c_str(), 0644) == 0);
  const pid_t pid = spawn_cli({"reconstruct", "--sequence", room().string(), "--out", out.string(),
                               "--checkpoint-every", "3", "--segmentation", "panoptic"},
                              out / "killed.log");
  REQUIRE(pid > 0);
  int status = 0;
  bool exited = false;
  const auto t0 = std::chrono::steady_clock::now();
  while (checkpoint_position(out) < 6 && !exited &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120)) {
    exited = ::waitpid(pid, &status, WNOHANG) == pid;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (!exited) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
  }
  fs::remove(depth8);
  fs::rename(held, depth8);
  INFO(read_text(out / "killed.log"));
  REQUIRE_FALSE(exited);
  REQUIRE(WIFSIGNALED(status));
  REQUIRE(checkpoint_position(out) == 6);
  CHECK_FALSE(fs::exists(out / "map.vdb"));
  const json checkpoint = read_json(out / "checkpoint" / "checkpoint.json");
  CHECK(checkpoint["next_frame"] == 6);
  CHECK(checkpoint["counters"]["integrated"] == 6);
  CHECK(checkpoint["per_frame"].size() == 6);
  // A kill while writing a checkpoint leaves this partial directory behind.
  write_text(out / ".checkpoint.tmp" / "map.vdb", "partial");

  SECTION("resuming with another --voxel-size or without the segmentation is refused") {
    const fs::path ckpt = out / "checkpoint" / "checkpoint.json";
    CommandResult r = cli("reconstruct --sequence " + q(room()) + " --resume " + q(out) + " " +
                              kOptions + " --voxel-size 0.04",
                          out / "log");
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + ckpt.string() +
                       ": options differ from the interrupted run's: --voxel-size (0.05 in the "
                       "checkpoint, 0.04 now)\n");
    r = cli("reconstruct --sequence " + q(room()) + " --out " + q(out) + " --resume", out / "log");
    CHECK(r.exit_code == 1);
    CHECK(r.err ==
          "error: " + ckpt.string() +
              ": options differ from the interrupted run's: --segmentation (\"panoptic\" in "
              "the checkpoint, \"none\" now)\n");
    CHECK_FALSE(fs::exists(out / "map.vdb"));
    CHECK(checkpoint_position(out) == 6);
  }

  // The two states a kill can leave inside the rename fallback's swap (replace_directory):
  // either way the resumed run continues from frame 6 to the uninterrupted map, nothing aside.
  auto resume_renaming_ends_uninterrupted = [&] {
    const CommandResult r = run_command(std::string("PVDB_NO_RENAME_EXCHANGE=1 '") + PVDB_CLI +
                                            "' reconstruct --sequence " + q(room()) + " --resume " +
                                            q(out) + " " + kOptions + " --checkpoint-every 3",
                                        out / "log");
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    require_same_map(full / "map.vdb", out / "map.vdb");
    CHECK(read_json(out / "report.json")["resumed_at_position"] == 6);
    CHECK_FALSE(fs::exists(out / ".checkpoint.old"));
  };
  SECTION("killed between the two renames: --resume takes the checkpoint back from aside") {
    fs::rename(out / "checkpoint", out / ".checkpoint.old");
    resume_renaming_ends_uninterrupted();
  }
  SECTION("killed after the second rename: the new checkpoint stands, the old copy goes") {
    write_text(out / ".checkpoint.old" / "checkpoint.json", "the old one, half removed");
    resume_renaming_ends_uninterrupted();
  }

  SECTION(
      "--resume OUT (with other --threads) continues to the same map, table, mesh and counters") {
    const CommandResult r = cli("reconstruct --sequence " + q(room()) + " --resume " + q(out) +
                                    " " + kOptions + " --threads 1 --checkpoint-every 3",
                                out / "log");
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    CHECK_THAT(r.out, Catch::StartsWith("12 frames integrated (0 skipped)"));
    require_same_map(full / "map.vdb", out / "map.vdb");
    CHECK(read_text(full / "instances.json") == read_text(out / "instances.json"));
    CHECK(read_text(full / "mesh.ply") == read_text(out / "mesh.ply"));
    const json a = read_json(full / "report.json"), b = read_json(out / "report.json");
    CHECK(a["frames"] == b["frames"]);
    CHECK(a["per_frame"] == b["per_frame"]);
    CHECK(a["segmentation_warnings"] == b["segmentation_warnings"]);
    CHECK(a["map"]["observed_voxels"] == b["map"]["observed_voxels"]);
    CHECK(a["map"]["instances"] == b["map"]["instances"]);
    CHECK(b["resumed_at_position"] == 6);
    CHECK(b["checkpoints"]["written"] == 2);  // at 9 and 12
    CHECK_FALSE(fs::exists(out / "checkpoint"));
    CHECK_FALSE(fs::exists(out / ".checkpoint.tmp"));
  }
}

TEST_CASE("resume: an uninterrupted run with --checkpoint-every gives the same outputs") {
  const fs::path out = fresh_dir("resume_checkpointed");
  const CommandResult r = cli("reconstruct --sequence " + q(room()) + " --out " + q(out) + " " +
                                  kOptions + " --checkpoint-every 5",
                              out / "log");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  require_same_map(uninterrupted() / "map.vdb", out / "map.vdb");
  CHECK(read_text(uninterrupted() / "instances.json") == read_text(out / "instances.json"));
  const json report = read_json(out / "report.json");
  CHECK(report["checkpoints"]["written"] == 2);  // after 5 and 10 frames
  CHECK(report["checkpoints"]["ms_per_checkpoint"].get<double>() > 0);
  CHECK_FALSE(report.contains("resumed_at_position"));
  CHECK_FALSE(fs::exists(out / "checkpoint"));
}

// Bytes and modification time of every file directly in `dir`.
std::map<std::string, std::pair<std::string, fs::file_time_type>> snapshot(const fs::path& dir) {
  std::map<std::string, std::pair<std::string, fs::file_time_type>> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file())
      files[e.path().filename()] = {read_text(e.path()), fs::last_write_time(e.path())};
  return files;
}

TEST_CASE("resume: one command line for the first run and every restart") {
  const fs::path out = fresh_dir("resume_idempotent");
  const std::string command = "reconstruct --sequence " + q(room()) + " --resume " + q(out) + " " +
                              kOptions + " --checkpoint-every 5";
  // Nothing there yet: starts afresh and says so.
  const CommandResult first = cli(command, out / "log");
  INFO(first.err);
  REQUIRE(first.exit_code == 0);
  CHECK(first.err == "note: " + (out / "checkpoint").string() +
                         ": no checkpoint and no finished outputs, starting afresh\n");
  require_same_map(uninterrupted() / "map.vdb", out / "map.vdb");
  CHECK(read_text(uninterrupted() / "instances.json") == read_text(out / "instances.json"));
  CHECK_FALSE(read_json(out / "report.json").contains("resumed_at_position"));

  // Finished: the same command reports it and rewrites nothing.
  const auto before = snapshot(out);
  const CommandResult again = cli(command + " --threads 1", out / "log");
  CHECK(again.exit_code == 0);
  CHECK(again.err.empty());
  CHECK(again.out == "already complete: " + out.string() +
                         " holds this run's finished outputs; nothing rewritten\n");
  CHECK(snapshot(out) == before);

  // Another run's outputs are not taken for this one's.
  const CommandResult other = cli(command + " --voxel-size 0.04", out / "log");
  CHECK(other.exit_code == 1);
  CHECK(other.err == "error: " + (out / "report.json").string() +
                         ": options differ from the finished run's: --voxel-size (0.05 in the "
                         "finished run, 0.04 now)\n");
  CHECK(snapshot(out) == before);

  const CommandResult n = cli("reconstruct --sequence " + q(room()), out / "log");
  CHECK(n.exit_code == 1);
  CHECK(n.err == "error: --out: required (or --resume DIR)\n");
}

TEST_CASE("resume: where RENAME_EXCHANGE is refused, checkpoints swap by two renames") {
  const fs::path out = fresh_dir("resume_rename_aside");
  const CommandResult f = run_command(std::string("PVDB_NO_RENAME_EXCHANGE=1 '") + PVDB_CLI +
                                          "' reconstruct --sequence " + q(room()) + " --out " +
                                          q(out) + " " + kOptions + " --checkpoint-every 2",
                                      out / "log");
  INFO(f.err);
  REQUIRE(f.exit_code == 0);
  require_same_map(uninterrupted() / "map.vdb", out / "map.vdb");
  CHECK(read_json(out / "report.json")["checkpoints"]["swap"] == "rename-aside");
  CHECK(read_json(out / "report.json")["checkpoints"]["written"] == 6);
  CHECK_FALSE(fs::exists(out / ".checkpoint.old"));
  CHECK_FALSE(fs::exists(out / "checkpoint"));
}
