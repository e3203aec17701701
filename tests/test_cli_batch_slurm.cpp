// scripts/batch --slurm on a private single-node Slurm cluster that scripts/slurm_local brings up
// under this test's scratch directory (munged with its own key and socket, slurmctld and slurmd
// on free ports, MaxArraySize=2 so three scenes take two array jobs): the pooled table equals
// the GNU parallel run of the same list, --slurm-args reach sbatch, batch returns after
// submitting unless --wait, a second submission while the arrays run is refused, a resumed run
// submits only the unfinished scene, a failing scene fails the pool job naming its log. And
// without sbatch, one line and exit 2. Where the cluster cannot run here (not root, munge or
// slurm-wlm missing, a daemon that does not come up) the cluster test skips with the reason;
// PVDB_REQUIRE_SLURM=1 makes that a failure.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <thread>

#include "fixtures.h"

namespace fs = std::filesystem;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

const fs::path kScripts = fs::path(PVDB_SOURCE_DIR) / "scripts";

// The cluster of scripts/slurm_local in `dir`, stopped when this goes out of scope (and by
// slurm_local's watcher of this process if it dies without unwinding).
class LocalSlurm {
 public:
  explicit LocalSlurm(const fs::path& dir) : dir_(dir) {
    const CommandResult r =
        run_command(q(kScripts / "slurm_local") + " start " + q(dir) + " --watch " +
                        std::to_string(::getpid()) + " --conf MaxArraySize=2",
                    dir.parent_path() / "slurm_start");
    // 3: this machine cannot run the cluster (the reason on stderr); anything else is a bug.
    if (r.exit_code != 0 && r.exit_code != 3) stop();  // a throwing constructor gets no destructor
    INFO(r.out << r.err);
    REQUIRE((r.exit_code == 0 || r.exit_code == 3));
    up_ = r.exit_code == 0;
    reason_ = r.err;
  }
  ~LocalSlurm() { stop(); }
  LocalSlurm(const LocalSlurm&) = delete;
  LocalSlurm& operator=(const LocalSlurm&) = delete;

  bool up() const { return up_; }
  const std::string& reason() const { return reason_; }
  // A shell command prefix pointing Slurm's commands at this cluster.
  std::string env() const { return "SLURM_CONF=" + q(dir_ / "slurm.conf") + " "; }

 private:
  void stop() const {
    run_command(q(kScripts / "slurm_local") + " stop " + q(dir_),
                dir_.parent_path() / "slurm_stop");
  }

  fs::path dir_;
  bool up_ = false;
  std::string reason_;
};

// Three simulated rooms (15 frames, 160x120) in <dir>/room1..3, scenes sim_room_1..3.
void make_rooms(const fs::path& dir) {
  for (int seed = 1; seed <= 3; ++seed) {
    const CommandResult r = run_command(q(PVDB_CLI) + " simulate --seed " + std::to_string(seed) +
                                            " --frames 15 --width 160 --height 120 --out " +
                                            q(dir / ("room" + std::to_string(seed))),
                                        dir / "log");
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
  }
}

std::string batch_command(const std::string& options, const fs::path& list, const fs::path& out) {
  return q(kScripts / "batch") + " --cli " + q(PVDB_CLI) + " " + options + " " + q(list) + " " +
         q(out);
}

// The numbers after `prefix` in `text`, in order.
std::vector<std::string> ids_after(const std::string& text, const std::string& prefix) {
  std::vector<std::string> ids;
  const std::regex re(prefix + "([0-9]+)");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator();
       ++it)
    ids.push_back((*it)[1]);
  return ids;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

}  // namespace

TEST_CASE("batch --slurm: the pooled table of a local Slurm cluster equals GNU parallel's") {
  const fs::path dir = fresh_dir("batch_slurm");
  LocalSlurm slurm(dir / "cluster");
  if (!slurm.up()) {
    const char* require = std::getenv("PVDB_REQUIRE_SLURM");
    if (require && std::string(require) == "1") FAIL("PVDB_REQUIRE_SLURM=1: " << slurm.reason());
    WARN("skipped: " << slurm.reason());
    return;
  }
  const auto run = [&](const std::string& command, const std::string& name) {
    return run_command(slurm.env() + command, dir / name);
  };
  make_rooms(dir);
  const fs::path list = dir / "list.txt", out_p = dir / "parallel", out_s = dir / "slurm";
  write_text(list, "room1\nroom2\nroom3\n");
  const std::vector<std::string> scenes = {"sim_room_1", "sim_room_2", "sim_room_3"};

  const CommandResult parallel = run(batch_command("--jobs 2", list, out_p), "parallel_run");
  INFO(parallel.out << parallel.err);
  REQUIRE(parallel.exit_code == 0);
  const json expected = read_json(out_p / "pooled.json");
  REQUIRE(expected["scenes"].size() == 3);

  // Submitted, not waited for: two arrays (MaxArraySize=2) and the pool job, ids printed.
  const CommandResult first =
      run(batch_command("--slurm --slurm-args '--partition=alt --time=10'", list, out_s), "first");
  INFO(first.out << first.err);
  REQUIRE(first.exit_code == 0);
  CHECK(contains(first.out, "3 scenes, 0 already evaluated (skipped), 3 to submit to Slurm"));
  const std::vector<std::string> arrays = ids_after(first.out, "array job ");
  const std::vector<std::string> pool = ids_after(first.out, "pool job ");
  REQUIRE(arrays.size() == 2);
  REQUIRE(pool.size() == 1);
  CHECK(contains(first.out, "array job " + arrays[0] + ": 2 scenes"));
  CHECK(contains(first.out, "array job " + arrays[1] + ": 1 scene,"));
  CHECK(contains(first.out, "not waiting"));
  // The pool job is still queued (it waits for the arrays), so batch did not wait for it.
  const CommandResult queued = run("squeue -h -j " + pool[0] + " -o %i", "queued");
  CHECK(queued.out == pool[0] + "\n");

  // While those arrays run, another submission on the same OUTDIR is refused.
  const CommandResult again = run(batch_command("--slurm", list, out_s), "again");
  CHECK(again.exit_code == 2);
  CHECK(contains(again.err,
                 "of an earlier --slurm run on " + out_s.string() + " is still queued or running"));

  // Wait for the pool job to leave the queue (squeue prints nothing, or fails once it is purged).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(150);
  for (;;) {
    const CommandResult polled = run("squeue -h -j " + pool[0] + " -o %i", "poll");
    if (polled.exit_code != 0 || polled.out.empty()) break;
    REQUIRE(std::chrono::steady_clock::now() < deadline);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  REQUIRE(fs::exists(out_s / "pooled.json"));
  CHECK(read_json(out_s / "pooled.json") == expected);
  CHECK(contains(read_text(out_s / "slurm" / ("pool-" + pool[0] + ".out")),
                 "pooled over 3 of 3 scenes"));
  CHECK(read_text(out_s / "pooled.md").find("pooled over 3 of 3 scenes") != std::string::npos);
  // The same per-scene files as the GNU parallel path; each scene ran in one task of partition alt.
  std::set<std::string> ran;
  for (const auto& [array, tasks] : {std::pair{arrays[0], 2}, std::pair{arrays[1], 1}})
    for (int t = 0; t < tasks; ++t) {
      const std::string task_out =
          read_text(out_s / "slurm" / ("scenes-" + array + "_" + std::to_string(t) + ".out"));
      INFO(task_out);
      CHECK(contains(task_out, "(partition alt)"));
      for (const std::string& s : scenes)
        if (contains(task_out, s + ": done")) ran.insert(s);
    }
  CHECK(ran == std::set<std::string>(scenes.begin(), scenes.end()));
  for (const std::string& s : scenes) {
    const fs::path sd = out_s / "scenes" / s;
    CHECK(read_json(sd / "pq.json") == read_json(out_p / "scenes" / s / "pq.json"));
    CHECK(contains(read_text(sd / "log.txt"), "frames integrated"));
    CHECK(fs::exists(sd / "recon" / "map.vdb"));
  }

  // Resume with --wait: only the scene without pq.json is submitted; the table is printed.
  const auto stamp1 = fs::last_write_time(out_s / "scenes" / scenes[0] / "pq.json");
  const std::string log1 = read_text(out_s / "scenes" / scenes[0] / "log.txt");
  fs::remove(out_s / "scenes" / scenes[1] / "pq.json");
  const CommandResult second = run(batch_command("--slurm --wait", list, out_s), "second");
  INFO(second.out << second.err);
  REQUIRE(second.exit_code == 0);
  CHECK(contains(second.out, "3 scenes, 2 already evaluated (skipped), 1 to submit to Slurm"));
  CHECK(ids_after(second.out, "array job ").size() == 1);
  CHECK(contains(second.out, ": 1 scene,"));
  CHECK(contains(second.out, "ended (exit 0)"));
  CHECK(contains(second.out, "pooled over 3 of 3 scenes"));
  CHECK(read_json(out_s / "pooled.json") == expected);
  CHECK(fs::last_write_time(out_s / "scenes" / scenes[0] / "pq.json") == stamp1);
  CHECK(read_text(out_s / "scenes" / scenes[0] / "log.txt") == log1);

  // Nothing left to do: nothing submitted, pooled on the spot.
  const CommandResult third = run(batch_command("--slurm", list, out_s), "third");
  INFO(third.out << third.err);
  REQUIRE(third.exit_code == 0);
  CHECK(contains(third.out, "3 scenes, 3 already evaluated (skipped), 0 to submit to Slurm"));
  CHECK(contains(third.out, "nothing to submit, pooled here"));
  CHECK_FALSE(contains(third.out, "array job"));
  CHECK(read_json(out_s / "pooled.json") == expected);

  // A scene that fails: its task fails, the pool job pools the rest and fails naming the log.
  fs::create_directories(dir / "no_frames");
  const fs::path broken_list = dir / "broken.txt";
  write_text(broken_list, "room1\nno_frames room1 broken\n");
  const CommandResult broken =
      run(batch_command("--slurm --wait", broken_list, out_s), "broken_run");
  INFO(broken.out << broken.err);
  CHECK(broken.exit_code == 1);
  CHECK(contains(broken.out, "2 scenes, 1 already evaluated (skipped), 1 to submit to Slurm"));
  CHECK(contains(broken.out, "pooled over 1 of 2 scenes"));
  CHECK(contains(broken.err,
                 "broken: FAILED, see " + (out_s / "scenes" / "broken" / "log.txt").string()));
  CHECK_FALSE(fs::exists(out_s / "scenes" / "broken" / "pq.json"));
}

TEST_CASE("batch --slurm: sbatch missing, or Slurm options without --slurm, are one-line errors") {
  const fs::path dir = fresh_dir("batch_slurm_usage");
  write_text(dir / "list.txt", "nowhere\n");
  SECTION("no sbatch on PATH") {
    // PATH: links to every program of this PATH except sbatch.
    const fs::path bin = dir / "bin";
    fs::create_directories(bin);
    std::string path = std::getenv("PATH") ? std::getenv("PATH") : "/usr/bin:/bin";
    std::stringstream dirs(path);
    for (std::string d; std::getline(dirs, d, ':');) {
      std::error_code ec;
      for (const auto& e : fs::directory_iterator(d, ec)) {
        const std::string name = e.path().filename().string();
        if (name != "sbatch" && !fs::exists(fs::symlink_status(bin / name)))
          fs::create_symlink(e.path(), bin / name, ec);
      }
    }
    REQUIRE(fs::exists(bin / "bash"));
    REQUIRE_FALSE(fs::exists(bin / "sbatch"));
    const CommandResult r = run_command(
        "PATH=" + q(bin) + " " + batch_command("--slurm", dir / "list.txt", dir / "out"), dir);
    CHECK(r.exit_code == 2);
    CHECK(r.err ==
          "batch: sbatch not found: --slurm needs Slurm's client commands on PATH (scripts/setup "
          "installs slurm-wlm)\n");
    CHECK_FALSE(fs::exists(dir / "out"));
  }
  SECTION("--wait without --slurm") {
    const CommandResult r =
        run_command(batch_command("--wait", dir / "list.txt", dir / "out"), dir);
    CHECK(r.exit_code == 2);
    CHECK(r.err == "batch: --wait needs --slurm\n");
  }
  SECTION("--sshlogin with --slurm") {
    const CommandResult r =
        run_command(batch_command("--slurm --sshlogin :", dir / "list.txt", dir / "out"), dir);
    CHECK(r.exit_code == 2);
    CHECK(r.err == "batch: --sshlogin is for GNU parallel, not --slurm\n");
  }
}
