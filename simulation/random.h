#pragma once
// Deterministic random numbers for the simulator. std::mt19937's output sequence is fixed by the
// C++ standard, but std::uniform_real_distribution and friends are not (libstdc++ and libc++
// differ), so every mapping from raw 32-bit draws to numbers is written here.
#include <cstdint>
#include <random>

namespace pvdb::sim {

// One independent stream per (seed, purpose, index), e.g. one per frame, so frames can be
// generated in any order or in parallel and still give the same numbers.
std::uint32_t stream_seed(std::uint64_t seed, std::uint64_t purpose, std::uint64_t index = 0);

class Rng {
 public:
  explicit Rng(std::uint32_t seed) : engine_(seed) {}

  std::uint32_t bits() { return static_cast<std::uint32_t>(engine_()); }
  // Uniform in [0, 1) with 53 random bits.
  double uniform();
  // Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // Uniform integer in [lo, hi] (inclusive); lo <= hi.
  int integer(int lo, int hi);
  // True with probability p.
  bool chance(double p) { return uniform() < p; }
  // Standard normal by the Box-Muller transform (two draws per call, nothing cached).
  double normal();

 private:
  std::mt19937 engine_;
};

}  // namespace pvdb::sim
