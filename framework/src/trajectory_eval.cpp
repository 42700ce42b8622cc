#include "omniflow/trajectory_eval.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <Eigen/Dense>

namespace omniflow::evaluation {
namespace {

[[noreturn]] void fail(const std::filesystem::path& file, int line, const std::string& cause) {
  if (line > 0) throw std::runtime_error(fmt::format("{}:{}: {}", file.string(), line, cause));
  throw std::runtime_error(fmt::format("{}: {}", file.string(), cause));
}

double number(const std::filesystem::path& file, int line, const std::string& text) {
  double value = 0.0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (error != std::errc() || end != text.data() + text.size() || !std::isfinite(value)) {
    fail(file, line, fmt::format("'{}' is not a number", text));
  }
  return value;
}

double rms(const std::vector<double>& values) {
  if (values.empty()) return 0.0;
  double sum = 0.0;
  for (double v : values)
    sum += v * v;
  return std::sqrt(sum / static_cast<double>(values.size()));
}

Eigen::Isometry3d as_isometry(const StampedPose& pose) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = pose.orientation.toRotationMatrix();
  t.translation() = pose.position;
  return t;
}

double angle_deg(const Eigen::Matrix3d& rotation) {
  const double c = std::clamp((rotation.trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

}  // namespace

std::vector<StampedPose> read_tum_trajectory(const std::filesystem::path& file) {
  std::error_code error;
  if (std::filesystem::is_directory(file, error))
    fail(file, 0, "is a directory, not a trajectory file");
  std::ifstream in(file);
  if (!in)
    fail(file, 0,
         std::filesystem::exists(file, error) ? "cannot read it (permission denied?)"
                                              : "no such file");
  std::vector<StampedPose> poses;
  std::string text;
  for (int line = 1; std::getline(in, text); ++line) {
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const auto first = text.find_first_not_of(" \t");
    if (first == std::string::npos || text[first] == '#') continue;
    std::istringstream fields_in(text);
    std::vector<std::string> fields;
    for (std::string field; fields_in >> field;)
      fields.push_back(field);
    if (fields.size() != 8) {
      fail(file, line,
           fmt::format("expected 'timestamp tx ty tz qx qy qz qw', got {} fields", fields.size()));
    }
    StampedPose pose;
    pose.time_s = number(file, line, fields[0]);
    pose.position = {number(file, line, fields[1]), number(file, line, fields[2]),
                     number(file, line, fields[3])};
    const Eigen::Quaterniond q(number(file, line, fields[7]), number(file, line, fields[4]),
                               number(file, line, fields[5]), number(file, line, fields[6]));
    if (std::abs(q.norm() - 1.0) > 1e-3) {
      fail(file, line, fmt::format("the quaternion has norm {:.6f}, not 1", q.norm()));
    }
    pose.orientation = q.normalized();
    if (!poses.empty() && pose.time_s <= poses.back().time_s) {
      fail(file, line, "timestamps must increase from line to line");
    }
    poses.push_back(pose);
  }
  if (poses.empty()) fail(file, 0, "holds no poses");
  return poses;
}

TrajectoryErrors evaluate_trajectory(const std::vector<StampedPose>& estimate,
                                     const std::vector<StampedPose>& ground_truth,
                                     Alignment alignment, double max_dt_s) {
  TrajectoryErrors out;
  out.estimate_poses = estimate.size();
  out.ground_truth_poses = ground_truth.size();
  out.alignment = alignment;
  // Association: nearest ground truth in time, within max_dt, each used once.
  std::vector<std::pair<std::size_t, std::size_t>> matches;  // (estimate, ground truth)
  std::vector<bool> used(ground_truth.size(), false);
  for (std::size_t i = 0; i < estimate.size(); ++i) {
    const double t = estimate[i].time_s;
    const auto after =
        std::lower_bound(ground_truth.begin(), ground_truth.end(), t,
                         [](const StampedPose& p, double time) { return p.time_s < time; });
    std::size_t best = ground_truth.size();
    double best_dt = max_dt_s;
    for (auto it : {after, after == ground_truth.begin() ? ground_truth.end() : after - 1}) {
      if (it == ground_truth.end()) continue;
      const auto k = static_cast<std::size_t>(it - ground_truth.begin());
      const double dt = std::abs(it->time_s - t);
      if (!used[k] && dt <= best_dt) best = k, best_dt = dt;
    }
    if (best < ground_truth.size()) {
      used[best] = true;
      matches.emplace_back(i, best);
    }
  }
  out.associated = matches.size();
  if (matches.size() < 3) {
    throw std::runtime_error(fmt::format(
        "only {} of {} estimated poses have a ground-truth pose within {} s: are both in seconds "
        "on the same clock?",
        matches.size(), estimate.size(), max_dt_s));
  }
  Eigen::Matrix3Xd source(3, matches.size()), target(3, matches.size());
  for (std::size_t k = 0; k < matches.size(); ++k) {
    source.col(static_cast<Eigen::Index>(k)) = estimate[matches[k].first].position;
    target.col(static_cast<Eigen::Index>(k)) = ground_truth[matches[k].second].position;
  }
  if (alignment != Alignment::kNone) {
    out.transform = Eigen::umeyama(source, target, alignment == Alignment::kSim3);
    out.scale = alignment == Alignment::kSim3
                    ? std::cbrt(out.transform.topLeftCorner<3, 3>().determinant())
                    : 1.0;
  }
  const Eigen::Matrix3d scaled_rotation = out.transform.topLeftCorner<3, 3>();
  const Eigen::Vector3d shift = out.transform.topRightCorner<3, 1>();
  std::vector<double> errors;
  for (std::size_t k = 0; k < matches.size(); ++k) {
    const Eigen::Vector3d aligned =
        scaled_rotation * source.col(static_cast<Eigen::Index>(k)) + shift;
    const Eigen::Vector3d truth = target.col(static_cast<Eigen::Index>(k));
    errors.push_back((aligned - truth).norm());
    out.pairs.emplace_back(truth, aligned);
  }
  out.ate_rmse_m = rms(errors);
  out.ate_mean_m =
      std::accumulate(errors.begin(), errors.end(), 0.0) / static_cast<double>(errors.size());
  out.ate_max_m = *std::max_element(errors.begin(), errors.end());
  std::vector<double> sorted = errors;
  std::sort(sorted.begin(), sorted.end());
  const std::size_t n = sorted.size();
  out.ate_median_m = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);

  // RPE: the estimate's relative motion against the ground truth's, over the same pair of
  // associated times. The estimate is scaled by Sim(3)'s s first (rotation and translation do
  // not change relative motion).
  auto relative_error = [&](std::size_t a, std::size_t b, std::vector<double>& translation,
                            std::vector<double>& rotation) {
    Eigen::Isometry3d ea = as_isometry(estimate[matches[a].first]);
    Eigen::Isometry3d eb = as_isometry(estimate[matches[b].first]);
    ea.translation() *= out.scale;
    eb.translation() *= out.scale;
    const Eigen::Isometry3d estimated = ea.inverse() * eb;
    const Eigen::Isometry3d truth = as_isometry(ground_truth[matches[a].second]).inverse() *
                                    as_isometry(ground_truth[matches[b].second]);
    const Eigen::Isometry3d e = truth.inverse() * estimated;
    translation.push_back(e.translation().norm());
    rotation.push_back(angle_deg(e.linear()));
  };
  std::vector<double> second_t, second_r, metre_t, metre_r;
  std::vector<double> path(matches.size(), 0.0);  // ground-truth path length to each match
  for (std::size_t k = 1; k < matches.size(); ++k)
    path[k] = path[k - 1] + (target.col(static_cast<Eigen::Index>(k)) -
                             target.col(static_cast<Eigen::Index>(k - 1)))
                                .norm();
  std::size_t j_time = 0, j_path = 0;
  for (std::size_t i = 0; i < matches.size(); ++i) {
    const double t = estimate[matches[i].first].time_s;
    j_time = std::max(j_time, i);
    while (j_time < matches.size() && estimate[matches[j_time].first].time_s < t + 1.0 - 1e-9)
      ++j_time;
    if (j_time < matches.size()) relative_error(i, j_time, second_t, second_r);
    j_path = std::max(j_path, i);
    while (j_path < matches.size() && path[j_path] < path[i] + 1.0 - 1e-9)
      ++j_path;
    if (j_path < matches.size()) relative_error(i, j_path, metre_t, metre_r);
  }
  out.rpe_second_pairs = second_t.size();
  out.rpe_metre_pairs = metre_t.size();
  out.rpe_second_translation_rmse_m = rms(second_t);
  out.rpe_second_rotation_rmse_deg = rms(second_r);
  out.rpe_metre_translation_rmse_m = rms(metre_t);
  out.rpe_metre_rotation_rmse_deg = rms(metre_r);
  return out;
}

}  // namespace omniflow::evaluation
