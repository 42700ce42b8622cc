#include "image_pyramid.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace omniflow::direct_vo {

ImagePyramid::ImagePyramid(int width, int height, int levels) : levels_(levels) {
  if (levels < 1 || levels > kMaxLevels) throw std::invalid_argument("pyramid: bad level count");
  for (int l = 0; l < levels; ++l) {
    widths_[l] = width >> l;
    heights_[l] = height >> l;
    if (widths_[l] < 8 || heights_[l] < 8) {
      throw std::invalid_argument("pyramid: the image is too small for that many levels");
    }
    samples_[l].resize(static_cast<std::size_t>(widths_[l]) * heights_[l]);
  }
}

double ImagePyramid::noise_stddev(std::vector<std::uint32_t>& histogram) const {
  std::fill(histogram.begin(), histogram.end(), 0U);
  const int w = widths_[0], h = heights_[0];
  const PixelSample* s = samples_[0].data();
  std::uint64_t count = 0;
  for (int y = 1; y < h - 1; ++y) {
    const PixelSample* up = s + static_cast<std::size_t>(y - 1) * w;
    const PixelSample* row = up + w;
    const PixelSample* down = row + w;
    for (int x = 1; x < w - 1; ++x) {
      const float response = up[x - 1].intensity - 2 * up[x].intensity + up[x + 1].intensity -
                             2 * row[x - 1].intensity + 4 * row[x].intensity -
                             2 * row[x + 1].intensity + down[x - 1].intensity -
                             2 * down[x].intensity + down[x + 1].intensity;
      const auto bin =
          std::min(static_cast<std::size_t>(std::abs(response) + 0.5F), histogram.size() - 1);
      ++histogram[bin];
      ++count;
    }
  }
  if (count == 0) return 0.0;
  std::uint64_t below = 0;
  std::size_t median = 0;
  while (median < histogram.size() && 2 * (below + histogram[median]) <= count)
    below += histogram[median++];
  // A saturated or constant image has a median of 0: half the residuals are exactly 0 and the
  // noise is below a grey level's resolution.
  return static_cast<double>(median) / (0.6745 * 6.0);
}

namespace {
void compute_gradients(std::vector<PixelSample>& samples, int w, int h) {
  // Central differences inside, one-sided at the border (never read by the tracker, which keeps
  // a margin, but defined).
  PixelSample* s = samples.data();
  for (int y = 0; y < h; ++y) {
    PixelSample* row = s + static_cast<std::size_t>(y) * w;
    const PixelSample* up = s + static_cast<std::size_t>(std::max(y - 1, 0)) * w;
    const PixelSample* down = s + static_cast<std::size_t>(std::min(y + 1, h - 1)) * w;
    row[0].gradient_x = row[1].intensity - row[0].intensity;
    for (int x = 1; x < w - 1; ++x)
      row[x].gradient_x = 0.5F * (row[x + 1].intensity - row[x - 1].intensity);
    row[w - 1].gradient_x = row[w - 1].intensity - row[w - 2].intensity;
    const float factor = (y == 0 || y == h - 1) ? 1.0F : 0.5F;
    for (int x = 0; x < w; ++x)
      row[x].gradient_y = factor * (down[x].intensity - up[x].intensity);
  }
}
}  // namespace

void ImagePyramid::build(const std::uint8_t* image, int stride_bytes) {
  {
    const int w = widths_[0], h = heights_[0];
    for (int y = 0; y < h; ++y) {
      const std::uint8_t* row = image + static_cast<std::ptrdiff_t>(y) * stride_bytes;
      PixelSample* out = samples_[0].data() + static_cast<std::size_t>(y) * w;
      for (int x = 0; x < w; ++x)
        out[x].intensity = static_cast<float>(row[x]);
    }
    compute_gradients(samples_[0], w, h);
  }
  for (int l = 1; l < levels_; ++l) {
    const int w = widths_[l], h = heights_[l], wp = widths_[l - 1];
    const PixelSample* up = samples_[l - 1].data();
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const std::size_t i = static_cast<std::size_t>(2 * y) * wp + 2 * x;
        samples_[l][static_cast<std::size_t>(y) * w + x].intensity =
            0.25F * (up[i].intensity + up[i + 1].intensity + up[i + wp].intensity +
                     up[i + wp + 1].intensity);
      }
    }
    compute_gradients(samples_[l], w, h);
  }
}

}  // namespace omniflow::direct_vo
