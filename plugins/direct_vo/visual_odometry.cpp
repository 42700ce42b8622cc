#include "visual_odometry.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace omniflow::direct_vo {

namespace {
// The heading's edges: a 5 x 5 structure tensor at every third pixel of the full image, kept
// where its coherence is at least 0.9 and its RMS gradient at least 4 grey levels a pixel.
// Measured on 60 rendered warehouse views (test_direct_vo, "the building's lines"): RMS error
// 0.37 degrees; level 1, or a 3 x 3 window, did worse.
constexpr int kHeadingWindowRadius = 2;
constexpr int kHeadingStep = 3;
constexpr double kHeadingMinCoherence = 0.9;
constexpr double kHeadingMinGradient = 4.0;
}  // namespace

namespace {
using Matrix8d = Eigen::Matrix<double, 8, 8>;
using Vector8d = Eigen::Matrix<double, 8, 1>;
using Matrix26d = Eigen::Matrix<double, 2, 6>;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// The pattern DSO uses: eight pixels around the point, at most two pixels away, sharing its
// inverse depth. Enough texture per point for a robust residual, cheap to sample.
constexpr int kPatternOffsets[DirectVisualOdometry::kPatternSize][2] = {
    {0, -2}, {-1, -1}, {1, -1}, {-2, 0}, {0, 0}, {2, 0}, {-1, 1}, {0, 2}};
constexpr int kPatternRadius = 2;
// ORB features per image for the two-view initialisation, as ORB-SLAM's monocular initialiser
// uses (twice its features per frame): with 1000 on KITTI, 2 pairs in 10 gave a translation
// 10-70 degrees off; with 2000, none in 10.
constexpr int kTwoViewFeatures = 2000;
// Direct refinements of the two views' motion, each followed by a new triangulation.
constexpr int kTwoViewRefinements = 2;
}  // namespace

DirectVisualOdometry::DirectVisualOdometry(const Settings& settings, int width, int height,
                                           const Intrinsics& intrinsics)
    : settings_(settings),
      width_(width),
      height_(height),
      intrinsics_(intrinsics),
      frame_(width, height, settings.pyramid_levels),
      keyframe_image_(width, height, settings.pyramid_levels),
      selector_(width, height, settings.block_px, settings.point_count, kPatternRadius + 2) {
  if (!(intrinsics.fx > 0.0) || !(intrinsics.fy > 0.0)) {
    throw std::invalid_argument("direct VO needs the image's intrinsics (fx, fy > 0)");
  }
  for (int l = 0; l < settings.pyramid_levels; ++l)
    level_intrinsics_[l] = intrinsics.at_level(l);
  for (int k = 0; k < kPatternSize; ++k)
    pattern_[k] = {static_cast<float>(kPatternOffsets[k][0]),
                   static_cast<float>(kPatternOffsets[k][1])};
  selected_.reserve(static_cast<std::size_t>(selector_.capacity()));
  points_.reserve(static_cast<std::size_t>(settings.point_count));
  next_points_.reserve(static_cast<std::size_t>(settings.point_count));
  for (int l = 0; l < settings.pyramid_levels; ++l)
    references_[l].resize(static_cast<std::size_t>(settings.point_count) * kPatternSize);
  propagation_grid_.resize(static_cast<std::size_t>(width / 2) * (height / 2));
  propagated_inverse_depth_.reserve(static_cast<std::size_t>(settings.point_count));
  propagated_variance_.reserve(static_cast<std::size_t>(settings.point_count));
  scratch_.reserve(static_cast<std::size_t>(settings.point_count));
  finished_.reserve(static_cast<std::size_t>(settings.point_count));
  current_.reserve(static_cast<std::size_t>(settings.point_count));
  noise_histogram_.resize(ImagePyramid::kNoiseHistogramBins);
  photometric_noise_ = settings.photometric_noise;
  if (settings.manhattan_heading) {
    if (!settings.planar_motion) {
      throw std::invalid_argument(
          "manhattan_heading needs planar_motion: the heading is a turn about the floor's normal");
    }
    manhattan_.emplace(settings.manhattan, static_cast<std::size_t>(width) * height / 4);
  }
  if (settings.two_view_initialisation) {
    two_view_ = std::make_unique<TwoViewInitializer>(intrinsics, width, height, kTwoViewFeatures);
  }
}

SE3 DirectVisualOdometry::odometry_motion(const GroundPose& from, const GroundPose& to) const {
  // to_T_from of the camera, metres.
  return camera_pose_in_world(to, settings_.camera_height_m).inverse() *
         camera_pose_in_world(from, settings_.camera_height_m);
}

// ---------------------------------------------------------------------------------------------
// Eq. 2: E = sum_p W_p r_p^2 with r_p = I_i(warp(p, mu_p, T_ji)) - (alpha I_j(p) + beta) and
// W_p = (2 sigma_I^2 + (dr_p/dmu_p)^2 sigma_p^2)^-1, times a Huber weight. The Jacobian of a
// pattern pixel is g^T D with D = d(pixel)/d(delta) for T <- exp(delta) T, shared by the
// pattern, so the 8x8 normal equations are accumulated per point through 2x2 blocks.
DirectVisualOdometry::Evaluation DirectVisualOdometry::evaluate(int level, const SE3& pose,
                                                                double alpha, double beta,
                                                                double outlier_threshold,
                                                                Matrix8d* hessian,
                                                                Vector8d* gradient) {
  const Intrinsics& k = level_intrinsics_[level];
  const auto fx = static_cast<float>(k.fx), fy = static_cast<float>(k.fy);
  const auto cx = static_cast<float>(k.cx), cy = static_cast<float>(k.cy);
  const Eigen::Matrix3f rotation = pose.rotation.cast<float>();
  const Eigen::Vector3f translation = pose.translation.cast<float>();
  const float min_u = kPatternRadius + 1.0F, min_v = kPatternRadius + 1.0F;
  const float max_u = static_cast<float>(frame_.width(level)) - kPatternRadius - 2.0F;
  const float max_v = static_cast<float>(frame_.height(level)) - kPatternRadius - 2.0F;
  const float two_sigma_i2 = static_cast<float>(2.0 * photometric_noise_ * photometric_noise_);
  const auto huber = static_cast<float>(settings_.huber_threshold);
  const float outlier2 = static_cast<float>(outlier_threshold * outlier_threshold) * kPatternSize;
  // A point that leaves the image or fails the outlier test costs what a residual at the
  // outlier threshold would, so that losing points never looks like an improvement.
  const double penalty = kPatternSize * (2.0 * huber * outlier_threshold /
                                             std::sqrt(static_cast<double>(two_sigma_i2)) -
                                         huber * huber);
  const auto a = static_cast<float>(alpha), b = static_cast<float>(beta);
  if (hessian) hessian->setZero();
  if (gradient) gradient->setZero();
  Evaluation result;
  const int stride = 1 << level;  // coarse levels use every 2^l-th point
  const float* references = references_[level].data();
  for (std::size_t i = 0; i < points_.size(); i += static_cast<std::size_t>(stride)) {
    Point& point = points_[i];
    const float* reference = references + i * kPatternSize;
    if (std::isnan(reference[0])) continue;  // its pattern leaves this level's image
    const Eigen::Vector3f scaled =
        rotation * Eigen::Vector3f(point.xn, point.yn, 1.0F) + translation * point.inverse_depth;
    if (!(scaled.z() > 1e-4F)) {
      result.energy += penalty;
      continue;
    }
    const float inverse_z = 1.0F / scaled.z();
    const float xh = scaled.x() * inverse_z, yh = scaled.y() * inverse_z;
    const float u = fx * xh + cx, v = fy * yh + cy;
    if (!(u >= min_u && u < max_u && v >= min_v && v < max_v)) {
      result.energy += penalty;
      continue;
    }
    ++result.visible;
    const bool informs_translation = translation_from_all_points_ || point.converged;
    result.visible_with_depth += informs_translation ? 1 : 0;
    // d(pixel)/d(inverse depth) for the eq. 2 weight.
    const float du_dmu = fx * inverse_z * (translation.x() - xh * translation.z());
    const float dv_dmu = fy * inverse_z * (translation.y() - yh * translation.z());
    float gxx = 0, gxy = 0, gyy = 0, gxa = 0, gya = 0, gxb = 0, gyb = 0, aa = 0, ab = 0, bb = 0;
    float rx = 0, ry = 0, ra = 0, rb = 0, r2 = 0;
    float r2_within_depth = 0;  // r^2 in units of the image noise alone, eq. 2's weight applied
    float energy = 0;
    for (int p = 0; p < kPatternSize; ++p) {
      const PixelSample s = frame_.sample(level, u + pattern_[p].x(), v + pattern_[p].y());
      const float r = s.intensity - a * reference[p] - b;
      const float dr_dmu = s.gradient_x * du_dmu + s.gradient_y * dv_dmu;
      const float w_eq2 = 1.0F / (two_sigma_i2 + dr_dmu * dr_dmu * point.variance);
      const float e = std::abs(r) * std::sqrt(w_eq2);
      const float w_huber = e <= huber ? 1.0F : huber / e;
      energy += e <= huber ? e * e : 2.0F * huber * e - huber * huber;
      const float w = w_eq2 * w_huber;
      const float ja = -reference[p];  // dr/dalpha; dr/dbeta = -1
      gxx += w * s.gradient_x * s.gradient_x;
      gxy += w * s.gradient_x * s.gradient_y;
      gyy += w * s.gradient_y * s.gradient_y;
      gxa += w * s.gradient_x * ja;
      gya += w * s.gradient_y * ja;
      gxb -= w * s.gradient_x;
      gyb -= w * s.gradient_y;
      aa += w * ja * ja;
      ab -= w * ja;
      bb += w;
      rx += w * s.gradient_x * r;
      ry += w * s.gradient_y * r;
      ra += w * ja * r;
      rb -= w * r;
      r2 += r * r;
      r2_within_depth += r * r * w_eq2 * two_sigma_i2;
    }
    result.consistent_within_depth += r2_within_depth <= outlier2 ? 1 : 0;
    if (r2 > outlier2) {
      result.energy += penalty;
      continue;
    }
    ++result.inliers;
    result.inliers_with_depth += informs_translation ? 1 : 0;
    result.energy += energy;
    result.residual_squared_sum += r2;
    result.residual_count += kPatternSize;
    if (!hessian) continue;
    // D = d(u, v)/d(v, omega) for the left perturbation of frame_T_keyframe.
    Matrix26d d;
    // A point whose depth has not converged informs the rotation (whose flow does not depend on
    // depth) and the brightness, not the translation (see track()).
    const double mu_z =
        informs_translation ? static_cast<double>(point.inverse_depth) * inverse_z : 0.0;
    d << fx * mu_z, 0, -fx * xh * mu_z, -fx * xh * yh, fx * (1 + xh * xh), -fx * yh,  //
        0, fy * mu_z, -fy * yh * mu_z, -fy * (1 + yh * yh), fy * xh * yh, fy * xh;
    Eigen::Matrix2d g;
    g << gxx, gxy, gxy, gyy;
    hessian->topLeftCorner<6, 6>().noalias() += d.transpose() * g * d;
    const Eigen::Matrix<double, 6, 1> pa = d.transpose() * Eigen::Vector2d(gxa, gya);
    const Eigen::Matrix<double, 6, 1> pb = d.transpose() * Eigen::Vector2d(gxb, gyb);
    hessian->block<6, 1>(0, 6) += pa;
    hessian->block<6, 1>(0, 7) += pb;
    (*hessian)(6, 6) += aa;
    (*hessian)(6, 7) += ab;
    (*hessian)(7, 7) += bb;
    gradient->head<6>().noalias() += d.transpose() * Eigen::Vector2d(rx, ry);
    (*gradient)(6) += ra;
    (*gradient)(7) += rb;
  }
  if (hessian) {
    hessian->block<2, 6>(6, 0) = hessian->block<6, 2>(0, 6).transpose();
    (*hessian)(7, 6) = (*hessian)(6, 7);
  }
  return result;
}

DirectVisualOdometry::Evaluation DirectVisualOdometry::optimize_level(int level, SE3& pose,
                                                                      double& alpha, double& beta,
                                                                      double outlier_threshold) {
  const bool fix_translation = fix_translation_;
  Matrix8d hessian;
  Vector8d gradient;
  Evaluation current = evaluate(level, pose, alpha, beta, outlier_threshold, &hessian, &gradient);
  double lambda = 1e-4;
  for (int iteration = 0; iteration < settings_.max_iterations; ++iteration) {
    if (current.inliers < 6) break;
    Matrix8d damped = hessian;
    for (int i = 0; i < 8; ++i)
      damped(i, i) = hessian(i, i) * (1.0 + lambda) + 1e-9;
    Vector8d rhs = -gradient;
    if (fix_translation) {
      // The reduced system: the optical centre stays where the wheels put it (a left
      // perturbation by a pure rotation keeps frame_T_keyframe's centre).
      damped.topRows<3>().setZero();
      damped.leftCols<3>().setZero();
      damped.topLeftCorner<3, 3>().setIdentity();
      rhs.head<3>().setZero();
    }
    if (settings_.planar_motion) {
      // A robot on a floor with a level camera: translation in the camera's x-z plane and
      // rotation about its y axis only (v_y = omega_x = omega_z = 0).
      for (int i : {1, 3, 5}) {
        damped.row(i).setZero();
        damped.col(i).setZero();
        damped(i, i) = 1.0;
        rhs(i) = 0.0;
      }
    }
    const Vector8d step = damped.ldlt().solve(rhs);
    if (!step.allFinite()) break;
    SE3 candidate = SE3::exp(step.head<6>()) * pose;
    const double candidate_alpha = alpha + step(6), candidate_beta = beta + step(7);
    Matrix8d candidate_hessian;
    Vector8d candidate_gradient;
    const Evaluation trial = evaluate(level, candidate, candidate_alpha, candidate_beta,
                                      outlier_threshold, &candidate_hessian, &candidate_gradient);
    if (trial.energy < current.energy) {
      candidate.normalize();
      pose = candidate;
      alpha = candidate_alpha;
      beta = candidate_beta;
      hessian = candidate_hessian;
      gradient = candidate_gradient;
      current = trial;
      lambda = std::max(lambda * 0.25, 1e-7);
      // Converged when the step moves no point by more than a hundredth of a pixel at this level
      // (rotation: f |omega|; translation: f |v| mu, with mu <= 1/m for most of a warehouse).
      const double shift_px =
          level_intrinsics_[level].fx * (step.segment<3>(3).norm() + step.head<3>().norm());
      if (shift_px < 0.01) break;
    } else {
      lambda *= 8.0;
      if (lambda > 1e4) break;
    }
  }
  return current;
}

bool DirectVisualOdometry::track(const SE3& prediction_a, const SE3& prediction_b, SE3& pose,
                                 double& alpha, double& beta, Evaluation& final_evaluation) {
  const int coarsest = settings_.pyramid_levels - 1;
  {
    // As DSO lets only its activated points constrain the motion: a point whose depth has not
    // converged sits near its prior, and while the motion since the keyframe is small eq. 2's
    // weight does not yet discount it, so it would bias the translation (and through the next
    // triangulations, the map's scale: after a turn in place, by tens of per cent). Its
    // residual still constrains the rotation and the brightness. Only when too few points have
    // converged (initialisation without wheels) do all of them constrain everything.
    int converged = 0;
    for (const Point& p : points_)
      converged += p.converged ? 1 : 0;
    translation_from_all_points_ = converged < 2 * settings_.min_inliers;
  }
  // Two predictions (wheel odometry or constant velocity, and no motion since the last frame)
  // are each refined at the coarsest level; the lower energy goes on.
  SE3 best = prediction_a;
  double best_alpha = alpha, best_beta = beta;
  Evaluation best_evaluation =
      optimize_level(coarsest, best, best_alpha, best_beta, settings_.outlier_threshold);
  if (!fix_translation_) {
    SE3 other = prediction_b;
    double other_alpha = alpha, other_beta = beta;
    const Evaluation e =
        optimize_level(coarsest, other, other_alpha, other_beta, settings_.outlier_threshold);
    if (e.energy < best_evaluation.energy) {
      best = other;
      best_alpha = other_alpha;
      best_beta = other_beta;
    }
  }
  for (int level = coarsest - 1; level >= 0; --level) {
    double threshold = settings_.outlier_threshold;
    SE3 attempt = best;
    double attempt_alpha = best_alpha, attempt_beta = best_beta;
    Evaluation e = optimize_level(level, attempt, attempt_alpha, attempt_beta, threshold);
    // As DSO does: a level where most points look like outliers is retried with a looser
    // threshold before it is given up on (large exposure changes, fast motion).
    if (e.visible > 0 && e.inliers < e.visible / 2) {
      attempt = best;
      attempt_alpha = best_alpha;
      attempt_beta = best_beta;
      threshold *= 2.0;
      e = optimize_level(level, attempt, attempt_alpha, attempt_beta, threshold);
    }
    best = attempt;
    best_alpha = attempt_alpha;
    best_beta = attempt_beta;
  }
  final_evaluation =
      evaluate(0, best, best_alpha, best_beta, settings_.outlier_threshold, nullptr, nullptr);
  pose = best;
  alpha = best_alpha;
  beta = best_beta;
  const double rms =
      final_evaluation.residual_count > 0
          ? std::sqrt(final_evaluation.residual_squared_sum / final_evaluation.residual_count)
          : std::numeric_limits<double>::infinity();
  // The inlier share, of all the visible points or of those with a depth: right after a new
  // keyframe most points are at their prior and fail the outlier test under any translation
  // (KITTI's 1.2 m a frame: a keyframe a frame), and right after a turn few have a depth yet but
  // all agree on the rotation.
  // With the optical centre from the wheels (too few converged depths), a point's residual is
  // also its depth's error: moving toward a wall after a turn in place, the epipole is in the
  // middle of the image, the depths converge slowly there, and the points at their prior
  // failed the share (seed 4 of the vision tour, t = 487.6 s: 13 frames lost, the rotation
  // fitting). Then a point counts if it fits within its depth's uncertainty (eq. 2).
  const Evaluation& e = final_evaluation;
  const bool share_met =
      e.inliers >= settings_.min_inlier_share * e.visible ||
      e.inliers_with_depth >= settings_.min_inlier_share * e.visible_with_depth ||
      (fix_translation_ && e.consistent_within_depth >= settings_.min_inlier_share * e.visible);
  return final_evaluation.inliers >= settings_.min_inliers && share_met &&
         rms <= settings_.max_residual_rms && std::isfinite(alpha) && alpha > 0.05;
}

void DirectVisualOdometry::estimate_affine_only(const SE3& pose, double& alpha, double& beta) {
  // The brightness block of eq. 2's normal equations at a fixed pose (initialisation on wheel
  // odometry): a 2x2 Gauss-Newton on level 1.
  const int level = std::min(1, settings_.pyramid_levels - 1);
  for (int iteration = 0; iteration < 3; ++iteration) {
    Matrix8d hessian;
    Vector8d gradient;
    const Evaluation e =
        evaluate(level, pose, alpha, beta, 2.0 * settings_.outlier_threshold, &hessian, &gradient);
    if (e.inliers < 6) return;
    const Eigen::Vector2d step =
        (hessian.bottomRightCorner<2, 2>() + 1e-9 * Eigen::Matrix2d::Identity())
            .ldlt()
            .solve(-gradient.tail<2>());
    if (!step.allFinite()) return;
    alpha += step(0);
    beta += step(1);
  }
}

// ---------------------------------------------------------------------------------------------
// Section II.B: for each keyframe point, search the epipolar segment of mu +- 2 sigma in the new
// frame, triangulate the best match, give it sigma_o^2 = (sigma_pho^2 + sigma_geo^2) /
// |d pixel / d mu|^2, and fuse by eq. 3.
void DirectVisualOdometry::update_depths(const SE3& pose, double alpha, double beta,
                                         double max_search_px) {
  depth_updates_ = 0;
  const Intrinsics& k = level_intrinsics_[0];
  const Eigen::Vector3d t = pose.translation;
  const double sigma_l2 = settings_.epipolar_line_stddev_px * settings_.epipolar_line_stddev_px;
  const double two_sigma_i2 = 2.0 * photometric_noise_ * photometric_noise_;
  const double max_ssd = kPatternSize * settings_.outlier_threshold * settings_.outlier_threshold;
  const double margin = kPatternRadius + 1.0;
  auto project = [&](const Eigen::Vector3d& ray, double mu, Eigen::Vector2d& pixel) {
    const Eigen::Vector3d x = ray + t * mu;
    if (!(x.z() > 1e-6)) return false;
    pixel = {k.fx * x.x() / x.z() + k.cx, k.fy * x.y() / x.z() + k.cy};
    return true;
  };
  for (Point& point : points_) {
    const Eigen::Vector3d ray =
        pose.rotation * Eigen::Vector3d(point.xn, point.yn, 1.0);  // R x, at unit depth
    const double mu = point.inverse_depth;
    // Parallax: the angle the baseline subtends at the point. Pure rotation gives none, and
    // nothing is triangulated.
    const Eigen::Vector3d direction = ray.normalized();
    const double parallax = (t - t.dot(direction) * direction).norm() * mu;
    if (parallax < settings_.min_parallax_rad) continue;
    const double sigma = std::sqrt(point.variance);
    double mu_low = std::max(mu - 2.0 * sigma, settings_.min_inverse_depth);
    double mu_high = std::min(mu + 2.0 * sigma, settings_.max_inverse_depth);
    Eigen::Vector2d p_low, p_high, p_mid;
    if (!project(ray, mu, p_mid)) continue;
    while (!project(ray, mu_high, p_high) && mu_high > mu)
      mu_high = 0.5 * (mu_high + mu);
    if (!project(ray, mu_low, p_low) || !project(ray, mu_high, p_high)) continue;
    Eigen::Vector2d line = p_high - p_low;
    double length = line.norm();
    if (!(length > 1e-6)) continue;
    const Eigen::Vector2d direction_px = line / length;
    Eigen::Vector2d start = p_low;
    if (length > max_search_px) {
      // Too long: search the part centred on the current estimate.
      const double along = std::clamp((p_mid - p_low).dot(direction_px), 0.5 * max_search_px,
                                      length - 0.5 * max_search_px);
      start = p_low + direction_px * (along - 0.5 * max_search_px);
      length = max_search_px;
    }
    const int steps = static_cast<int>(std::ceil(length)) + 1;
    double best = std::numeric_limits<double>::infinity(), second = best;
    int best_step = -1;
    std::array<double, 3> around{};  // ssd at best - 1, best, best + 1
    double previous_ssd = std::numeric_limits<double>::infinity();
    bool previous_was_best = false;
    for (int s = 0; s < steps; ++s) {
      const Eigen::Vector2d p = start + direction_px * static_cast<double>(s);
      double ssd = std::numeric_limits<double>::infinity();
      if (p.x() >= margin && p.x() < width_ - margin - 1 && p.y() >= margin &&
          p.y() < height_ - margin - 1) {
        ssd = 0.0;
        for (int q = 0; q < kPatternSize; ++q) {
          const double r = frame_.intensity(0, static_cast<float>(p.x()) + pattern_[q].x(),
                                            static_cast<float>(p.y()) + pattern_[q].y()) -
                           alpha * point.reference[q] - beta;
          ssd += r * r;
        }
      }
      if (previous_was_best) around[2] = ssd;
      previous_was_best = false;
      if (ssd < best) {
        if (best_step >= 0 && s - best_step > 2) second = std::min(second, best);
        best = ssd;
        best_step = s;
        around = {previous_ssd, ssd, std::numeric_limits<double>::infinity()};
        previous_was_best = true;
      } else if (s - best_step > 2) {
        second = std::min(second, ssd);
      }
      previous_ssd = ssd;
    }
    if (best_step < 0) continue;
    // A point whose own segment holds no match, again and again while it is in view, was
    // triangulated wrong: its true match lies outside mu +- 2 sigma. Left alone it would keep
    // its false certainty, be propagated to the next keyframes and map an obstacle that is not
    // there.
    auto disagree = [&] {
      if (point.observations == 0) return;
      if (++point.disagreements < settings_.max_depth_disagreements) return;
      point.inverse_depth = static_cast<float>(settings_.initial_inverse_depth);
      point.variance = static_cast<float>(settings_.initial_inverse_depth_stddev *
                                          settings_.initial_inverse_depth_stddev);
      point.observations = 0;
      point.disagreements = 0;
      point.converged = false;
      ++depth_resets_;
    };
    if (!(best < max_ssd)) {
      disagree();
      continue;
    }
    if (second < 1.5 * best && steps > 5) continue;  // ambiguous: a repeated texture
    double offset = 0.0;
    if (std::isfinite(around[0]) && std::isfinite(around[2])) {
      const double curvature = around[0] - 2.0 * around[1] + around[2];
      if (curvature > 1e-9)
        offset = std::clamp(0.5 * (around[0] - around[2]) / curvature, -0.5, 0.5);
    }
    const Eigen::Vector2d match = start + direction_px * (best_step + offset);
    // Triangulate along the line's dominant image axis.
    const double xm = (match.x() - k.cx) / k.fx, ym = (match.y() - k.cy) / k.fy;
    double mu_observed;
    if (std::abs(direction_px.x()) >= std::abs(direction_px.y())) {
      mu_observed = (ray.x() - xm * ray.z()) / (xm * t.z() - t.x());
    } else {
      mu_observed = (ray.y() - ym * ray.z()) / (ym * t.z() - t.y());
    }
    if (!std::isfinite(mu_observed) || mu_observed < settings_.min_inverse_depth ||
        mu_observed > settings_.max_inverse_depth) {
      continue;
    }
    // sigma_pho and sigma_geo along the line, from the gradient at the match.
    const PixelSample s =
        frame_.sample(0, static_cast<float>(match.x()), static_cast<float>(match.y()));
    const double g_along = s.gradient_x * direction_px.x() + s.gradient_y * direction_px.y();
    const double g2 = s.gradient_x * s.gradient_x + s.gradient_y * s.gradient_y;
    const double g_along2 = std::max(g_along * g_along, 1e-6);
    const double sigma_geo2 = sigma_l2 * g2 / g_along2;
    const double sigma_pho2 = two_sigma_i2 / g_along2;
    const Eigen::Vector3d x_obs = ray + t * mu_observed;
    const double inverse_z = 1.0 / x_obs.z();
    const Eigen::Vector2d d_pixel_d_mu(k.fx * inverse_z * (t.x() - x_obs.x() * inverse_z * t.z()),
                                       k.fy * inverse_z * (t.y() - x_obs.y() * inverse_z * t.z()));
    const double sensitivity2 = d_pixel_d_mu.squaredNorm();
    if (!(sensitivity2 > 1e-12)) continue;
    const double variance_observed = (sigma_geo2 + sigma_pho2 + 1.0 / 12.0) / sensitivity2;
    // Gate: a converged point that disagrees beyond 3 sigma is an occlusion or a mismatch.
    const double innovation = mu_observed - mu;
    if (point.observations > 0 &&
        innovation * innovation > 9.0 * (point.variance + variance_observed)) {
      disagree();
      continue;
    }
    point.disagreements = 0;
    const InverseDepth fused = fuse({mu, point.variance}, {mu_observed, variance_observed});
    point.inverse_depth = static_cast<float>(fused.mean);
    point.variance = static_cast<float>(fused.variance);
    point.observations = static_cast<std::uint16_t>(std::min(point.observations + 1, 60000));
    point.converged =
        std::sqrt(point.variance) < settings_.converged_relative_stddev * point.inverse_depth;
    ++depth_updates_;
  }
}

int DirectVisualOdometry::mark_visible(const SE3& pose) {
  const Intrinsics& k = level_intrinsics_[0];
  const double margin = kPatternRadius + 1.0;
  int visible = 0;
  for (Point& point : points_) {
    const Eigen::Vector3d x = pose.rotation * Eigen::Vector3d(point.xn, point.yn, 1.0) +
                              pose.translation * point.inverse_depth;
    point.visible = false;
    if (!(x.z() > 1e-6)) continue;
    const double u = k.fx * x.x() / x.z() + k.cx, v = k.fy * x.y() / x.z() + k.cy;
    point.visible =
        u >= margin && v >= margin && u < width_ - margin - 1 && v < height_ - margin - 1;
    visible += point.visible ? 1 : 0;
  }
  return visible;
}

double DirectVisualOdometry::mean_translational_flow(const SE3& pose) const {
  const Intrinsics& k = level_intrinsics_[0];
  double sum = 0.0;
  int count = 0;
  for (const Point& point : points_) {
    if (!point.visible) continue;
    const Eigen::Vector3d rotated = pose.rotation * Eigen::Vector3d(point.xn, point.yn, 1.0);
    const Eigen::Vector3d moved = rotated + pose.translation * point.inverse_depth;
    if (!(moved.z() > 1e-6)) continue;
    const double du = k.fx * (moved.x() / moved.z() - rotated.x() / rotated.z());
    const double dv = k.fy * (moved.y() / moved.z() - rotated.y() / rotated.z());
    sum += std::sqrt(du * du + dv * dv);
    ++count;
  }
  return count > 0 ? sum / count : 0.0;
}

int DirectVisualOdometry::count_converged() const {
  int n = 0;
  for (const Point& p : points_)
    n += p.converged ? 1 : 0;
  return n;
}

void DirectVisualOdometry::prepare_references() {
  for (int l = 0; l < settings_.pyramid_levels; ++l) {
    const double scale = 1.0 / static_cast<double>(1 << l);
    const float w = static_cast<float>(keyframe_image_.width(l)),
                h = static_cast<float>(keyframe_image_.height(l));
    float* out = references_[l].data();
    for (std::size_t i = 0; i < points_.size(); ++i) {
      const auto u = static_cast<float>((points_[i].u + 0.5) * scale - 0.5);
      const auto v = static_cast<float>((points_[i].v + 0.5) * scale - 0.5);
      const bool inside = u >= kPatternRadius && v >= kPatternRadius &&
                          u < w - kPatternRadius - 1.0F && v < h - kPatternRadius - 1.0F;
      for (int p = 0; p < kPatternSize; ++p) {
        out[i * kPatternSize + p] =
            inside ? keyframe_image_.intensity(l, u + pattern_[p].x(), v + pattern_[p].y()) : kNaN;
      }
    }
  }
}

// A new keyframe from the current frame (frame_ holds its pyramid). With new_from_old, the old
// keyframe's depths carry over to the new pixels near where they project, as LSD-SLAM
// propagates its depth map; elsewhere the paper's initial N(mu_0, sigma_0^2).
void DirectVisualOdometry::make_keyframe(const std::optional<SE3>& new_from_old) {
  std::swap(frame_, keyframe_image_);
  // Eq. 2's T_g and sigma_I assume a camera's noise. Where the image is noisier, a noise peak's
  // gradient passes T_g (then a point's texture is its noise, its epipolar match is random, and
  // its depth wrong: at 10 grey levels the median depth came out 20 % short, so the map's scale
  // too). Both rise with the keyframe's measured noise sigma_n: T_g to 3.5 standard deviations
  // of a noise gradient (central differences: sigma_n / sqrt 2), which a noise peak passes
  // with probability exp(-3.5^2 / 2) = 0.2 %, and sigma_I to sigma_n.
  image_noise_ = keyframe_image_.noise_stddev(noise_histogram_);
  double gradient_threshold = settings_.gradient_threshold;
  photometric_noise_ = settings_.photometric_noise;
  if (settings_.adapt_to_noise) {
    gradient_threshold = std::max(gradient_threshold, 3.5 * image_noise_ / std::sqrt(2.0));
    photometric_noise_ = std::max(photometric_noise_, image_noise_);
  }
  selector_.select(keyframe_image_, static_cast<float>(gradient_threshold), selected_);
  const int grid_w = width_ / 2, grid_h = height_ / 2;
  const Intrinsics& k = level_intrinsics_[0];
  double fallback_mu = settings_.initial_inverse_depth;
  const double fallback_variance =
      settings_.initial_inverse_depth_stddev * settings_.initial_inverse_depth_stddev;
  propagated_inverse_depth_.clear();
  propagated_variance_.clear();
  std::fill(propagation_grid_.begin(), propagation_grid_.end(), -1);
  if (new_from_old) {
    scratch_.clear();
    for (const Point& old : points_) {
      if (old.observations == 0) continue;
      const Eigen::Vector3d x =
          *new_from_old * (Eigen::Vector3d(old.xn, old.yn, 1.0) / old.inverse_depth);
      if (!(x.z() > 1e-3)) continue;
      const double u = k.fx * x.x() / x.z() + k.cx, v = k.fy * x.y() / x.z() + k.cy;
      const int gx = static_cast<int>(std::floor((u + 0.5) * 0.5)),
                gy = static_cast<int>(std::floor((v + 0.5) * 0.5));
      if (gx < 0 || gy < 0 || gx >= grid_w || gy >= grid_h) continue;
      const double mu_new = 1.0 / x.z();
      const double ratio = mu_new / old.inverse_depth;
      // Var(1/z') = (mu'/mu)^4 Var(mu) to first order, plus 1 % for the motion's own error.
      const double variance_new =
          old.variance * ratio * ratio * ratio * ratio + (0.01 * mu_new) * (0.01 * mu_new);
      std::int32_t& cell = propagation_grid_[static_cast<std::size_t>(gy) * grid_w + gx];
      if (cell >= 0 && propagated_variance_[static_cast<std::size_t>(cell)] <= variance_new) {
        continue;
      }
      if (cell < 0) {
        if (propagated_inverse_depth_.size() >= propagated_inverse_depth_.capacity()) continue;
        cell = static_cast<std::int32_t>(propagated_inverse_depth_.size());
        propagated_inverse_depth_.push_back(static_cast<float>(mu_new));
        propagated_variance_.push_back(static_cast<float>(variance_new));
      } else {
        propagated_inverse_depth_[static_cast<std::size_t>(cell)] = static_cast<float>(mu_new);
        propagated_variance_[static_cast<std::size_t>(cell)] = static_cast<float>(variance_new);
      }
    }
    scratch_.assign(propagated_inverse_depth_.begin(), propagated_inverse_depth_.end());
    if (!scratch_.empty()) {
      std::nth_element(scratch_.begin(), scratch_.begin() + scratch_.size() / 2, scratch_.end());
      fallback_mu = scratch_[scratch_.size() / 2];
    }
  }
  next_points_.clear();
  for (const SelectedPixel& pixel : selected_) {
    Point point{};
    point.u = static_cast<float>(pixel.x);
    point.v = static_cast<float>(pixel.y);
    point.xn = static_cast<float>((pixel.x - k.cx) / k.fx);
    point.yn = static_cast<float>((pixel.y - k.cy) / k.fy);
    point.inverse_depth = static_cast<float>(fallback_mu);
    point.variance = static_cast<float>(fallback_variance);
    if (settings_.floor_scale && settings_.camera_height_m > 0.0 && point.yn > 0.05F) {
      // Below the horizon of a level camera, nothing is farther than the floor: start there,
      // with a sigma of half of it, so that mu +- 2 sigma reaches objects at half that distance.
      const float floor_mu = point.yn / static_cast<float>(settings_.camera_height_m);
      point.inverse_depth = floor_mu;
      point.variance = 0.25F * floor_mu * floor_mu;
    }
    point.observations = 0;
    point.disagreements = 0;
    const PixelSample& s = keyframe_image_.at(0, pixel.x, pixel.y);
    point.gradient_x = s.gradient_x;
    point.gradient_y = s.gradient_y;
    for (int p = 0; p < kPatternSize; ++p) {
      point.reference[p] =
          keyframe_image_.at(0, pixel.x + kPatternOffsets[p][0], pixel.y + kPatternOffsets[p][1])
              .intensity;
    }
    if (new_from_old) {
      const int gx = pixel.x / 2, gy = pixel.y / 2;
      float best_variance = std::numeric_limits<float>::infinity();
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int x = gx + dx, y = gy + dy;
          if (x < 0 || y < 0 || x >= grid_w || y >= grid_h) continue;
          const std::int32_t cell = propagation_grid_[static_cast<std::size_t>(y) * grid_w + x];
          if (cell < 0) continue;
          const float variance = propagated_variance_[static_cast<std::size_t>(cell)] *
                                 (dx == 0 && dy == 0 ? 1.0F : 2.0F);
          if (variance < best_variance) {
            best_variance = variance;
            point.inverse_depth = propagated_inverse_depth_[static_cast<std::size_t>(cell)];
            point.variance = variance;
            point.observations = 1;
          }
        }
      }
    }
    point.converged =
        point.observations > 0 &&
        std::sqrt(point.variance) < settings_.converged_relative_stddev * point.inverse_depth;
    point.visible = true;
    next_points_.push_back(point);
  }
  std::swap(points_, next_points_);
  prepare_references();
  have_keyframe_ = true;
}

void DirectVisualOdometry::set_keyframe_depths(const float* depth_m, double relative_stddev,
                                               bool converged, double depth_factor) {
  for (Point& point : points_) {
    const float depth =
        depth_m[static_cast<std::size_t>(point.v) * width_ + static_cast<std::size_t>(point.u)];
    if (!(depth > 0.0F) || !std::isfinite(depth)) continue;
    point.inverse_depth = static_cast<float>(1.0 / (depth * depth_factor));
    const double sigma = relative_stddev * point.inverse_depth;
    point.variance = static_cast<float>(sigma * sigma);
    point.observations = 1;
    point.converged = converged;
  }
  if (state_ == VisualOdometryState::kInitializing) state_ = VisualOdometryState::kTracking;
}

void DirectVisualOdometry::mappable_points_in_world(double correction,
                                                    std::vector<Eigen::Vector3f>& out) const {
  out.clear();
  for (const Point& point : points_) {
    if (!mappable(point)) continue;
    const Eigen::Vector3d in_keyframe =
        Eigen::Vector3d(point.xn, point.yn, 1.0) * (correction / point.inverse_depth);
    out.push_back((world_from_keyframe_ * in_keyframe).cast<float>());  // eq. 4
  }
}

const std::vector<Eigen::Vector3f>& DirectVisualOdometry::current_keyframe_points() {
  mappable_points_in_world(1.0, current_);
  return current_;
}

void DirectVisualOdometry::finish_keyframe(double correction) {
  finished_centre_ = world_from_keyframe_.translation;
  mappable_points_in_world(correction, finished_);
}

std::optional<HeadingMeasurement> DirectVisualOdometry::measure_heading(
    const SE3& world_from_camera) {
  if (!manhattan_) return std::nullopt;
  // Every third pixel's edge direction from the structure tensor of the gradients around it
  // (5 x 5): steadier than one pixel's gradient, and its coherence tells a line from a corner or
  // noise. A regular grid rather than the tracker's points (one per cell): every line votes in
  // proportion to its length.
  manhattan_->clear();
  const Intrinsics& k = level_intrinsics_[0];
  const int radius = kHeadingWindowRadius, step = kHeadingStep;
  // Scharr's kernel is 32 times a unit gradient.
  const double min_trace =
      32.0 * 32.0 * kHeadingMinGradient * kHeadingMinGradient * (2 * radius + 1) * (2 * radius + 1);
  for (int v = radius + 1; v < height_ - radius - 1; v += step) {
    for (int u = radius + 1; u < width_ - radius - 1; u += step) {
      double xx = 0.0, xy = 0.0, yy = 0.0;
      for (int dy = -radius; dy <= radius; ++dy) {
        for (int dx = -radius; dx <= radius; ++dx) {
          // Scharr's kernel, not the tracker's central differences: these bend an edge's
          // direction by up to 2-3 degrees (measured on the warehouse's brick rows), Scharr's
          // was designed for the direction.
          const auto at = [&](int ox, int oy) {
            return static_cast<double>(keyframe_image_.at(0, u + dx + ox, v + dy + oy).intensity);
          };
          const double gx = 3.0 * (at(1, -1) - at(-1, -1)) + 10.0 * (at(1, 0) - at(-1, 0)) +
                            3.0 * (at(1, 1) - at(-1, 1));
          const double gy = 3.0 * (at(-1, 1) - at(-1, -1)) + 10.0 * (at(0, 1) - at(0, -1)) +
                            3.0 * (at(1, 1) - at(1, -1));
          xx += gx * gx;
          xy += gx * gy;
          yy += gy * gy;
        }
      }
      const double trace = xx + yy;
      if (!(trace >= min_trace)) continue;
      const double coherence = std::sqrt((xx - yy) * (xx - yy) + 4.0 * xy * xy) / trace;
      if (coherence < kHeadingMinCoherence) continue;
      const double gradient_angle = 0.5 * std::atan2(2.0 * xy, xx - yy);
      // The tangent, perpendicular to the gradient, in normalised image units.
      manhattan_->add_edge((u - k.cx) / k.fx, (v - k.cy) / k.fy, -std::sin(gradient_angle) / k.fx,
                           std::cos(gradient_angle) / k.fy, coherence);
    }
  }
  return manhattan_->measure(ground_pose_of_camera(world_from_camera).theta_rad);
}

void DirectVisualOdometry::offer_position_correction(std::uint32_t measured_on_keyframe,
                                                     double dx_m, double dz_m) {
  if (measured_on_keyframe < corrections_valid_from_keyframe_ || !std::isfinite(dx_m) ||
      !std::isfinite(dz_m)) {
    return;
  }
  pending_position_correction_ = Eigen::Vector2d(dx_m, dz_m);
}

// A one-state Kalman filter on the heading's error: VO adds heading_drift_per_keyframe_rad^2 of
// variance a keyframe, a measurement adds manhattan_stddev_rad^2, and one beyond 3 sigma of both
// is refused (lines that are not on the building's axes, or too few to tell).
double DirectVisualOdometry::correct_heading(FrameResult& result) {
  if (!manhattan_) return 0.0;
  const double drift = settings_.heading_drift_per_keyframe_rad;
  heading_variance_ += drift * drift;
  result.heading_measurement = measure_heading(world_from_keyframe_);
  if (!result.heading_measurement) return 0.0;
  const double error = result.heading_measurement->error_rad;
  const double measurement_variance =
      settings_.manhattan_stddev_rad * settings_.manhattan_stddev_rad;
  if (error * error > 9.0 * (heading_variance_ + measurement_variance)) {
    // Refused measurements that keep agreeing with each other mean that the heading itself
    // jumped (tracking lost and coasted on the wheels): after the third in a row on one side,
    // the error's variance is raised to what they say, and this one is fused.
    const bool same_side = refused_in_a_row_ == 0 || (error > 0.0) == (refused_sum_rad_ > 0.0);
    refused_in_a_row_ = same_side ? refused_in_a_row_ + 1 : 1;
    refused_sum_rad_ = same_side ? refused_sum_rad_ + error : error;
    if (refused_in_a_row_ < kRefusalsBeforeReset) {
      ++heading_rejections_;
      return 0.0;
    }
    const double mean = refused_sum_rad_ / refused_in_a_row_;
    heading_variance_ = std::max(heading_variance_, mean * mean);
    ++heading_resets_;
  }
  refused_in_a_row_ = 0;
  refused_sum_rad_ = 0.0;
  const double gain = heading_variance_ / (heading_variance_ + measurement_variance);
  const double correction = gain * error;
  heading_variance_ *= 1.0 - gain;
  ++heading_corrections_;
  // The new keyframe turned by -correction about the vertical through its optical centre: its
  // position keeps what was travelled, its points (in its own frame) follow.
  const double c = std::cos(correction), s = std::sin(correction);
  Eigen::Matrix3d turn;
  turn << c, 0, s, 0, 1, 0, -s, 0, c;
  world_from_keyframe_.rotation = turn * world_from_keyframe_.rotation;
  world_from_keyframe_.normalize();
  return correction;
}

// The floor under a level camera (the paper's mounting: the OXZ plane parallel to the ground):
// in the keyframe's own camera frame it is the plane y = h, whatever the keyframe's pose. The
// converged points well below the horizon are mostly floor; the floor is the lowest surface,
// so h starts at a high quantile of their y and is refined as the median of the points within
// 8 % of it. camera_height_m over h is the map's unit.
std::optional<DirectVisualOdometry::ScaleMeasurement> DirectVisualOdometry::measure_floor() const {
  if (!settings_.floor_scale || !(settings_.camera_height_m > 0.0)) return std::nullopt;
  std::array<double, 4096> heights;
  std::size_t count = 0;
  for (const Point& p : points_) {
    if (!p.converged || p.yn < 0.1F || count == heights.size()) continue;
    heights[count++] = p.yn / p.inverse_depth;
  }
  if (static_cast<int>(count) < settings_.min_floor_points) return std::nullopt;
  std::sort(heights.begin(), heights.begin() + static_cast<std::ptrdiff_t>(count));
  double height = heights[(count * 3) / 4];
  std::size_t first = 0, last = 0;
  for (int iteration = 0; iteration < 3; ++iteration) {
    first = static_cast<std::size_t>(
        std::lower_bound(heights.begin(), heights.begin() + static_cast<std::ptrdiff_t>(count),
                         height * 0.92) -
        heights.begin());
    last = static_cast<std::size_t>(
        std::upper_bound(heights.begin(), heights.begin() + static_cast<std::ptrdiff_t>(count),
                         height * 1.08) -
        heights.begin());
    if (static_cast<int>(last - first) < settings_.min_floor_points) return std::nullopt;
    height = heights[(first + last) / 2];
  }
  // Standard error of the median from the inliers' spread, plus 2 % for what the points do
  // not average out (their depth errors are correlated within a keyframe).
  double spread = 0.0;
  for (std::size_t i = first; i < last; ++i)
    spread += std::abs(std::log(heights[i] / height));
  const double n = static_cast<double>(last - first);
  const double sigma = 1.2533 * 1.2533 * (spread / n) / std::sqrt(n);
  return ScaleMeasurement{std::log(settings_.camera_height_m / height), sigma * sigma + 4e-4};
}

double DirectVisualOdometry::estimate_scale_correction(const GroundPose* odometry,
                                                       const SE3& frame_from_keyframe) {
  // A Gaussian on log(metres per map unit) over the interval that ends now. Monocular depth
  // estimation drifts the unit steadily one way (occlusion edges bias the triangulations), so
  // the prior is N(d, q^2), d the drift per keyframe learnt from past corrections (an
  // exponential average), q = scale_drift_per_keyframe. Each measurement within 3 sigma of the
  // prior is fused.
  const double prior_variance =
      settings_.scale_drift_per_keyframe * settings_.scale_drift_per_keyframe;
  const double prior_mean = metric_ ? drift_per_keyframe_ : 0.0;
  double information = metric_ ? 1.0 / prior_variance : 0.0;
  double weighted = metric_ ? prior_mean / prior_variance : 0.0;
  std::optional<ScaleMeasurement> wheel;
  const double map_units = frame_from_keyframe.translation.norm();
  if (odometry && keyframe_odometry_) {
    const double wheel_m = std::hypot(odometry->x_m - keyframe_odometry_->x_m,
                                      odometry->z_m - keyframe_odometry_->z_m);
    if (wheel_m >= settings_.min_scale_baseline_m && map_units > 1e-9) {
      wheel = ScaleMeasurement{std::log(wheel_m / map_units),
                               settings_.wheel_scale_stddev * settings_.wheel_scale_stddev};
    }
  }
  const auto floor = measure_floor();
  auto outside_prior = [&](const ScaleMeasurement& m) {
    const double innovation = m.log_scale - prior_mean;
    return innovation * innovation > 9.0 * (prior_variance + m.variance);
  };
  // A measurement far from the prior is a slip or a false floor, unless the other, independent
  // one agrees with it: then the map's scale itself has jumped, and both are taken.
  const bool agree = wheel && floor &&
                     (wheel->log_scale - floor->log_scale) * (wheel->log_scale - floor->log_scale) <
                         9.0 * (wheel->variance + floor->variance);
  // A slip lasts a moment; the wheels disagreeing the same way over two intervals in a row
  // mean the map's scale has jumped.
  bool wheel_persists = false;
  if (wheel) {
    const int sign = !outside_prior(*wheel) ? 0 : wheel->log_scale > prior_mean ? 1 : -1;
    wheel_persists = sign != 0 && sign == last_rejected_wheel_sign_;
    last_rejected_wheel_sign_ = sign;
  }
  int fused = 0;
  auto fuse = [&](const ScaleMeasurement& m, bool accept) {
    if (metric_ && !accept && outside_prior(m)) return;
    information += 1.0 / m.variance;
    weighted += m.log_scale / m.variance;
    ++fused;
  };
  if (wheel) fuse(*wheel, agree || wheel_persists);
  if (floor) fuse(*floor, agree);
  // Nothing measured (a turn in place: no baseline, and no depth updates to drift the unit):
  // no correction.
  if (fused == 0) return 1.0;
  const double log_scale = weighted / information;
  if (metric_) {
    drift_per_keyframe_ =
        std::clamp(drift_per_keyframe_ + 0.2 * (log_scale - drift_per_keyframe_), -0.1, 0.1);
  }
  metric_ = true;
  scale_ = std::exp(log_scale);
  scale_stddev_ = scale_ * std::sqrt(1.0 / information);
  return scale_;
}

// ---------------------------------------------------------------------------------------------
void DirectVisualOdometry::begin_two_view_initialisation(const std::uint8_t* image,
                                                         int stride_bytes) {
  frames_since_keyframe_ = 0;
  two_view_pending_ = two_view_ != nullptr;
  if (two_view_pending_) two_view_->set_reference(image, stride_bytes);
}

bool DirectVisualOdometry::initialise_from_two_views(const std::uint8_t* image, int stride_bytes,
                                                     FrameResult& result) {
  const TwoViewMotion motion =
      two_view_->estimate(image, stride_bytes,
                          {settings_.min_inliers, settings_.two_view_min_parallax_rad,
                           settings_.two_view_max_homography_share});
  if (motion.refused) return false;
  two_view_pending_ = false;
  ++two_view_initialisations_;
  // The baseline is the map's unit. A point's prior is the features' median depth, sigma as
  // large as mu: the whole line from a third of that depth to infinity is searched, as the
  // motion can move a point by hundreds of pixels (a pyramid-limited segment would miss it).
  // What earlier frames fused came from poses that the loss now puts in doubt: it starts over.
  const double mu = std::clamp(motion.median_inverse_depth, settings_.min_inverse_depth,
                               settings_.max_inverse_depth);
  const double whole_line_px = static_cast<double>(width_ + height_);
  SE3 pose = motion.second_from_first;
  // Features give the motion to a few degrees (ORB's corners, a 1 px RANSAC threshold); the
  // direct alignment on the depths they lead to gives it to a fraction of one, and the depths
  // are triangulated again on the refined motion: alternation, as a two-frame bundle adjustment.
  for (int pass = 0;; ++pass) {
    for (Point& point : points_) {
      point.inverse_depth = static_cast<float>(mu);
      point.variance = static_cast<float>(mu * mu);
      point.observations = 0;
      point.disagreements = 0;
      point.converged = false;
    }
    estimate_affine_only(pose, alpha_, beta_);
    update_depths(pose, alpha_, beta_, whole_line_px);
    if (pass == kTwoViewRefinements) break;
    SE3 refined;
    double alpha = alpha_, beta = beta_;
    Evaluation evaluation;
    if (!track(pose, pose, refined, alpha, beta, evaluation)) break;
    refined.translation.normalize();  // the map's unit stays the baseline
    pose = refined;
  }
  // A point that found no match along its whole line (near the focus of expansion, an
  // occlusion, a repeated texture) knows nothing of its depth: kept at its prior it would only
  // count as an outlier against the tracking checks.
  std::erase_if(points_, [](const Point& point) { return point.observations == 0; });
  prepare_references();
  frame_from_keyframe_ = pose;
  // The velocity for the next frame's prediction: the mean step since the keyframe (its
  // rotation is small next to the turns a feature match survives, and the tracker also tries
  // "no motion since the last frame").
  previous_frame_motion_ = pose;
  if (frames_since_keyframe_ > 1)
    previous_frame_motion_ = {Eigen::Matrix3d::Identity(),
                              pose.translation / frames_since_keyframe_};
  const int converged = count_converged();
  if (converged >= settings_.init_converged_share * static_cast<double>(points_.size()) &&
      converged >= settings_.min_inliers) {
    state_ = VisualOdometryState::kTracking;
  }
  result.state = VisualOdometryState::kInitializing;
  result.points = static_cast<std::uint32_t>(mark_visible(pose));
  result.converged_points = static_cast<std::uint32_t>(converged);
  result.keyframe_index = keyframe_index_;
  result.scale = scale_;
  return true;
}

FrameResult DirectVisualOdometry::process(const std::uint8_t* image, int stride_bytes,
                                          const GroundPose* odometry, const GroundPose& origin) {
  frame_.build(image, stride_bytes);
  finished_.clear();
  depth_updates_ = 0;
  FrameResult result;
  result.lost_frames = lost_frames_;

  if (!have_keyframe_) {
    make_keyframe(std::nullopt);
    if (static_cast<int>(points_.size()) < settings_.min_inliers) {
      // A black, constant or featureless frame: nothing to track.
      have_keyframe_ = false;
      std::swap(frame_, keyframe_image_);
      result.state = state_ = VisualOdometryState::kWaitingForImage;
      return result;
    }
    has_odometry_ = odometry != nullptr;
    keyframe_odometry_ = odometry ? std::optional<GroundPose>(*odometry) : std::nullopt;
    last_odometry_ = keyframe_odometry_;
    world_from_keyframe_ =
        camera_pose_in_world(odometry ? *odometry : origin, settings_.camera_height_m);
    frame_from_keyframe_ = SE3::identity();
    previous_frame_motion_ = SE3::identity();
    alpha_ = 1.0;
    beta_ = 0.0;
    state_ = VisualOdometryState::kInitializing;
    if (!odometry) begin_two_view_initialisation(image, stride_bytes);
    result.state = state_;
    result.points = static_cast<std::uint32_t>(points_.size());
    return result;
  }

  if (two_view_pending_) ++frames_since_keyframe_;
  // The motion since the last frame predicted by the wheels, in the map's unit.
  std::optional<SE3> odometry_prediction;
  if (odometry && last_odometry_) {
    odometry_prediction = odometry_motion(*last_odometry_, *odometry) * frame_from_keyframe_;
  }

  if (state_ == VisualOdometryState::kInitializing && has_odometry_ && odometry &&
      keyframe_odometry_) {
    // Initialisation from the wheels: the keyframe's depths are triangulated on the odometry's
    // metric baseline, so the map starts in metres. No pose is published until they converge.
    const SE3 pose = odometry_motion(*keyframe_odometry_, *odometry);
    estimate_affine_only(pose, alpha_, beta_);
    const Evaluation e =
        evaluate(0, pose, alpha_, beta_, settings_.outlier_threshold, nullptr, nullptr);
    const int visible = mark_visible(pose);
    update_depths(pose, alpha_, beta_, settings_.max_search_px);
    frame_from_keyframe_ = pose;
    last_odometry_ = *odometry;
    const int converged = count_converged();
    result.points = static_cast<std::uint32_t>(visible);
    result.inliers = static_cast<std::uint32_t>(e.inliers);
    result.converged_points = static_cast<std::uint32_t>(converged);
    result.keyframe_index = keyframe_index_;
    if (converged >= settings_.init_converged_share * static_cast<double>(points_.size()) &&
        converged >= settings_.min_inliers) {
      state_ = VisualOdometryState::kTracking;
      metric_ = true;  // triangulated on the wheels' baseline: the map is in metres
    } else if (visible < settings_.keyframe_min_visible_share * points_.size() ||
               static_cast<int>(points_.size()) < settings_.min_inliers) {
      // Turned away before the depths converged, or the keyframe had too little texture to
      // converge at all (the camera against a wall): start again from this frame.
      world_from_keyframe_ = world_from_keyframe_ * pose.inverse();
      make_keyframe(std::nullopt);
      keyframe_odometry_ = *odometry;
      frame_from_keyframe_ = SE3::identity();
      alpha_ = 1.0;
      beta_ = 0.0;
    }
    result.state = VisualOdometryState::kInitializing;
    result.scale = scale_;
    return result;
  }

  // Tracking.
  const SE3 constant_velocity = previous_frame_motion_ * frame_from_keyframe_;
  const SE3 prediction = odometry_prediction ? *odometry_prediction : constant_velocity;
  SE3 pose;
  double alpha = alpha_, beta = beta_;
  Evaluation evaluation;
  // Too few converged depths to measure the translation (after a turn in place, all that is
  // in view is new): with wheels, the optical centre comes from them and the images measure
  // the rotation, until the depths converge.
  const int converged_before = count_converged();
  fix_translation_ =
      odometry_prediction.has_value() &&
      (converged_before < 2 * settings_.min_inliers ||
       converged_before < settings_.init_converged_share * static_cast<double>(points_.size()));
  bool trusted = track(prediction, frame_from_keyframe_, pose, alpha, beta, evaluation);
  // The images against the wheels over the keyframe interval. After a turn in place, a new
  // keyframe's depths can converge into a wrong minimum, and the images then give a third of
  // the true speed for a second (seen in closed loop: 0.3 m of position error in 1.3 s). Wheel
  // slip is a few percent; a larger disagreement than max_wheel_disagreement is the images'
  // error, and the frame is tracked again with its optical centre from the wheels.
  if (trusted && !fix_translation_ && odometry && keyframe_odometry_ && has_odometry_ &&
      settings_.max_wheel_disagreement > 0.0) {
    const double wheel_m = odometry_motion(*keyframe_odometry_, *odometry).translation.norm();
    const double images_m = pose.translation.norm();
    if (wheel_m >= settings_.min_scale_baseline_m &&
        std::abs(std::log(std::max(images_m, 1e-9) / wheel_m)) >
            std::log1p(settings_.max_wheel_disagreement)) {
      fix_translation_ = true;
      ++wheel_overrides_;
      alpha = alpha_;
      beta = beta_;
      trusted = track(prediction, frame_from_keyframe_, pose, alpha, beta, evaluation);
    }
  }
  // Without wheels, two views initialise as soon as they qualify: the paper's start from
  // mu = 1 may follow a large first motion into a wrong minimum without noticing (tested), and
  // it stays for what two views refuse (a rotation, a camera at rest). A frame the direct
  // tracker follows with under a pixel of translational flow is not tried: a still camera
  // would pay for features on every frame (75 ms a frame on EuRoC) for nothing.
  if (state_ == VisualOdometryState::kInitializing && !has_odometry_ && two_view_pending_) {
    bool moving = true;
    if (trusted) {
      mark_visible(pose);
      moving = mean_translational_flow(pose) >= 1.0;
    }
    if (frames_since_keyframe_ > settings_.two_view_max_frames) {
      two_view_pending_ = false;  // the paper's start has it from here
    } else if (moving && initialise_from_two_views(image, stride_bytes, result)) {
      return result;
    }
  }
  result.wheel_assisted = trusted && fix_translation_;
  fix_translation_ = false;
  result.points = static_cast<std::uint32_t>(evaluation.visible);
  result.inliers = static_cast<std::uint32_t>(evaluation.inliers);
  result.residual_rms = evaluation.residual_count > 0
                            ? std::sqrt(evaluation.residual_squared_sum / evaluation.residual_count)
                            : 0.0;
  if (!trusted) {
    ++lost_frames_;
    ++consecutive_lost_;
    result.lost_frames = lost_frames_;
    state_ = VisualOdometryState::kLost;
    // Coast on the wheels (or on the last velocity) so that the next frame starts near.
    frame_from_keyframe_ = prediction;
    if (odometry) last_odometry_ = *odometry;
    if (consecutive_lost_ > settings_.max_lost_frames) {
      // Reinitialise at the coasted pose: a new keyframe whose depths start from scratch.
      const SE3 keyframe_from_frame = frame_from_keyframe_.inverse();
      world_from_keyframe_ = world_from_keyframe_ * keyframe_from_frame;
      make_keyframe(std::nullopt);
      ++keyframe_index_;
      keyframe_odometry_ =
          odometry ? std::optional<GroundPose>(*odometry) : std::optional<GroundPose>();
      frame_from_keyframe_ = SE3::identity();
      previous_frame_motion_ = SE3::identity();
      consecutive_lost_ = 0;
      alpha_ = 1.0;
      beta_ = 0.0;
      state_ = VisualOdometryState::kInitializing;
      if (!odometry) begin_two_view_initialisation(image, stride_bytes);
    }
    result.state = VisualOdometryState::kLost;
    result.keyframe_index = keyframe_index_;
    result.scale = scale_;
    result.scale_stddev = scale_stddev_;
    return result;
  }

  consecutive_lost_ = 0;
  previous_frame_motion_ = pose * frame_from_keyframe_.inverse();
  frame_from_keyframe_ = pose;
  alpha_ = alpha;
  beta_ = beta;
  if (odometry) last_odometry_ = *odometry;
  update_depths(pose, alpha, beta, settings_.max_search_px);
  if (state_ == VisualOdometryState::kLost) state_ = VisualOdometryState::kTracking;
  // Without wheels the first keyframe's depths start at their priors (the paper's mu = 1, or
  // the floor) and converge while tracking, as LSD-SLAM's random initialisation does. The pose
  // is trusted once they have converged, or while the motion is too small for them to matter
  // (under a pixel of translational flow: a camera at rest is tracked, and says so).
  bool trusted_pose = state_ == VisualOdometryState::kTracking;
  if (state_ == VisualOdometryState::kInitializing) {
    const int converged = count_converged();
    // One observation on a motion estimated from depths at their prior converges them to
    // whatever that motion implies: the paper's start can agree with itself and be wrong. While
    // two views may still qualify, they have the precedence.
    if (!two_view_pending_ &&
        converged >= settings_.init_converged_share * static_cast<double>(points_.size()) &&
        converged >= settings_.min_inliers) {
      state_ = VisualOdometryState::kTracking;
      trusted_pose = true;
    } else {
      mark_visible(pose);
      trusted_pose = mean_translational_flow(pose) < 1.0;
    }
  }

  result.world_from_camera = world_from_keyframe_ * pose.inverse();
  result.robot = ground_pose_of_camera(result.world_from_camera);
  result.pose_valid = trusted_pose;
  result.state = state_;

  // Keyframe decision: the paper's distance, the parallax, the share still in view, and the
  // brightness gain (seen in closed loop: a gain sliding from 0.7 to 0.04 in 30 frames, the
  // residual explained by beta alone, then lost).
  const double distance_m = pose.translation.norm();
  const double visible_share =
      points_.empty() ? 0.0 : static_cast<double>(mark_visible(pose)) / points_.size();
  const bool new_keyframe =
      state_ == VisualOdometryState::kTracking &&
      (distance_m > settings_.keyframe_distance_m ||
       mean_translational_flow(pose) > settings_.keyframe_parallax_px ||
       visible_share < settings_.keyframe_min_visible_share ||
       std::abs(std::log(alpha_)) > std::log(settings_.keyframe_max_brightness_ratio));
  if (new_keyframe) {
    // Metric scale: the interval's length from the wheels and the floor's distance below the
    // camera against the map's. The finished keyframe, the interval and the new keyframe's
    // propagated depths are all corrected, so the map stays in metres and its monocular scale
    // drift does not compound.
    const double correction = estimate_scale_correction(odometry, pose);
    finish_keyframe(correction);
    result.keyframe_finished = true;
    world_from_keyframe_ = world_from_keyframe_ * pose.inverse().scaled(correction);
    world_from_keyframe_.normalize();
    make_keyframe(pose);
    result.heading_correction_rad = correct_heading(result);
    if (pending_position_correction_) {
      Eigen::Vector2d step = settings_.map_correction_gain * *pending_position_correction_;
      const double length = step.norm();
      if (length > settings_.max_map_correction_m) step *= settings_.max_map_correction_m / length;
      world_from_keyframe_.translation.x() += step.x();
      world_from_keyframe_.translation.z() += step.y();
      result.position_correction_m = step;
      ++position_corrections_;
      position_correction_sum_m_ += step.norm();
      pending_position_correction_.reset();
      // The new keyframe (index keyframe_index_ + 1 below) is the first whose points have it.
      corrections_valid_from_keyframe_ = keyframe_index_ + 1;
    }
    result.world_from_camera = world_from_keyframe_;
    result.robot = ground_pose_of_camera(result.world_from_camera);
    if (correction != 1.0) {
      for (Point& point : points_) {
        point.inverse_depth = static_cast<float>(point.inverse_depth / correction);
        point.variance = static_cast<float>(point.variance / (correction * correction));
      }
      previous_frame_motion_.translation *= correction;
    }
    ++keyframe_index_;
    keyframe_odometry_ = odometry ? std::optional<GroundPose>(*odometry) : std::nullopt;
    frame_from_keyframe_ = SE3::identity();
    alpha_ = 1.0;
    beta_ = 0.0;
  }
  result.keyframe_index = keyframe_index_;
  result.converged_points = static_cast<std::uint32_t>(count_converged());
  result.scale = scale_;
  result.scale_stddev = scale_stddev_;
  return result;
}

}  // namespace omniflow::direct_vo
