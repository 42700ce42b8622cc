#include "two_view.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

namespace omniflow::direct_vo {

namespace {
// RANSAC's inlier distance: ORB's keypoints are good to about a pixel. The essential matrix's
// is a distance to a line (one degree of freedom), the homography's a distance between points
// (two): equally likely for a true match at the chi-square 95 % points 3.84 and 5.99, as
// ORB-SLAM's model selection scores them. With equal thresholds a homography misses true
// matches that the essential matrix keeps, and a rotation looks like a translation.
constexpr double kInlierThresholdPx = 1.0;
const double kHomographyThresholdPx = kInlierThresholdPx * std::sqrt(5.99 / 3.84);
constexpr double kRansacConfidence = 0.99999;
constexpr int kRansacMaxIterations = 10000;
}  // namespace

struct TwoViewInitializer::Features final {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
};

TwoViewInitializer::TwoViewInitializer(const Intrinsics& intrinsics, int width, int height,
                                       int max_features)
    : intrinsics_(intrinsics), width_(width), height_(height), max_features_(max_features) {}

TwoViewInitializer::~TwoViewInitializer() = default;

std::unique_ptr<TwoViewInitializer::Features> TwoViewInitializer::detect(const std::uint8_t* image,
                                                                         int stride_bytes) const {
  // The wrapper does not copy; ORB reads the caller's pixels.
  const cv::Mat view(height_, width_, CV_8UC1, const_cast<std::uint8_t*>(image),
                     static_cast<std::size_t>(stride_bytes));
  auto features = std::make_unique<Features>();
  cv::ORB::create(max_features_)
      ->detectAndCompute(view, cv::noArray(), features->keypoints, features->descriptors);
  return features;
}

void TwoViewInitializer::set_reference(const std::uint8_t* image, int stride_bytes) {
  reference_ = detect(image, stride_bytes);
}

TwoViewMotion TwoViewInitializer::estimate(const std::uint8_t* image, int stride_bytes,
                                           const TwoViewLimits& limits) {
  const int min_inliers = limits.min_inliers;
  TwoViewMotion motion;
  auto refuse = [&motion](const char* why) {
    motion.refused = why;
    return motion;
  };
  if (!reference_ || reference_->keypoints.size() < 8)
    return refuse("too few corners in the first view");
  const std::unique_ptr<Features> current = detect(image, stride_bytes);
  if (current->keypoints.size() < 8) return refuse("too few corners in the second view");

  // Lowe's ratio test and a mutual check: a repeated texture (racks, road markings, a fence)
  // otherwise gives RANSAC enough consistent mismatches to win with a wrong motion. At 0.8
  // (Lowe's value) the warehouse's bricks and rack beams still put the translation 4-7 degrees
  // off; at 0.7, 1-2 degrees.
  const cv::BFMatcher matcher(cv::NORM_HAMMING);
  std::vector<std::vector<cv::DMatch>> forward, backward;
  matcher.knnMatch(reference_->descriptors, current->descriptors, forward, 2);
  matcher.knnMatch(current->descriptors, reference_->descriptors, backward, 1);
  constexpr float kRatio = 0.7F;
  std::vector<cv::DMatch> matches;
  for (const std::vector<cv::DMatch>& candidates : forward) {
    if (candidates.size() < 2 || candidates[0].distance >= kRatio * candidates[1].distance)
      continue;
    const cv::DMatch& best = candidates[0];
    const std::vector<cv::DMatch>& back = backward[static_cast<std::size_t>(best.trainIdx)];
    if (back.empty() || back[0].trainIdx != best.queryIdx) continue;
    matches.push_back(best);
  }
  if (static_cast<int>(matches.size()) < std::max(min_inliers, 8))
    return refuse("too few unambiguous matches");
  std::vector<cv::Point2d> first, second;
  first.reserve(matches.size());
  second.reserve(matches.size());
  for (const cv::DMatch& m : matches) {
    first.emplace_back(reference_->keypoints[static_cast<std::size_t>(m.queryIdx)].pt);
    second.emplace_back(current->keypoints[static_cast<std::size_t>(m.trainIdx)].pt);
  }

  const cv::Matx33d camera(intrinsics_.fx, 0, intrinsics_.cx, 0, intrinsics_.fy, intrinsics_.cy, 0,
                           0, 1);
  cv::Mat inlier_mask, homography_mask;
  // A forward motion among mostly distant points has a near-degenerate rival (a sideways
  // translation and a small rotation): RANSAC stopping at 99.9 % took it on 1 KITTI pair in 10.
  const cv::Mat essential =
      cv::findEssentialMat(first, second, camera, cv::RANSAC, kRansacConfidence, kInlierThresholdPx,
                           kRansacMaxIterations, inlier_mask);
  if (essential.rows != 3 || essential.cols != 3) return refuse("no single essential matrix");
  // Under a pure rotation (or on a plane) a homography maps every match, and every translation
  // fits the essential constraint: its t is noise. With depth in the scene and a baseline, a
  // homography explains only the matches near one depth. Measured share of the essential
  // matrix's inliers: 37-48 % for 0.2-0.3 m moves in the warehouse, 67-73 % for turns in place
  // of 0.05-0.1 rad (plugins/direct_vo/README.md has KITTI's).
  cv::findHomography(first, second, cv::RANSAC, kHomographyThresholdPx, homography_mask,
                     kRansacMaxIterations, kRansacConfidence);
  const double homography_share = static_cast<double>(cv::countNonZero(homography_mask)) /
                                  std::max(1, cv::countNonZero(inlier_mask));
  motion.homography_share = homography_share;
  if (homography_share > limits.max_homography_share)
    return refuse("a homography explains the matches (a rotation, or a plane)");
  cv::Mat rotation, translation, triangulated;
  // Points farther than this many baselines are at infinity for the cheirality test.
  constexpr double kFarthestInBaselines = 1000.0;
  const int inliers = cv::recoverPose(essential, first, second, camera, rotation, translation,
                                      kFarthestInBaselines, inlier_mask, triangulated);
  motion.inliers = inliers;
  if (inliers < min_inliers) return refuse("too few matches in front of both cameras");

  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c)
      motion.second_from_first.rotation(r, c) = rotation.at<double>(r, c);
    motion.second_from_first.translation(r) = translation.at<double>(r);
  }
  motion.second_from_first.translation.normalize();

  // The second optical centre in the first camera's frame: -R^T t.
  const Eigen::Vector3d second_centre =
      -(motion.second_from_first.rotation.transpose() * motion.second_from_first.translation);
  std::vector<double> parallax, inverse_depth;
  parallax.reserve(static_cast<std::size_t>(inliers));
  inverse_depth.reserve(static_cast<std::size_t>(inliers));
  triangulated.convertTo(triangulated, CV_64F);
  for (int i = 0; i < triangulated.cols; ++i) {
    if (!inlier_mask.at<std::uint8_t>(i)) continue;
    const double w = triangulated.at<double>(3, i);
    if (w == 0.0) continue;
    const Eigen::Vector3d point(triangulated.at<double>(0, i) / w,
                                triangulated.at<double>(1, i) / w,
                                triangulated.at<double>(2, i) / w);
    if (!(point.z() > 0.0)) continue;
    const Eigen::Vector3d from_first = point.normalized();
    const Eigen::Vector3d from_second = (point - second_centre).normalized();
    parallax.push_back(std::acos(std::clamp(from_first.dot(from_second), -1.0, 1.0)));
    inverse_depth.push_back(1.0 / point.z());
  }
  if (static_cast<int>(parallax.size()) < min_inliers)
    return refuse("too few matches in front of both cameras");
  auto median = [](std::vector<double>& values) {
    const auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
    std::nth_element(values.begin(), middle, values.end());
    return *middle;
  };
  motion.median_parallax_rad = median(parallax);
  motion.median_inverse_depth = median(inverse_depth);
  if (motion.median_parallax_rad < limits.min_parallax_rad) return refuse("too little parallax");
  return motion;
}

}  // namespace omniflow::direct_vo
