#include "planar_kalman_filter.hpp"

#include <cmath>

#include <Eigen/Cholesky>
#include <boost/math/distributions/chi_squared.hpp>

#include "omniflow/planar_geometry.hpp"

namespace omniflow::estimation {

PlanarKalmanFilter::PlanarKalmanFilter(ProcessNoise noise, double nis_gate)
    : noise_(noise),
      nis_gate_(nis_gate),
      pose_rows_(selection({kX, kZ, kTheta})),
      velocity_rows_(selection({kVx, kVz, kOmega})) {}

PlanarKalmanFilter::Jacobian PlanarKalmanFilter::selection(const std::array<int, 3>& rows) {
  Jacobian h = Jacobian::Zero();
  for (int i = 0; i < 3; ++i)
    h(i, rows[static_cast<std::size_t>(i)]) = 1.0;
  return h;
}

void PlanarKalmanFilter::reset(const State& state, const Covariance& covariance) {
  state_ = state;
  state_[kTheta] = wrap_angle(state_[kTheta]);
  covariance_ = covariance;
}

void PlanarKalmanFilter::predict(double dt_s) {
  const double dt = dt_s;
  const double dt2 = dt * dt;
  // Eq. 8 and 9 act on three independent (position, rate) pairs, so the 6x6 products reduce to
  // 2x2 blocks: fewer flops and no rounding from multiplying zeros.
  const std::array<double, 3> k{noise_.k1_m2_per_s4, noise_.k2_m2_per_s4, noise_.k3_rad2_per_s4};
  for (int axis = 0; axis < 3; ++axis) {
    const int p = 2 * axis;
    state_[p] += dt * state_[p + 1];
  }
  state_[kTheta] = wrap_angle(state_[kTheta]);
  // P- = A P A^T: with A = I + dt E (E = [0 1; 0 0] per block), A P A^T = P + dt (E P + P E^T)
  // + dt^2 E P E^T, written out on row and column pairs.
  Covariance p = covariance_;
  for (int i = 0; i < 3; ++i) {
    const int r = 2 * i;
    p.row(r) += dt * covariance_.row(r + 1);
  }
  Covariance q = p;
  for (int j = 0; j < 3; ++j) {
    const int c = 2 * j;
    q.col(c) += dt * p.col(c + 1);
  }
  for (int axis = 0; axis < 3; ++axis) {
    const int r = 2 * axis;
    q(r, r) += k[axis] * dt2 * dt2 / 4.0;
    q(r, r + 1) += k[axis] * dt2 * dt / 2.0;
    q(r + 1, r) += k[axis] * dt2 * dt / 2.0;
    q(r + 1, r + 1) += k[axis] * dt2;
  }
  if (noise_.slip_stddev > 0.0) {
    if (dt != slip_dt_s_) {  // the node's dt is fixed: exp once, not every tick
      slip_dt_s_ = dt;
      slip_keep_ = std::exp(-dt / noise_.slip_correlation_time_s);
      slip_kick_variance_ =
          noise_.slip_stddev * noise_.slip_stddev * (1.0 - slip_keep_ * slip_keep_);
    }
    // The Gauss-Markov slip: s <- a s; its rows and columns of P scale by a, its own block by
    // a^2 (both scalings), plus the stationary variance it loses.
    for (int i = kFirstSlip; i < kStates; ++i) {
      state_[i] *= slip_keep_;
      q.row(i) *= slip_keep_;
      q.col(i) *= slip_keep_;
      q(i, i) += slip_kick_variance_;
    }
  }
  covariance_ = 0.5 * (q + q.transpose());
}

PlanarKalmanFilter::Update PlanarKalmanFilter::update_pose(const Vector3& x_z_theta,
                                                           const Matrix3& covariance) {
  Vector3 innovation(x_z_theta[0] - state_[kX], x_z_theta[1] - state_[kZ],
                     wrap_angle(x_z_theta[2] - state_[kTheta]));
  return update_linearised(innovation, pose_rows_, covariance, true);
}

PlanarKalmanFilter::Update PlanarKalmanFilter::update_velocity(const Vector3& vx_vz_omega,
                                                               const Matrix3& covariance,
                                                               bool gated) {
  Vector3 innovation(vx_vz_omega[0] - state_[kVx], vx_vz_omega[1] - state_[kVz],
                     vx_vz_omega[2] - state_[kOmega]);
  return update_linearised(innovation, velocity_rows_, covariance, gated);
}

PlanarKalmanFilter::Update PlanarKalmanFilter::update_wheels(const OmniKinematics& kinematics,
                                                             const WheelVector& wheel_rad_per_s,
                                                             double wheel_variance, bool gated) {
  const double theta = state_[kTheta];
  Matrix3 rotation = Matrix3::Identity();
  rotation.topLeftCorner<2, 2>() << std::cos(theta), -std::sin(theta), std::sin(theta),
      std::cos(theta);
  Matrix3 inverse_jacobian, jacobian;
  for (int w = 0; w < 3; ++w) {
    for (int j = 0; j < 3; ++j)
      inverse_jacobian(j, w) = kinematics.inverse_row(j)[static_cast<std::size_t>(w)];
  }
  const Matrix3 world_from_wheels = rotation * inverse_jacobian;
  const Vector3 measured =
      world_from_wheels * Vector3(wheel_rad_per_s[0], wheel_rad_per_s[1], wheel_rad_per_s[2]);
  const Vector3 velocity(state_[kVx], state_[kVz], state_[kOmega]);
  const Vector3 body = rotation.transpose() * velocity;
  const WheelVector ground = kinematics.wheel_speeds({body[0], body[1], body[2]});
  // D - I and its derivative per wheel; written as differences from the slip-free case, so
  // that with s- = 0 the update is the paper's to the last bit.
  Vector3 excess, slip_column_scale;
  Matrix3 wheels_from_world;  // J Rot^T, column by column through eq. 6
  for (int j = 0; j < 3; ++j) {
    Vector3 unit = Vector3::Zero();
    unit[j] = 1.0;
    const Vector3 unit_body = rotation.transpose() * unit;
    const WheelVector column = kinematics.wheel_speeds({unit_body[0], unit_body[1], unit_body[2]});
    for (int w = 0; w < 3; ++w)
      wheels_from_world(w, j) = column[static_cast<std::size_t>(w)];
  }
  for (int w = 0; w < 3; ++w) {
    const double slip = state_[kFirstSlip + w];
    const double g = ground[static_cast<std::size_t>(w)];
    excess[w] = 1.0 / (1.0 + slip) - 1.0;
    slip_column_scale[w] = -g / ((1.0 + slip) * (1.0 + slip));
  }
  Jacobian h = Jacobian::Zero();
  const Matrix3 velocity_block =
      Matrix3::Identity() + world_from_wheels * excess.asDiagonal() * wheels_from_world;
  h.col(kVx) = velocity_block.col(0);
  h.col(kVz) = velocity_block.col(1);
  h.col(kOmega) = velocity_block.col(2);
  h.block<3, 3>(0, kFirstSlip) = world_from_wheels * slip_column_scale.asDiagonal();
  const Vector3 ground_vector(ground[0], ground[1], ground[2]);
  const Vector3 predicted = velocity + world_from_wheels * excess.cwiseProduct(ground_vector);
  const Matrix3 covariance = wheel_variance * world_from_wheels * world_from_wheels.transpose();
  return update_linearised(measured - predicted, h, covariance, gated);
}

PlanarKalmanFilter::Update PlanarKalmanFilter::update_linearised(
    const Vector3& innovation, const Jacobian& h, const Matrix3& measurement_covariance,
    bool gated) {
  const Eigen::Matrix<double, 3, kStates> hp = h * covariance_;
  const Matrix3 s = hp * h.transpose() + measurement_covariance;
  const Eigen::LDLT<Matrix3> s_factor(s);
  last_nis_ = innovation.dot(s_factor.solve(innovation));
  if (gated && !(last_nis_ <= nis_gate_)) {
    ++rejected_;
    return Update::kRejected;
  }
  // K = P H^T S^-1 = (S^-1 H P)^T.
  const Eigen::Matrix<double, kStates, 3> gain = s_factor.solve(hp).transpose();
  state_ += gain * innovation;
  state_[kTheta] = wrap_angle(state_[kTheta]);
  const Covariance i_minus_kh = Covariance::Identity() - gain * h;
  const Covariance joseph = i_minus_kh * covariance_ * i_minus_kh.transpose() +
                            gain * measurement_covariance * gain.transpose();
  covariance_ = 0.5 * (joseph + joseph.transpose());
  return Update::kAccepted;
}

double chi_square_quantile(double probability, int dof) {
  return boost::math::quantile(boost::math::chi_squared(dof), probability);
}

}  // namespace omniflow::estimation
