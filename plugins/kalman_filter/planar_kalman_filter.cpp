#include "planar_kalman_filter.hpp"

#include <Eigen/Cholesky>
#include <boost/math/distributions/chi_squared.hpp>

#include "omniflow/planar_geometry.hpp"

namespace omniflow::estimation {

PlanarKalmanFilter::PlanarKalmanFilter(ProcessNoise noise, double nis_gate)
    : noise_(noise), nis_gate_(nis_gate) {}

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
  covariance_ = 0.5 * (q + q.transpose());
}

PlanarKalmanFilter::Update PlanarKalmanFilter::update_pose(const Vector3& x_z_theta,
                                                           const Matrix3& covariance) {
  Vector3 innovation(x_z_theta[0] - state_[kX], x_z_theta[1] - state_[kZ],
                     wrap_angle(x_z_theta[2] - state_[kTheta]));
  return update({kX, kZ, kTheta}, innovation, covariance, true);
}

PlanarKalmanFilter::Update PlanarKalmanFilter::update_velocity(const Vector3& vx_vz_omega,
                                                               const Matrix3& covariance,
                                                               bool gated) {
  Vector3 innovation(vx_vz_omega[0] - state_[kVx], vx_vz_omega[1] - state_[kVz],
                     vx_vz_omega[2] - state_[kOmega]);
  return update({kVx, kVz, kOmega}, innovation, covariance, gated);
}

PlanarKalmanFilter::Update PlanarKalmanFilter::update(const std::array<int, 3>& rows,
                                                      const Vector3& innovation,
                                                      const Matrix3& measurement_covariance,
                                                      bool gated) {
  // H is a row selection, so H P = P's rows and H P H^T = P's rows and columns.
  Eigen::Matrix<double, 3, 6> hp;
  for (int i = 0; i < 3; ++i)
    hp.row(i) = covariance_.row(rows[static_cast<std::size_t>(i)]);
  Matrix3 s;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j)
      s(i, j) = hp(i, rows[static_cast<std::size_t>(j)]);
  }
  s += measurement_covariance;
  const Eigen::LDLT<Matrix3> s_factor(s);
  last_nis_ = innovation.dot(s_factor.solve(innovation));
  if (gated && !(last_nis_ <= nis_gate_)) {
    ++rejected_;
    return Update::kRejected;
  }
  // K = P H^T S^-1 = (S^-1 H P)^T.
  const Eigen::Matrix<double, 6, 3> gain = s_factor.solve(hp).transpose();
  state_ += gain * innovation;
  state_[kTheta] = wrap_angle(state_[kTheta]);
  Covariance i_minus_kh = Covariance::Identity();
  for (int j = 0; j < 3; ++j)
    i_minus_kh.col(rows[static_cast<std::size_t>(j)]) -= gain.col(j);
  const Covariance joseph = i_minus_kh * covariance_ * i_minus_kh.transpose() +
                            gain * measurement_covariance * gain.transpose();
  covariance_ = 0.5 * (joseph + joseph.transpose());
  return Update::kAccepted;
}

double chi_square_quantile(double probability, int dof) {
  return boost::math::quantile(boost::math::chi_squared(dof), probability);
}

}  // namespace omniflow::estimation
