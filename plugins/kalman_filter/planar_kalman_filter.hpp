// The linear Kalman filter of the paper's Algorithm 2, as a plain class (no framework), so its
// consistency tests drive it directly. The node in kalman_filter.cpp feeds it.
#pragma once

#include <array>
#include <cstdint>

#include <Eigen/Core>

#include "omniflow/omni_kinematics.hpp"

namespace omniflow::estimation {

/// Linear Kalman filter over s = [x, x', z, z', theta, theta'] (world frame; m, m/s, m, m/s,
/// rad, rad/s) with a constant-velocity model driven by white acceleration noise, extended by
/// each wheel's relative slip [s_1, s_2, s_3] (dimensionless) beyond the paper's six states.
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
///
/// Wheel slip (not in the paper): the ground sees wheel i turn at phi'_i (1 + s_i), the encoder
/// phi'_i. Each s_i is a first-order Gauss-Markov process, stationary deviation sigma_s and
/// correlation time tau, a = exp(-dt / tau):
///
///     s_i <- a s_i,   P_ss <- a^2 P_ss + sigma_s^2 (1 - a^2),   P_xs <- a P_xs
///
/// The encoders then read phi'_i = g_i / (1 + s_i), g = J Rot^T (x', z', theta') the ground
/// speeds of eq. 6, and update_wheels linearises that at the prediction (an extended Kalman
/// step; see there). The visual poses, which see where the wheels did not take the robot,
/// estimate the slip. With sigma_s = 0 the slip states stay exactly zero and uncorrelated, and
/// the filter is the paper's.
class PlanarKalmanFilter final {
 public:
  static constexpr int kStates = 9;
  using State = Eigen::Matrix<double, kStates, 1>;
  using Covariance = Eigen::Matrix<double, kStates, kStates>;
  using Vector3 = Eigen::Vector3d;
  using Matrix3 = Eigen::Matrix3d;
  /// d(measurement)/d(state) of a three-component measurement.
  using Jacobian = Eigen::Matrix<double, 3, kStates>;

  static constexpr int kX = 0, kVx = 1, kZ = 2, kVz = 3, kTheta = 4, kOmega = 5;
  static constexpr int kFirstSlip = 6;  ///< s_1 .. s_3 at 6, 7, 8

  struct ProcessNoise {
    double k1_m2_per_s4 = 30.0;            ///< var(x'')
    double k2_m2_per_s4 = 30.0;            ///< var(z'')
    double k3_rad2_per_s4 = 480.0;         ///< var(theta''); the paper's Fig. 11 uses 0.1^2
    double slip_stddev = 0.0;              ///< sigma_s, relative; 0: no slip, the paper's filter
    double slip_correlation_time_s = 0.5;  ///< tau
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
  /// Lines 3-5 for the encoders' speeds phi' (rad/s), each with white noise of variance
  /// `wheel_variance`. The measurement is their twist turned into the world,
  ///
  ///     y = Rot J^-1 phi' = h(s) + Rot J^-1 n,   h(s) = Rot J^-1 D g,   D = diag(1 / (1 + s_i)),
  ///     g = J Rot^T (x', z', theta')   (eq. 6, the heading from the prediction),
  ///
  /// linearised at the prediction: H = Rot J^-1 D J Rot^T on (x', z', theta') and
  /// -Rot J^-1 diag(g_i / (1 + s_i)^2) on the slip states, innovation y - h(s-). The slip
  /// columns come from the predicted ground speeds, not the measured ones: built from the
  /// noisy phi', H would correlate with the noise it weighs and read that noise as slip. With
  /// s- = 0 both reduce exactly to the paper's velocity update.
  Update update_wheels(const OmniKinematics& kinematics, const WheelVector& wheel_rad_per_s,
                       double wheel_variance, bool gated = false);
  /// Lines 3-5 for any measurement linearised at the prediction: innovation y - h(s-) and
  /// H = dh/ds at s-.
  Update update_linearised(const Vector3& innovation, const Jacobian& h, const Matrix3& covariance,
                           bool gated);

  const State& state() const { return state_; }
  const Covariance& covariance() const { return covariance_; }
  /// NIS of the most recent update (accepted or not).
  double last_nis() const { return last_nis_; }
  std::uint64_t rejected() const { return rejected_; }

 private:
  static Jacobian selection(const std::array<int, 3>& rows);

  ProcessNoise noise_;
  double nis_gate_;
  Jacobian pose_rows_, velocity_rows_;
  double slip_dt_s_ = -1.0;  ///< the dt that slip_keep_ and slip_kick_variance_ are for
  double slip_keep_ = 1.0, slip_kick_variance_ = 0.0;
  State state_ = State::Zero();
  Covariance covariance_ = Covariance::Identity();
  double last_nis_ = 0.0;
  std::uint64_t rejected_ = 0;
};

/// Chi-square quantile: the NIS gate for `dof` degrees of freedom at `probability`.
double chi_square_quantile(double probability, int dof);

}  // namespace omniflow::estimation
