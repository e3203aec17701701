// Fault soak: several `reconstruct --resume OUT --checkpoint-every N` processes run at once, each
// killed (SIGKILL) at seeded random instants and restarted with the very same command line until
// it finishes; every final map, instance table and mesh must equal its uninterrupted run. The
// generated room always runs; the shared 7-Scenes and ScanNet-sim clips join when present. One
// run swaps checkpoints by the rename fallback (PVDB_NO_RENAME_EXCHANGE), as on NFS.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <random>
#include <thread>

#include "fixtures.h"
#include "map_compare.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;

namespace {

struct Soak {
  std::string name;
  fs::path sequence;
  std::vector<std::string> options;
  bool rename_fallback = false;
  // Filled by the soak thread (Catch2 assertions stay on the main thread).
  double uninterrupted_s = 0;
  int kills = 0, restarts = 0;
  std::string failure;

  Soak(std::string n, fs::path seq, std::vector<std::string> opts, bool fallback = false)
      : name(std::move(n)),
        sequence(std::move(seq)),
        options(std::move(opts)),
        rename_fallback(fallback) {}
};

constexpr int kMaxKills = 6;

// Runs the CLI with `args` (stdout and stderr to `log`), killing it after `kill_after_s`
// seconds if it is still running (< 0: never). Returns the exit code, or -SIGKILL when killed.
int run_cli(const std::vector<std::string>& args, bool rename_fallback, double kill_after_s,
            const fs::path& log) {
  std::vector<std::string> env_text;
  for (char** e = environ; *e; ++e) env_text.emplace_back(*e);
  if (rename_fallback) env_text.emplace_back("PVDB_NO_RENAME_EXCHANGE=1");
  std::vector<char*> argv{const_cast<char*>(PVDB_CLI)}, envp;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  for (std::string& e : env_text) envp.push_back(e.data());
  envp.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execve(PVDB_CLI, argv.data(), envp.data());
    ::_exit(127);
  }
  int status = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (::waitpid(pid, &status, WNOHANG) != pid) {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (kill_after_s >= 0 && elapsed >= kill_after_s) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return WIFSIGNALED(status) ? -WTERMSIG(status) : WEXITSTATUS(status);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

std::vector<std::string> command(const Soak& s, const std::string& flag, const fs::path& out) {
  std::vector<std::string> args{"reconstruct", "--sequence", s.sequence.string(), flag,
                                out.string()};
  args.insert(args.end(), s.options.begin(), s.options.end());
  return args;
}

// The soak of one sequence: reference run, then kill / restart until the run finishes by itself.
void soak(Soak& s, unsigned seed, const fs::path& ref, const fs::path& out) {
  const auto t0 = std::chrono::steady_clock::now();
  if (run_cli(command(s, "--out", ref), false, -1, ref / "log") != 0) {
    s.failure = "uninterrupted run failed: " + read_text(ref / "log");
    return;
  }
  s.uninterrupted_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::mt19937 rng(seed);
  // Each restart continues from its checkpoint, so kills within half a clean run's time fall
  // anywhere in the work left: frames, checkpoint writes, the final outputs, startup.
  std::uniform_real_distribution<double> instant(0.0, 0.5 * s.uninterrupted_s);
  const auto same_command = command(s, "--resume", out);
  for (int attempt = 0;; ++attempt) {
    const bool kill = attempt < kMaxKills;
    const int code =
        run_cli(same_command, s.rename_fallback, kill ? instant(rng) : -1.0, out / "log");
    if (code == -SIGKILL) {
      ++s.kills;
      ++s.restarts;
      continue;
    }
    if (code != 0) {
      s.failure = "restart " + std::to_string(attempt) + " exited " + std::to_string(code) + ": " +
                  read_text(out / "log");
      return;
    }
    break;
  }
  // Finished: the same command once more changes nothing and says so.
  const fs::path again = out.parent_path() / (out.filename().string() + "_again.log");
  if (run_cli(same_command, s.rename_fallback, -1, again) != 0 ||
      read_text(again).rfind("already complete: ", 0) != 0)
    s.failure = "rerun of the finished command: " + read_text(again);
}

}  // namespace

TEST_CASE("fault soak: killed at random instants and restarted, every map equals its clean run") {
  const fs::path root = fresh_dir("fault_soak");
  std::vector<Soak> soaks;
  const fs::path room = root / "room_sequence";
  write_room_sequence(room, 24, 160, 120, true);
  soaks.emplace_back(
      "room", room,
      std::vector<std::string>{"--segmentation", "panoptic", "--checkpoint-every", "2"}, true);
  const fs::path shared = PVDB_SHARED_DATA;
  if (fs::exists(shared / "7scenes-1000"))
    soaks.push_back({"7scenes",
                     shared / "7scenes-1000",
                     {"--max-frames", "60", "--voxel-size", "0.04", "--scale", "0.5",
                      "--checkpoint-every", "4"}});
  else
    WARN("7-Scenes part skipped: " << (shared / "7scenes-1000").string() << " is absent");
  if (fs::exists(shared / "scannet-sim-scene0000_00"))
    soaks.push_back({"scannet-sim",
                     shared / "scannet-sim-scene0000_00",
                     {"--max-frames", "30", "--frame-step", "3", "--voxel-size", "0.05", "--scale",
                      "0.25", "--segmentation", "panoptic", "--checkpoint-every", "3"}});
  else
    WARN("ScanNet-sim part skipped: " << (shared / "scannet-sim-scene0000_00").string()
                                      << " is absent");

  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < soaks.size(); ++i) {
    fs::create_directories(root / (soaks[i].name + "_ref"));
    fs::create_directories(root / (soaks[i].name + "_killed"));
    threads.emplace_back([&, i] {
      soak(soaks[i], 1234 + static_cast<unsigned>(i), root / (soaks[i].name + "_ref"),
           root / (soaks[i].name + "_killed"));
    });
  }
  for (auto& t : threads) t.join();

  int kills = 0;
  for (const Soak& s : soaks) {
    INFO(s.name << ": " << s.kills << " kills, uninterrupted run " << s.uninterrupted_s << " s");
    REQUIRE(s.failure.empty());
    const fs::path ref = root / (s.name + "_ref"), out = root / (s.name + "_killed");
    require_same_grids(load_map(ref / "map.vdb").grids, load_map(out / "map.vdb").grids);
    CHECK(read_text(ref / "mesh.ply") == read_text(out / "mesh.ply"));
    if (fs::exists(ref / "instances.json"))
      CHECK(read_text(ref / "instances.json") == read_text(out / "instances.json"));
    CHECK_FALSE(fs::exists(out / "checkpoint"));
    kills += s.kills;
  }
  // Every soak was killed at least once, or the test would prove nothing.
  for (const Soak& s : soaks) CHECK(s.kills > 0);
  WARN("fault soak: " << soaks.size() << " runs at once survived " << kills << " kills");
}
