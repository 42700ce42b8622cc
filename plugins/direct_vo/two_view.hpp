// Two-view initialisation for a camera without wheels: the motion from the first keyframe to a
// later frame from matched features (the essential matrix, up to scale), so that the keyframe's
// depths can be triangulated on a known baseline instead of being guessed (the paper's mu = 1).
// A direct tracker cannot find a first motion that moves the image by more than its pyramid's
// reach (KITTI: 1.2 m a frame, tens of pixels); features matched across the whole image can.
#pragma once

#include <cstdint>
#include <memory>

#include "image_pyramid.hpp"
#include "se3.hpp"

namespace omniflow::direct_vo {

/// What two views say about the motion between them, in the unit of the baseline (|t| = 1).
struct TwoViewMotion final {
  SE3 second_from_first;  ///< x_second = R x_first + t, |t| = 1.
  int inliers = 0;        ///< Matches consistent with the motion and in front of both cameras.
  /// The median angle between the two rays to a triangulated inlier. Pure rotation gives about
  /// 0, and then the essential matrix is arbitrary: the caller refuses it.
  double median_parallax_rad = 0.0;
  /// The median inverse depth of the triangulated inliers in the first camera, 1 / baseline.
  double median_inverse_depth = 0.0;
  /// Matches a homography explains, as a share of the essential matrix's inliers.
  double homography_share = 0.0;
  /// Why the two views were not trusted; nullptr when they were.
  const char* refused = nullptr;
};

/// When two views are not trusted to give a motion.
struct TwoViewLimits final {
  int min_inliers = 60;
  double min_parallax_rad = 0.005;
  /// A homography explaining this share of the essential matrix's inliers or more means a
  /// rotation (or a plane): the translation is noise.
  double max_homography_share = 0.6;
};

/// ORB features of a reference image matched (cross-checked) against a later image, the
/// essential matrix by RANSAC (OpenCV's, with its fixed seed: the same images give the same
/// answer), and the cheirality test. Allocates: it runs while initialising, not in the tick of a
/// tracking camera.
class TwoViewInitializer final {
 public:
  TwoViewInitializer(const Intrinsics& intrinsics, int width, int height, int max_features);
  ~TwoViewInitializer();
  TwoViewInitializer(const TwoViewInitializer&) = delete;
  TwoViewInitializer& operator=(const TwoViewInitializer&) = delete;

  /// The first view (8-bit grey, row stride in bytes).
  void set_reference(const std::uint8_t* image, int stride_bytes);
  /// The motion from the reference to `image`; `refused` says why not, when the limits are
  /// not met (the fields measured by then are filled in).
  TwoViewMotion estimate(const std::uint8_t* image, int stride_bytes, const TwoViewLimits& limits);

 private:
  struct Features;
  std::unique_ptr<Features> detect(const std::uint8_t* image, int stride_bytes) const;
  Intrinsics intrinsics_;
  int width_, height_, max_features_;
  std::unique_ptr<Features> reference_;
};

}  // namespace omniflow::direct_vo
