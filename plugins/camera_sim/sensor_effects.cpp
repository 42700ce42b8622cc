#include "sensor_effects.hpp"

#include <algorithm>
#include <cmath>
#include <random>

namespace omniflow::camera_sim {

std::uint64_t mix_bits(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

SensorEffects::SensorEffects(const CameraModel& camera, const SensorSettings& settings)
    : settings_(settings) {
  gain_phase_ = static_cast<double>(mix_bits(settings.seed) >> 11) * 0x1.0p-53 * 2.0 * M_PI;
  vignette_.resize(static_cast<std::size_t>(camera.width_px) * camera.height_px);
  for (int v = 0; v < camera.height_px; ++v) {
    for (int u = 0; u < camera.width_px; ++u) {
      const double x = (u - camera.cx_px) / camera.fx_px, y = (v - camera.cy_px) / camera.fy_px;
      const double cos2 = 1.0 / (1.0 + x * x + y * y);  // cos^2 of the angle from the axis
      vignette_[static_cast<std::size_t>(v) * camera.width_px + u] =
          static_cast<float>(1.0 - settings.vignette * (1.0 - cos2 * cos2));
    }
  }
  std::mt19937_64 random(settings.seed);
  std::normal_distribution<float> normal(0.0F, 1.0F);
  normal_table_.resize(kNormalTableSize);
  for (float& n : normal_table_)
    n = normal(random);
}

void SensorEffects::apply(const float* radiance, std::int64_t time_ns, std::uint64_t frame,
                          std::uint8_t* out) const {
  const double t = static_cast<double>(time_ns) * 1e-9;
  const auto gain = static_cast<float>(
      1.0 +
      settings_.gain_amplitude * std::sin(2.0 * M_PI * t / settings_.gain_period_s + gain_phase_));
  const std::uint64_t key = mix_bits(settings_.seed ^ mix_bits(frame));
  std::size_t index = key & (kNormalTableSize - 1);
  const std::size_t stride = ((key >> 20) & (kNormalTableSize - 1)) | 1U;
  const auto sigma = static_cast<float>(settings_.noise_stddev);
  const std::size_t pixels = vignette_.size();
  for (std::size_t i = 0; i < pixels; ++i) {
    float value = gain * vignette_[i] * radiance[i];
    if (sigma > 0.0F) {
      value += sigma * normal_table_[index];
      index = (index + stride) & (kNormalTableSize - 1);
    }
    out[i] = static_cast<std::uint8_t>(std::clamp(value + 0.5F, 0.0F, 255.0F));
  }
}

}  // namespace omniflow::camera_sim
