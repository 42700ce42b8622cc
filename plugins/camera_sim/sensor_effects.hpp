// What the sensor does to the rendered radiance: exposure gain that changes over time, lens
// vignetting, white noise and 8-bit quantisation. Frame n's output depends only on its
// radiance, its time, n and the seed.
#pragma once

#include <cstdint>
#include <vector>

#include "renderer.hpp"

namespace omniflow::camera_sim {

struct SensorSettings {
  double noise_stddev = 2.0;    ///< Grey levels.
  double gain_amplitude = 0.0;  ///< A in 1 + A sin(2 pi t / period + phase).
  double gain_period_s = 10.0;
  double vignette = 0.2;  ///< V in 1 - V (1 - cos^4 alpha).
  std::uint64_t seed = 0;
};

class SensorEffects final {
 public:
  SensorEffects(const CameraModel& camera, const SensorSettings& settings);

  /// I_out = clamp(round(g(t) v(u, v) I + sigma n), 0, 255), n ~ N(0, 1) white. Allocates nothing.
  void apply(const float* radiance, std::int64_t time_ns, std::uint64_t frame,
             std::uint8_t* out) const;

 private:
  static constexpr std::size_t kNormalTableSize = 1 << 16;
  SensorSettings settings_;
  double gain_phase_ = 0.0;
  std::vector<float> vignette_;
  std::vector<float> normal_table_;  ///< Each frame reads it from its own offset and stride.
};

/// splitmix64: a counter-based hash, so per-frame randomness depends on the frame and seed only.
std::uint64_t mix_bits(std::uint64_t x);

}  // namespace omniflow::camera_sim
