// What two threads can gain on this machine, measured beside scripts/bench_scaling's thread rounds
// (bench tooling, compiled by it outside the tree; prints one JSON object):
// - compute_scaling: arithmetic that stays in registers (8 independent FMA chains a thread), the
//   throughput of 2 threads over 1. Near 2 on two real cores, near 1 on two hyperthreads of one.
// - cross_core_cost: a read-modify-write pass over a buffer (one float a cache line, --mb MB)
//   when the other thread made the pass before (the lines sit in the other core's caches) over the
//   same pass made by the thread that made the one before. Near 1 where the cores share a last-level
//   cache that holds the buffer; 1.5-2.5 where they do not (virtual CPUs on different CCDs), which
//   is what a frame's leaves cost when the two threads split them differently from the last frame.
// Each figure is the best of --rounds rounds; threads are left where the scheduler puts them, as
// the mapper's are.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <thread>
#include <vector>

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// 8 independent multiply-add chains, `steps` steps each; returns a value the compiler must keep.
float fma_chains(long steps) {
  float a[8];
  for (int k = 0; k < 8; ++k) a[k] = 1.0f + k * 1e-3f;
  for (long i = 0; i < steps; ++i)
    for (float& x : a) x = x * 0.9999f + 1e-4f;
  float s = 0;
  for (float x : a) s += x;
  return s;
}

// Seconds for `threads` threads to run fma_chains(steps) each.
double compute_seconds(int threads, long steps) {
  std::vector<std::thread> pool;
  std::vector<float> sink(threads);
  const auto t0 = std::chrono::steady_clock::now();
  for (int t = 0; t < threads; ++t) pool.emplace_back([&, t] { sink[t] = fma_chains(steps); });
  for (std::thread& t : pool) t.join();
  const double s = seconds_since(t0);
  if (sink[0] == 12345.0f) std::puts("");
  return s;
}

// One read-modify-write of a float per 64-byte line.
void pass(std::vector<float>& buffer) {
  for (std::size_t i = 0; i < buffer.size(); i += 16) buffer[i] = buffer[i] * 0.999f + 1.0f;
}

// Seconds per pass when one thread makes every pass.
double same_core_pass(std::vector<float>& buffer, int passes) {
  for (int w = 0; w < 3; ++w) pass(buffer);
  const auto t0 = std::chrono::steady_clock::now();
  for (int p = 0; p < passes; ++p) pass(buffer);
  return seconds_since(t0) / passes;
}

// Seconds per pass when two threads take turns (each pass timed by the thread making it).
double other_core_pass(std::vector<float>& buffer, int passes) {
  std::atomic<int> turn{0};
  double spent[2] = {0, 0};
  auto player = [&](int me) {
    for (int p = 0; p < passes; ++p) {
      while (turn.load(std::memory_order_acquire) % 2 != me) {
      }
      const auto t0 = std::chrono::steady_clock::now();
      pass(buffer);
      spent[me] += seconds_since(t0);
      turn.fetch_add(1, std::memory_order_release);
    }
  };
  std::thread a(player, 0), b(player, 1);
  a.join();
  b.join();
  return (spent[0] + spent[1]) / (2.0 * passes);
}

}  // namespace

int main(int argc, char** argv) {
  double mb = 4;
  int rounds = 3;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--mb")) mb = std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--rounds")) rounds = std::atoi(argv[i + 1]);
  }
  if (!(mb > 0) || rounds < 1) {
    std::fprintf(stderr, "cross_core_probe: --mb must be positive and --rounds at least 1\n");
    return 2;
  }
  const long steps = 100'000'000;
  double one = std::numeric_limits<double>::infinity(), two = one, same = one, other = one;
  std::vector<float> buffer(static_cast<std::size_t>(mb * (1 << 20) / sizeof(float)), 1.0f);
  for (int r = 0; r < rounds; ++r) {
    one = std::min(one, compute_seconds(1, steps));
    two = std::min(two, compute_seconds(2, steps));
    same = std::min(same, same_core_pass(buffer, 100));
    other = std::min(other, other_core_pass(buffer, 100));
  }
  std::printf(
      "{\"compute_scaling\": %.3f, \"buffer_mb\": %g, \"same_core_pass_us\": %.1f, "
      "\"other_core_pass_us\": %.1f, \"cross_core_cost\": %.3f, \"rounds\": %d}\n",
      2 * one / two, mb, same * 1e6, other * 1e6, other / same, rounds);
  return 0;
}
