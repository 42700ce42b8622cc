// Statistical tests of the filter against a truth that follows its own model exactly: NEES
// consistency over 50 seeded runs, the paper's Fig. 11 step response, angle wrapping, and NIS
// gating.
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <Eigen/Eigenvalues>
#include <catch2/catch.hpp>

#include "omniflow/omni_kinematics.hpp"
#include "omniflow/planar_geometry.hpp"
#include "planar_kalman_filter.hpp"

namespace {

using omniflow::estimation::PlanarKalmanFilter;
using State = PlanarKalmanFilter::State;
using Covariance = PlanarKalmanFilter::Covariance;
using Matrix3 = PlanarKalmanFilter::Matrix3;
using Vector3 = PlanarKalmanFilter::Vector3;

constexpr double kDt = 0.001;
const PlanarKalmanFilter::ProcessNoise kNoise{1.0, 1.0, 4.0};

/// Truth that obeys eq. 8 and 9 exactly: white acceleration held over each step.
class Truth {
 public:
  Truth(const State& initial, std::uint64_t seed) : state_(initial), random_(seed) {}
  void step(double dt, const std::array<double, 3>& acceleration_variance,
            const std::array<double, 3>& forced_rate = {NAN, NAN, NAN}) {
    for (int axis = 0; axis < 3; ++axis) {
      const int p = 2 * axis;
      const double a =
          std::sqrt(acceleration_variance[static_cast<std::size_t>(axis)]) * normal_(random_);
      state_[p] += state_[p + 1] * dt + a * dt * dt / 2.0;
      state_[p + 1] += a * dt;
      if (!std::isnan(forced_rate[static_cast<std::size_t>(axis)])) {
        state_[p + 1] = forced_rate[static_cast<std::size_t>(axis)];
      }
    }
    state_[4] = omniflow::wrap_angle(state_[4]);
  }
  /// A sample of N(0, covariance).
  Vector3 noise(const Matrix3& covariance) {
    const Matrix3 l = covariance.llt().matrixL();
    return l * Vector3(normal_(random_), normal_(random_), normal_(random_));
  }
  const State& state() const { return state_; }
  std::mt19937_64& random() { return random_; }
  double normal() { return normal_(random_); }

 private:
  State state_;
  std::mt19937_64 random_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

Vector3 pose_of(const State& s) {
  return {s[0], s[2], s[4]};
}
Vector3 velocity_of(const State& s) {
  return {s[1], s[3], s[5]};
}

double nees(const State& truth, const PlanarKalmanFilter& filter) {
  State error = truth - filter.state();
  error[4] = omniflow::wrap_angle(error[4]);
  return error.dot(filter.covariance().ldlt().solve(error));
}

/// 60 Hz samples on a 1 kHz clock: step k carries a sample when floor(k * 60 / 1000) advances.
bool camera_frame(int k) {
  return k == 0 || (k * 60) / 1000 != ((k - 1) * 60) / 1000;
}

const Matrix3 kPoseCovariance = Vector3(1e-4, 1e-4, 1e-4).asDiagonal();
Matrix3 velocity_covariance() {
  Matrix3 q;
  q << 4e-4, 1e-4, 0.0,  //
      1e-4, 4e-4, 2e-5,  //
      0.0, 2e-5, 2e-4;
  return q;
}

}  // namespace

TEST_CASE("over 50 seeded runs the mean NEES stays inside the 95 percent chi-square band") {
  constexpr int kRuns = 50;
  constexpr int kSteps = 4000;
  constexpr int kSampleEvery = 10;
  // No gate: over 200,000 updates any gate rejects its share of good measurements, which
  // would bias the very statistic under test.
  const double gate = std::numeric_limits<double>::infinity();
  Covariance prior = Covariance::Zero();
  prior.diagonal() << 1e-4, 1e-2, 1e-4, 1e-2, 1e-4, 1e-2;
  const Matrix3 velocity_q = velocity_covariance();
  std::vector<double> mean_nees(kSteps / kSampleEvery, 0.0);
  for (int run = 0; run < kRuns; ++run) {
    // Truth drawn from the filter's prior, so the prior is consistent too.
    State start;
    start << 1.0, 0.2, -2.0, 0.1, 3.0, 0.3;
    std::mt19937_64 seeding(1000 + static_cast<std::uint64_t>(run));
    std::normal_distribution<double> normal;
    State truth_start = start;
    for (int i = 0; i < 6; ++i)
      truth_start[i] += std::sqrt(prior(i, i)) * normal(seeding);
    Truth truth(truth_start, 77 + static_cast<std::uint64_t>(run));
    PlanarKalmanFilter filter(kNoise, gate);
    filter.reset(start, prior);
    for (int k = 0; k < kSteps; ++k) {
      if (k > 0) {
        truth.step(kDt, {kNoise.k1_m2_per_s4, kNoise.k2_m2_per_s4, kNoise.k3_rad2_per_s4});
        filter.predict(kDt);
      }
      filter.update_velocity(velocity_of(truth.state()) + truth.noise(velocity_q), velocity_q);
      if (camera_frame(k)) {
        Vector3 measured = pose_of(truth.state()) + truth.noise(kPoseCovariance);
        measured[2] = omniflow::wrap_angle(measured[2]);
        filter.update_pose(measured, kPoseCovariance);
      }
      if (k % kSampleEvery == 0)
        mean_nees[static_cast<std::size_t>(k / kSampleEvery)] +=
            nees(truth.state(), filter) / kRuns;
    }
  }
  const double low = omniflow::estimation::chi_square_quantile(0.025, 6 * kRuns) / kRuns;
  const double high = omniflow::estimation::chi_square_quantile(0.975, 6 * kRuns) / kRuns;
  int inside = 0;
  double overall = 0.0;
  for (double value : mean_nees) {
    inside += value >= low && value <= high ? 1 : 0;
    overall += value / static_cast<double>(mean_nees.size());
  }
  const double fraction = static_cast<double>(inside) / static_cast<double>(mean_nees.size());
  INFO("band [" << low << ", " << high << "], " << fraction * 100 << " % inside, mean " << overall);
  CHECK(fraction >= 0.90);
  CHECK(overall == Approx(6.0).margin(0.3));
}

namespace {

/// Fig. 11's experiment: the robot at rest for 2 s, then theta' steps to -0.1 rad/s; the filter
/// fuses wheel rates at 1 kHz and visual poses at 60 Hz, both drawn with the noise it assumes.
/// Returns the mean over seeds of the time at which the mean estimate (over seeds) first
/// reaches 90 % of the step, and the mean absolute error from 0.5 s to 1 s after it.
struct StepResponse {
  double time_to_90_s = NAN;
  double settled_error = 0.0;
};
StepResponse fig11_step(const PlanarKalmanFilter::ProcessNoise& noise,
                        const Matrix3& pose_covariance, const Matrix3& velocity_covariance) {
  constexpr int kSeeds = 20;
  constexpr int kStepAt = 2000;
  std::vector<double> mean_estimate(1000, 0.0);
  StepResponse result;
  for (int seed = 0; seed < kSeeds; ++seed) {
    Truth truth(State::Zero(), 500 + static_cast<std::uint64_t>(seed));
    PlanarKalmanFilter filter(noise, std::numeric_limits<double>::infinity());
    filter.reset(State::Zero(), Covariance::Identity() * 1e-2);
    for (int k = 1; k < kStepAt + 1000; ++k) {
      const double rate = k < kStepAt ? 0.0 : -0.1;
      truth.step(kDt, {0.0, 0.0, 0.0}, {0.0, 0.0, rate});
      filter.predict(kDt);
      filter.update_velocity(velocity_of(truth.state()) + truth.noise(velocity_covariance),
                             velocity_covariance);
      if (camera_frame(k)) {
        filter.update_pose(pose_of(truth.state()) + truth.noise(pose_covariance), pose_covariance);
      }
      if (k >= kStepAt) {
        const double estimate = filter.state()[PlanarKalmanFilter::kOmega];
        mean_estimate[static_cast<std::size_t>(k - kStepAt)] += estimate / kSeeds;
        if (k >= kStepAt + 500) result.settled_error += std::abs(estimate + 0.1) / (500.0 * kSeeds);
      }
    }
  }
  for (std::size_t k = 0; k < mean_estimate.size(); ++k) {
    if (mean_estimate[k] <= -0.09) {
      result.time_to_90_s = static_cast<double>(k) * kDt;
      break;
    }
  }
  return result;
}

/// The wheel rates' covariance in the robot frame, J^-1 diag(sigma^2) J^-T (the node's, at
/// theta = 0).
Matrix3 wheel_covariance(double wheel_stddev_rad_per_s) {
  const omniflow::OmniKinematics kinematics(0.05, 0.20);
  Matrix3 q;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double sum = 0.0;
      for (int w = 0; w < 3; ++w)
        sum += kinematics.inverse_row(i)[w] * kinematics.inverse_row(j)[w];
      q(i, j) = wheel_stddev_rad_per_s * wheel_stddev_rad_per_s * sum;
    }
  }
  return q;
}

}  // namespace

TEST_CASE("Fig. 11 with the node's defaults: a step of theta' to -0.1 rad/s in under 0.3 s") {
  // kalman_filter's defaults: k1 = k2 = 1, k3 = 4, 1 rad/s per wheel through eq. 6, visual
  // pose 0.01 m and 0.01 rad; the measurements carry exactly that noise.
  const auto response =
      fig11_step({1.0, 1.0, 4.0}, Vector3(1e-4, 1e-4, 1e-4).asDiagonal(), wheel_covariance(1.0));
  INFO("90 % after " << response.time_to_90_s << " s, error after 0.5 s " << response.settled_error
                     << " rad/s");
  REQUIRE(!std::isnan(response.time_to_90_s));
  CHECK(response.time_to_90_s < 0.3);  // the paper's "about 0.3 s", and sooner
  CHECK(response.settled_error < 0.02);
}

TEST_CASE("Fig. 11 with the paper's settings: k3 = 0.1^2 and eq. 10's Q do not give 0.3 s") {
  // Eq. 10's Q, read in rad^2 and rad^2/s^2 (the paper gives no unit): cov[theta, theta] =
  // 1023.684, cov[theta', theta'] = 25.228; their covariance 0.221 (a correlation of 0.0014)
  // has no place in separate pose and rate updates and is left out. Theta'' ~ N(0, 0.1^2).
  const Matrix3 pose_q = Vector3(1e-4, 1e-4, 1023.684).asDiagonal();
  Matrix3 rate_q = wheel_covariance(1.0);
  rate_q(2, 2) = 25.228;
  rate_q(0, 2) = rate_q(2, 0) = rate_q(1, 2) = rate_q(2, 1) = 0.0;
  const auto response = fig11_step({1.0, 1.0, 0.01}, pose_q, rate_q);
  INFO("90 % after " << response.time_to_90_s << " s, error after 0.5 s " << response.settled_error
                     << " rad/s");
  // With so little process noise and so noisy a rate, the filter takes far longer than the
  // figure's 0.3 s (or never gets there in the second after the step): the paper's Q must be
  // in other units than these, or its filter was not this one (README, "Fig. 11").
  CHECK((std::isnan(response.time_to_90_s) || response.time_to_90_s > 0.6));
  // Read in milliradians instead (sigma_theta = 32 mrad, sigma_theta' = 5 mrad/s), the rate
  // is trusted so much that the step is followed in about 0.1 s: faster than the figure's
  // 0.3 s. Neither reading gives the figure.
  Matrix3 milli_rate_q = rate_q;
  milli_rate_q(2, 2) = 25.228e-6;
  const auto milli =
      fig11_step({1.0, 1.0, 0.01}, Vector3(1e-4, 1e-4, 1023.684e-6).asDiagonal(), milli_rate_q);
  WARN("Fig. 11, the paper's k3 and eq. 10's Q: in rad, 90 % after "
       << response.time_to_90_s << " s (error after 0.5 s " << response.settled_error
       << " rad/s); in mrad, after " << milli.time_to_90_s << " s (error " << milli.settled_error
       << " rad/s)");
  REQUIRE(!std::isnan(milli.time_to_90_s));
  CHECK(milli.time_to_90_s < 0.2);
}

TEST_CASE("the heading estimate follows a robot spinning through +-pi without a jump") {
  PlanarKalmanFilter filter(kNoise, omniflow::estimation::chi_square_quantile(0.999, 3));
  State start = State::Zero();
  start[PlanarKalmanFilter::kTheta] = 3.1;
  start[PlanarKalmanFilter::kOmega] = 1.0;
  filter.reset(start, Covariance::Identity() * 1e-3);
  Truth spinning(start, 4);
  double worst = 0.0;
  for (int k = 1; k < 10000; ++k) {
    spinning.step(kDt, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0});
    filter.predict(kDt);
    filter.update_velocity(velocity_of(spinning.state()), velocity_covariance());
    if (camera_frame(k)) {
      Vector3 measured = pose_of(spinning.state()) + spinning.noise(kPoseCovariance);
      measured[2] = omniflow::wrap_angle(measured[2]);
      filter.update_pose(measured, kPoseCovariance);
    }
    const double theta = filter.state()[PlanarKalmanFilter::kTheta];
    REQUIRE(theta >= -std::numbers::pi);
    REQUIRE(theta < std::numbers::pi);
    worst = std::max(
        worst,
        std::abs(omniflow::wrap_angle(theta - spinning.state()[PlanarKalmanFilter::kTheta])));
  }
  CHECK(worst < 0.05);
  CHECK(filter.rejected() < 30);  // the 0.999 gate drops about 1 in 1000 good measurements
}

TEST_CASE("an outlier pose is rejected by the NIS gate and leaves the state alone") {
  PlanarKalmanFilter filter(kNoise, omniflow::estimation::chi_square_quantile(0.999, 3));
  filter.reset(State::Zero(), Covariance::Identity() * 1e-4);
  for (int k = 0; k < 100; ++k) {
    filter.predict(kDt);
    filter.update_pose({0.0, 0.0, 0.0}, kPoseCovariance);
  }
  const State before = filter.state();
  CHECK(filter.update_pose({1.0, 0.0, 0.0}, kPoseCovariance) ==
        PlanarKalmanFilter::Update::kRejected);
  CHECK(filter.last_nis() > 1000.0);
  CHECK(filter.rejected() == 1);
  CHECK(filter.state() == before);
  CHECK(filter.update_pose({0.005, 0.0, 0.0}, kPoseCovariance) ==
        PlanarKalmanFilter::Update::kAccepted);
  CHECK(filter.state()[0] > 0.0);
}

#ifdef OMNIFLOW_SANITIZE_BUILD
constexpr int kLongRunSteps = 360'000;  // six minutes: the sanitizers make each step 400x dearer
#else
constexpr int kLongRunSteps = 3'600'000;  // an hour
#endif

TEST_CASE("the covariance stays symmetric positive definite over a long run at 1 kHz") {
  PlanarKalmanFilter filter(kNoise, std::numeric_limits<double>::infinity());
  filter.reset(State::Zero(), Covariance::Identity());
  const Matrix3 tiny = Vector3(1e-12, 1e-12, 1e-12).asDiagonal();  // near-perfect sensor
  for (int k = 0; k < kLongRunSteps; ++k) {
    filter.predict(kDt);
    if (k % 2 == 0) filter.update_velocity({0.1, 0.0, 0.0}, tiny);
    if (k % 17 == 0) filter.update_pose({0.0, 0.0, 0.0}, tiny);
  }
  const Covariance& p = filter.covariance();
  CHECK((p - p.transpose()).cwiseAbs().maxCoeff() == 0.0);
  const Eigen::SelfAdjointEigenSolver<Covariance> eigen(p);
  CHECK(eigen.eigenvalues().minCoeff() > 0.0);
  CHECK(filter.state().allFinite());
}
