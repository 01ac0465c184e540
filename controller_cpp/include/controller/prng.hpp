// Seeded pseudo-random numbers whose sequence is fixed by the C++ standard:
// std::mt19937_64 is specified bit for bit, the std distributions are not, so
// the uniform and normal variates are derived here by hand.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

namespace ctrl {

class Prng {
 public:
  explicit Prng(std::uint64_t seed) : engine_(seed) {}

  // Uniform on [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }

  // Standard normal by the Box–Muller transform (one value per call).
  double normal() {
    const double u1 = 1.0 - uniform();  // (0, 1]
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }

  std::uint64_t next() { return engine_(); }

 private:
  std::mt19937_64 engine_;
};

}  // namespace ctrl
