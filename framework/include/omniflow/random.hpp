// Seeded randomness that replays bit for bit on any standard library.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace omniflow {

/// Standard normal samples: Box-Muller on std::mt19937_64, whose output sequence the C++
/// standard fixes. std::normal_distribution's algorithm is left to the library, which would
/// break bit-for-bit replay across standard libraries. Seed it from ConfigureContext::seed().
class StandardNormal final {
 public:
  explicit StandardNormal(std::uint64_t seed) : engine_(seed) {}

  double operator()() {
    constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
    const double u1 = (static_cast<double>(engine_() >> 11) + 1.0) * kScale;
    const double u2 = static_cast<double>(engine_() >> 11) * kScale;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }

 private:
  std::mt19937_64 engine_;
};

}  // namespace omniflow
