// An image pyramid with intensity and gradient per pixel, for coarse-to-fine direct alignment.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace omniflow::direct_vo {

/// Pinhole intrinsics in pixels, pixel centres at integer coordinates.
struct Intrinsics final {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;

  /// The same camera at pyramid level `level` (each level halves the image by 2x2 averaging, so
  /// a pixel centre u at level 0 is (u + 0.5) / 2^l - 0.5 at level l).
  Intrinsics at_level(int level) const {
    const double s = 1.0 / static_cast<double>(1 << level);
    return {fx * s, fy * s, (cx + 0.5) * s - 0.5, (cy + 0.5) * s - 0.5};
  }
};

/// Intensity and its central-difference gradient, interleaved so one bilinear lookup touches
/// one cache line per row.
struct PixelSample final {
  float intensity;
  float gradient_x;
  float gradient_y;
};

/// Levels 0..levels-1 of one grey image, as floats. All storage is allocated by the constructor;
/// build() allocates nothing.
class ImagePyramid final {
 public:
  static constexpr int kMaxLevels = 6;

  ImagePyramid() = default;
  ImagePyramid(int width, int height, int levels);

  /// Fills every level from an 8-bit image (row stride in bytes).
  void build(const std::uint8_t* image, int stride_bytes);

  /// The standard deviation of the level-0 image's noise, grey levels: Immerkaer's estimate
  /// (1996; the Laplacian difference N = [1 -2 1; -2 4 -2; 1 -2 1] cancels any locally planar
  /// intensity, so what is left is noise), with the median of |I * N| instead of its mean, so
  /// that edges and texture do not count: sigma = median |I * N| / (0.6745 * 6). `histogram`
  /// is caller-owned scratch (kNoiseHistogramBins), so that this allocates nothing.
  static constexpr int kNoiseHistogramBins = 16 * 255 + 1;
  double noise_stddev(std::vector<std::uint32_t>& histogram) const;

  int levels() const { return levels_; }
  int width(int level) const { return widths_[level]; }
  int height(int level) const { return heights_[level]; }
  const PixelSample* data(int level) const { return samples_[level].data(); }
  const PixelSample& at(int level, int x, int y) const {
    return samples_[level][static_cast<std::size_t>(y) * widths_[level] + x];
  }

  /// Bilinear intensity and gradient at (x, y); the caller keeps (x, y) within
  /// [0, width - 1) x [0, height - 1).
  PixelSample sample(int level, float x, float y) const {
    const int ix = static_cast<int>(x), iy = static_cast<int>(y);
    const float fx = x - static_cast<float>(ix), fy = y - static_cast<float>(iy);
    const int w = widths_[level];
    const PixelSample* p = samples_[level].data() + static_cast<std::size_t>(iy) * w + ix;
    const float w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
    return {w00 * p[0].intensity + w10 * p[1].intensity + w01 * p[w].intensity +
                w11 * p[w + 1].intensity,
            w00 * p[0].gradient_x + w10 * p[1].gradient_x + w01 * p[w].gradient_x +
                w11 * p[w + 1].gradient_x,
            w00 * p[0].gradient_y + w10 * p[1].gradient_y + w01 * p[w].gradient_y +
                w11 * p[w + 1].gradient_y};
  }
  float intensity(int level, float x, float y) const {
    const int ix = static_cast<int>(x), iy = static_cast<int>(y);
    const float fx = x - static_cast<float>(ix), fy = y - static_cast<float>(iy);
    const int w = widths_[level];
    const PixelSample* p = samples_[level].data() + static_cast<std::size_t>(iy) * w + ix;
    return (1 - fy) * ((1 - fx) * p[0].intensity + fx * p[1].intensity) +
           fy * ((1 - fx) * p[w].intensity + fx * p[w + 1].intensity);
  }

 private:
  int levels_ = 0;
  std::array<int, kMaxLevels> widths_{};
  std::array<int, kMaxLevels> heights_{};
  std::array<std::vector<PixelSample>, kMaxLevels> samples_;
};

}  // namespace omniflow::direct_vo
