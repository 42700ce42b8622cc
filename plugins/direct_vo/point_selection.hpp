// Which pixels direct VO works with: high-gradient pixels (eq. 2's condition dI/dp > T_g),
// spread over the image.
#pragma once

#include <vector>

#include "image_pyramid.hpp"

namespace omniflow::direct_vo {

struct SelectedPixel final {
  int x;
  int y;
  float gradient_norm;
};

/// Eq. 2 selects pixels whose gradient exceeds T_g. A single global T_g takes all its points from
/// the few strongest edges and none from dark or flat regions, so, as DSO does, the threshold is
/// per block: T_g plus the median gradient of the block of `block_px` around the pixel. The
/// image is then divided into cells sized for `target_count` points, and each cell keeps its
/// strongest pixel above the threshold.
class PixelSelector final {
 public:
  PixelSelector(int width, int height, int block_px, int target_count, int margin_px);

  /// Fills `out` (whose capacity was reserved by the constructor). Allocates nothing.
  void select(const ImagePyramid& pyramid, float gradient_threshold,
              std::vector<SelectedPixel>& out);

  int capacity() const { return capacity_; }

 private:
  void select_with_cell(const ImagePyramid& pyramid, int cell_px, std::vector<SelectedPixel>& out);

  int width_, height_, block_px_, target_count_, margin_px_, capacity_;
  int blocks_x_, blocks_y_;
  std::vector<float> block_threshold_squared_;
  std::vector<float> gradient_squared_;
};

}  // namespace omniflow::direct_vo
