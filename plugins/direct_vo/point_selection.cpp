#include "point_selection.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace omniflow::direct_vo {

PixelSelector::PixelSelector(int width, int height, int block_px, int target_count, int margin_px)
    : width_(width),
      height_(height),
      block_px_(block_px),
      target_count_(target_count),
      margin_px_(margin_px),
      capacity_(4 * target_count + 16),
      blocks_x_((width + block_px - 1) / block_px),
      blocks_y_((height + block_px - 1) / block_px),
      block_threshold_squared_(static_cast<std::size_t>(blocks_x_) * blocks_y_),
      gradient_squared_(static_cast<std::size_t>(width) * height) {}

void PixelSelector::select(const ImagePyramid& pyramid, float gradient_threshold,
                           std::vector<SelectedPixel>& out) {
  const PixelSample* samples = pyramid.data(0);
  for (std::size_t i = 0; i < gradient_squared_.size(); ++i) {
    gradient_squared_[i] = samples[i].gradient_x * samples[i].gradient_x +
                           samples[i].gradient_y * samples[i].gradient_y;
  }
  // The median of |g| per block, from a histogram of whole grey levels per pixel.
  for (int by = 0; by < blocks_y_; ++by) {
    for (int bx = 0; bx < blocks_x_; ++bx) {
      std::array<int, 64> histogram{};
      int count = 0;
      for (int y = by * block_px_; y < std::min((by + 1) * block_px_, height_); ++y) {
        for (int x = bx * block_px_; x < std::min((bx + 1) * block_px_, width_); ++x) {
          const float g = std::sqrt(gradient_squared_[static_cast<std::size_t>(y) * width_ + x]);
          ++histogram[std::min(static_cast<int>(g), 63)];
          ++count;
        }
      }
      int below = 0, median = 63;
      for (int bin = 0; bin < 64; ++bin) {
        below += histogram[bin];
        if (2 * below >= count) {
          median = bin;
          break;
        }
      }
      const float threshold = static_cast<float>(median) + 0.5F + gradient_threshold;
      block_threshold_squared_[static_cast<std::size_t>(by) * blocks_x_ + bx] =
          threshold * threshold;
    }
  }
  // Cells sized for the target count; shrunk while too few cells hold a pixel above threshold.
  int cell = std::max(
      2, static_cast<int>(std::sqrt(static_cast<double>(width_) * height_ / target_count_)));
  for (int attempt = 0; attempt < 4; ++attempt) {
    select_with_cell(pyramid, cell, out);
    if (static_cast<int>(out.size()) >= (target_count_ * 8) / 10 || cell <= 2) break;
    const double ratio = static_cast<double>(std::max<std::size_t>(out.size(), 1)) / target_count_;
    cell = std::max(2, static_cast<int>(cell * std::max(0.5, std::sqrt(ratio))));
  }
  if (static_cast<int>(out.size()) > target_count_) {
    // Keep the strongest; ties by position, so the choice never depends on the sort's whims.
    std::nth_element(out.begin(), out.begin() + target_count_, out.end(),
                     [](const SelectedPixel& a, const SelectedPixel& b) {
                       if (a.gradient_norm != b.gradient_norm)
                         return a.gradient_norm > b.gradient_norm;
                       return a.y != b.y ? a.y < b.y : a.x < b.x;
                     });
    out.resize(static_cast<std::size_t>(target_count_));
    std::sort(out.begin(), out.end(), [](const SelectedPixel& a, const SelectedPixel& b) {
      return a.y != b.y ? a.y < b.y : a.x < b.x;
    });
  }
}

void PixelSelector::select_with_cell(const ImagePyramid& /*pyramid*/, int cell_px,
                                     std::vector<SelectedPixel>& out) {
  out.clear();
  for (int cy = margin_px_; cy < height_ - margin_px_; cy += cell_px) {
    for (int cx = margin_px_; cx < width_ - margin_px_; cx += cell_px) {
      float best = 0.0F;
      int best_x = -1, best_y = -1;
      for (int y = cy; y < std::min(cy + cell_px, height_ - margin_px_); ++y) {
        const float* row = gradient_squared_.data() + static_cast<std::size_t>(y) * width_;
        const float* thresholds =
            block_threshold_squared_.data() + static_cast<std::size_t>(y / block_px_) * blocks_x_;
        for (int x = cx; x < std::min(cx + cell_px, width_ - margin_px_); ++x) {
          if (row[x] > thresholds[x / block_px_] && row[x] > best) {
            best = row[x];
            best_x = x;
            best_y = y;
          }
        }
      }
      if (best_x >= 0 && static_cast<int>(out.size()) < capacity_) {
        out.push_back({best_x, best_y, std::sqrt(best)});
      }
    }
  }
}

}  // namespace omniflow::direct_vo
