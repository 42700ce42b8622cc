// The linear Kalman filter of the paper's Algorithm 2, as a plain class (no framework), so its
// consistency tests drive it directly. The node in kalman_filter.cpp feeds it.
#pragma once

#include <array>
#include <cstdint>

#include <Eigen/Core>

namespace omniflow::estimation {

/// Linear Kalman filter over s = [x, x', z, z', theta, theta'] (world frame; m, m/s, m, m/s,
/// rad, rad/s) with a constant-velocity model driven by white acceleration noise.
///
/// Predict (Algorithm 2, lines 1-2), with A from eq. 8 and process noise R from eq. 9:
///
///     s- = A s,   P- = A P A^T + R
///     A = diag(A_1, A_1, A_1),  A_1 = [1 dt; 0 1]                                       (8)
///     R = diag(k1 G, k2 G, k3 G), G = [dt^4/4 dt^3/2; dt^3/2 dt^2]                      (9)
///
/// k1, k2 (m^2/s^4) and k3 (rad^2/s^4) are the variances of x'', z'' and theta''.
///
/// Update (lines 3-5) with a measurement y = H s + v, v ~ N(0, Q) (eq. 10 gives Q for the
/// visual pose), where H selects either the pose rows (x, z, theta) or the velocity rows
/// (x', z', theta'), so each sensor updates at its own rate:
///
///     nu = y - H s-  (theta innovation wrapped to [-pi, pi)),   S = H P- H^T + Q
///     NIS = nu^T S^-1 nu;  rejected (no update) if NIS > gate
///     K = P- H^T S^-1,   s = s- + K nu,   theta wrapped to [-pi, pi)
///     P = (I - K H) P- (I - K H)^T + K Q K^T                                       (Joseph form)
///
/// The Joseph form keeps P symmetric positive semi-definite under rounding, which the short
/// form (I - K H) P does not at 1 kHz for hours.
class PlanarKalmanFilter final {
 public:
  using State = Eigen::Matrix<double, 6, 1>;
  using Covariance = Eigen::Matrix<double, 6, 6>;
  using Vector3 = Eigen::Vector3d;
  using Matrix3 = Eigen::Matrix3d;

  static constexpr int kX = 0, kVx = 1, kZ = 2, kVz = 3, kTheta = 4, kOmega = 5;

  struct ProcessNoise {
    double k1_m2_per_s4 = 1.0;    ///< var(x'')
    double k2_m2_per_s4 = 1.0;    ///< var(z'')
    double k3_rad2_per_s4 = 4.0;  ///< var(theta''); the paper's Fig. 11 uses 0.1^2
  };

  enum class Update : std::uint8_t { kAccepted, kRejected };

  PlanarKalmanFilter(ProcessNoise noise, double nis_gate);

  void reset(const State& state, const Covariance& covariance);
  /// Lines 1-2: propagate by dt seconds (eq. 8 and 9).
  void predict(double dt_s);
  /// Lines 3-5 with H = rows (x, z, theta). `covariance` is Q of eq. 10.
  Update update_pose(const Vector3& x_z_theta, const Matrix3& covariance);
  /// Lines 3-5 with H = rows (x', z', theta'), world frame. `gated` false skips the NIS test.
  Update update_velocity(const Vector3& vx_vz_omega, const Matrix3& covariance, bool gated = true);

  const State& state() const { return state_; }
  const Covariance& covariance() const { return covariance_; }
  /// NIS of the most recent update (accepted or not).
  double last_nis() const { return last_nis_; }
  std::uint64_t rejected() const { return rejected_; }

 private:
  Update update(const std::array<int, 3>& rows, const Vector3& innovation,
                const Matrix3& measurement_covariance, bool gated);

  ProcessNoise noise_;
  double nis_gate_;
  State state_ = State::Zero();
  Covariance covariance_ = Covariance::Identity();
  double last_nis_ = 0.0;
  std::uint64_t rejected_ = 0;
};

/// Chi-square quantile: the NIS gate for `dof` degrees of freedom at `probability`.
double chi_square_quantile(double probability, int dof);

}  // namespace omniflow::estimation
