#include "simulation/random.h"

#include <cmath>

namespace pvdb::sim {

std::uint32_t stream_seed(std::uint64_t seed, std::uint64_t purpose, std::uint64_t index) {
  // SplitMix64 finaliser over the combined key: nearby keys give unrelated seeds.
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull ^
                    (purpose + 0x632BE59BD9B4E019ull) * 0xBF58476D1CE4E5B9ull ^
                    (index + 0x1F83D9ABFB41BD6Bull) * 0x94D049BB133111EBull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<std::uint32_t>(z ^ (z >> 32));
}

double Rng::uniform() {
  const std::uint64_t hi = bits() >> 5;  // 27 bits
  const std::uint64_t lo = bits() >> 6;  // 26 bits
  return static_cast<double>((hi << 26) | lo) * (1.0 / 9007199254740992.0);
}

int Rng::integer(int lo, int hi) {
  const std::uint64_t range = static_cast<std::uint64_t>(static_cast<std::int64_t>(hi) - lo) + 1;
  return static_cast<int>(lo + static_cast<std::int64_t>((bits() * range) >> 32));
}

double Rng::normal() {
  const double u1 = 1.0 - uniform();  // (0, 1]
  const double u2 = uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

}  // namespace pvdb::sim
