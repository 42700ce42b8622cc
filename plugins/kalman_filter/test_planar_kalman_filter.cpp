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
/// Fig. 11's process noise: theta'' ~ N(0, 0.1^2).
const PlanarKalmanFilter::ProcessNoise kPaperNoise{1.0, 1.0, 0.01};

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

TEST_CASE("Fig. 11: a step of theta' to -0.1 rad/s converges in about 0.3 s") {
  // theta'' ~ N(0, 0.1^2) (k3 = 0.01) as in the figure, slip-free encoders with 0.1 rad/s
  // noise per wheel carried through eq. 6, and visual theta noise 0.01 rad at 60 Hz.
  const omniflow::OmniKinematics kinematics(0.05, 0.20);
  double omega_variance = 0.0;
  for (int w = 0; w < 3; ++w)
    omega_variance += std::pow(0.1 * kinematics.inverse_row(2)[w], 2);
  const Matrix3 velocity_q = Vector3(1e-4, 1e-4, omega_variance).asDiagonal();
  constexpr int kSeeds = 20;
  constexpr int kStepAt = 2000;  // 2 s to settle first
  double mean_time_to_90 = 0.0;
  double mean_final_error = 0.0;
  for (int seed = 0; seed < kSeeds; ++seed) {
    Truth truth(State::Zero(), 500 + static_cast<std::uint64_t>(seed));
    PlanarKalmanFilter filter(kPaperNoise, std::numeric_limits<double>::infinity());
    Covariance prior = Covariance::Identity() * 1e-2;
    filter.reset(State::Zero(), prior);
    double time_to_90 = NAN;
    double final_error = 0.0;
    for (int k = 1; k < kStepAt + 1000; ++k) {
      const double rate = k < kStepAt ? 0.0 : -0.1;
      truth.step(kDt, {0.0, 0.0, 0.0}, {0.0, 0.0, rate});
      filter.predict(kDt);
      filter.update_velocity(velocity_of(truth.state()) + truth.noise(velocity_q), velocity_q);
      if (camera_frame(k)) filter.update_pose(pose_of(truth.state()), kPoseCovariance);
      const double estimate = filter.state()[PlanarKalmanFilter::kOmega];
      if (k >= kStepAt && std::isnan(time_to_90) && estimate <= -0.09) {
        time_to_90 = (k - kStepAt) * kDt;
      }
      if (k >= kStepAt + 500) final_error += std::abs(estimate + 0.1) / 500.0;
    }
    REQUIRE(!std::isnan(time_to_90));
    mean_time_to_90 += time_to_90 / kSeeds;
    mean_final_error += final_error / kSeeds;
  }
  INFO("mean time to 90 % of the step: " << mean_time_to_90
                                         << " s, mean error after 0.5 s: " << mean_final_error);
  CHECK(mean_time_to_90 >= 0.2);
  CHECK(mean_time_to_90 <= 0.45);
  CHECK(mean_final_error < 0.005);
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
