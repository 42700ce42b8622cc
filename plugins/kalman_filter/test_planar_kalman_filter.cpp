// Statistical tests of the filter against a truth that follows its own model exactly: NEES
// consistency over 50 seeded runs, NIS consistency with slipping wheels, the paper's Fig. 11
// step response, angle wrapping, NIS gating, and the covariance against a plain reference.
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

/// NEES over the paper's six states (the slip states stay zero and certain when not in use).
double nees(const State& truth, const PlanarKalmanFilter& filter) {
  Eigen::Matrix<double, 6, 1> error = (truth - filter.state()).head<6>();
  error[4] = omniflow::wrap_angle(error[4]);
  return error.dot(filter.covariance().topLeftCorner<6, 6>().ldlt().solve(error));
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
  prior.diagonal().head<6>() << 1e-4, 1e-2, 1e-4, 1e-2, 1e-4, 1e-2;
  const Matrix3 velocity_q = velocity_covariance();
  std::vector<double> mean_nees(kSteps / kSampleEvery, 0.0);
  for (int run = 0; run < kRuns; ++run) {
    // Truth drawn from the filter's prior, so the prior is consistent too.
    State start = State::Zero();
    start.head<6>() << 1.0, 0.2, -2.0, 0.1, 3.0, 0.3;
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
  double claimed_stddev = 0.0;  ///< the filter's own sqrt(P(theta', theta')) over that interval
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
        if (k >= kStepAt + 500) {
          result.settled_error += std::abs(estimate + 0.1) / (500.0 * kSeeds);
          result.claimed_stddev += std::sqrt(filter.covariance()(PlanarKalmanFilter::kOmega,
                                                                 PlanarKalmanFilter::kOmega)) /
                                   (500.0 * kSeeds);
        }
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
  const omniflow::OmniKinematics kinematics(0.03, 0.20);  // config/robot.yaml's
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
  // kalman_filter's defaults (PlanarKalmanFilter::ProcessNoise's, which the node's parameter
  // table repeats): k1 = k2 = 30, k3 = 480, 1 rad/s per wheel through eq. 6, visual pose
  // 0.01 m and 0.01 rad; the measurements carry exactly that noise.
  const auto response = fig11_step(PlanarKalmanFilter::ProcessNoise{},
                                   Vector3(1e-4, 1e-4, 1e-4).asDiagonal(), wheel_covariance(1.0));
  INFO("90 % after " << response.time_to_90_s << " s, error after 0.5 s " << response.settled_error
                     << " rad/s, the filter's own standard deviation " << response.claimed_stddev);
  REQUIRE(!std::isnan(response.time_to_90_s));
  CHECK(response.time_to_90_s < 0.3);  // the paper's "about 0.3 s", and sooner
  // Settled, the rate is no noisier than the filter says (E|e| = sigma sqrt(2 / pi) for
  // Gaussian e). Less noisy, since this truth's rate holds still where eq. 9 lets it wander:
  // measured 0.025 rad/s against a claimed 0.041 (0.033 as E|e|).
  const double claimed = response.claimed_stddev * std::sqrt(2.0 / std::numbers::pi);
  CHECK(response.settled_error < 1.1 * claimed);
  CHECK(response.settled_error < 0.05);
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
  double worst = 0.0, largest_step = 0.0;
  double previous = start[PlanarKalmanFilter::kTheta];
  int crossings = 0;  // of the truth through +-pi: the case under test must happen
  for (int k = 1; k < 10000; ++k) {
    const double truth_before = spinning.state()[PlanarKalmanFilter::kTheta];
    spinning.step(kDt, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0});
    filter.predict(kDt);
    filter.update_velocity(velocity_of(spinning.state()), velocity_covariance());
    if (camera_frame(k)) {
      Vector3 measured = pose_of(spinning.state()) + spinning.noise(kPoseCovariance);
      measured[2] = omniflow::wrap_angle(measured[2]);
      filter.update_pose(measured, kPoseCovariance);
    }
    crossings += spinning.state()[PlanarKalmanFilter::kTheta] < truth_before ? 1 : 0;
    const double theta = filter.state()[PlanarKalmanFilter::kTheta];
    // From one tick to the next the estimate moves by omega dt and a pose's correction; an
    // innovation taken the long way round the circle would turn it by radians.
    largest_step = std::max(largest_step, std::abs(omniflow::wrap_angle(theta - previous)));
    previous = theta;
    worst = std::max(
        worst,
        std::abs(omniflow::wrap_angle(theta - spinning.state()[PlanarKalmanFilter::kTheta])));
  }
  CHECK(crossings >= 2);
  CHECK(worst < 0.05);
  CHECK(largest_step < 0.01);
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

TEST_CASE("the covariance stays positive definite over a long run at 1 kHz") {
  PlanarKalmanFilter filter(kNoise, std::numeric_limits<double>::infinity());
  filter.reset(State::Zero(), Covariance::Identity());
  const Matrix3 tiny = Vector3(1e-12, 1e-12, 1e-12).asDiagonal();  // near-perfect sensor
  for (int k = 0; k < kLongRunSteps; ++k) {
    filter.predict(kDt);
    if (k % 2 == 0) filter.update_velocity({0.1, 0.0, 0.0}, tiny);
    if (k % 17 == 0) filter.update_pose({0.0, 0.0, 0.0}, tiny);
  }
  // The short form (I - K H) P loses positive definiteness here within minutes.
  const Eigen::SelfAdjointEigenSolver<Covariance> eigen(filter.covariance());
  CHECK(eigen.eigenvalues().minCoeff() > 0.0);
  CHECK(filter.state().allFinite());
}

namespace {

/// A robot whose wheels slip: its twist follows a smooth profile (`speed_m_per_s` along a
/// curving path, turning at up to 0.5 rad/s), each wheel's slip s_i is the simulator's
/// Gauss-Markov process, and the encoders read phi'_i = g_i / (1 + s_i) for the ground speed
/// g_i of eq. 6, plus white noise.
class SlippingRobot {
 public:
  SlippingRobot(double speed_m_per_s, double slip_stddev, double wheel_stddev, std::uint64_t seed)
      : speed_(speed_m_per_s),
        slip_stddev_(slip_stddev),
        wheel_stddev_(wheel_stddev),
        random_(seed) {
    for (double& s : slip_)
      s = slip_stddev_ * normal_(random_);
  }
  void step(double dt, double t) {
    const double keep = std::exp(-dt / 0.5);
    for (double& s : slip_)
      s = s * keep + slip_stddev_ * std::sqrt(1.0 - keep * keep) * normal_(random_);
    const omniflow::BodyTwist body{speed_ * std::cos(0.3 * t), speed_ * std::sin(0.3 * t),
                                   0.5 * std::sin(0.4 * t)};
    const auto ground = kinematics_.wheel_speeds(body);
    for (std::size_t i = 0; i < 3; ++i)
      encoders_[i] = ground[i] / (1.0 + slip_[i]) + wheel_stddev_ * normal_(random_);
    const double heading = pose_[2] + 0.5 * body.omega_rad_per_s * dt;
    const omniflow::PlanarVector world =
        omniflow::world_from_robot(heading, {body.vx_m_per_s, body.vz_m_per_s});
    pose_[0] += world.x * dt;
    pose_[1] += world.z * dt;
    pose_[2] = omniflow::wrap_angle(pose_[2] + body.omega_rad_per_s * dt);
  }
  const Vector3& pose() const { return pose_; }
  const omniflow::WheelVector& encoders() const { return encoders_; }
  const omniflow::OmniKinematics& kinematics() const { return kinematics_; }
  double normal() { return normal_(random_); }

 private:
  omniflow::OmniKinematics kinematics_{0.03, 0.20};  // config/robot.yaml's
  double speed_, slip_stddev_, wheel_stddev_;
  std::mt19937_64 random_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::array<double, 3> slip_{};
  omniflow::WheelVector encoders_{};
  Vector3 pose_ = Vector3::Zero();
};

struct PoseStatistics {
  double mean_nis = 0.0;
  double rejected_share = 0.0;
};

/// Drives the filter with a slipping robot's encoders at 1 kHz and 1 cm / 0.01 rad poses at
/// 60 Hz; the NIS of the poses, over `seeds` runs of 20 s.
PoseStatistics slipping_run(double speed, double true_slip, double modelled_slip, int seeds) {
  constexpr double kWheelStddev = 1.0;  // rad/s, white, per encoder sample
#ifdef OMNIFLOW_SANITIZE_BUILD
  constexpr int kSteps = 5'000;
#else
  constexpr int kSteps = 20'000;
#endif
  const double gate = omniflow::estimation::chi_square_quantile(0.999, 3);
  double nis_sum = 0.0;
  std::uint64_t poses = 0, rejected = 0;
  for (int seed = 0; seed < seeds; ++seed) {
    SlippingRobot robot(speed, true_slip, kWheelStddev, 900 + static_cast<std::uint64_t>(seed));
    PlanarKalmanFilter::ProcessNoise noise;  // the node's defaults, with the slip modelled
    noise.slip_stddev = modelled_slip;
    noise.slip_correlation_time_s = 0.5;
    PlanarKalmanFilter filter(noise, gate);
    Covariance prior = Covariance::Zero();
    prior.diagonal() << 1e-4, 1.0, 1e-4, 1.0, 1e-4, 1.0, modelled_slip * modelled_slip,
        modelled_slip * modelled_slip, modelled_slip * modelled_slip;
    filter.reset(State::Zero(), prior);
    for (int k = 1; k <= kSteps; ++k) {
      robot.step(kDt, k * kDt);
      filter.predict(kDt);
      filter.update_wheels(robot.kinematics(), robot.encoders(), kWheelStddev * kWheelStddev);
      if (camera_frame(k)) {
        Vector3 measured =
            robot.pose() + 0.01 * Vector3(robot.normal(), robot.normal(), robot.normal());
        measured[2] = omniflow::wrap_angle(measured[2]);
        const auto result = filter.update_pose(measured, kPoseCovariance);
        if (k > 1000) {  // after a second, once the prior on the speed has gone
          nis_sum += filter.last_nis();
          ++poses;
          rejected += result == PlanarKalmanFilter::Update::kRejected ? 1 : 0;
        }
      }
    }
  }
  return {nis_sum / static_cast<double>(poses),
          static_cast<double>(rejected) / static_cast<double>(poses)};
}

}  // namespace

TEST_CASE("with slip states the visual poses' NIS is chi-square(3) at every speed and slip") {
  // The simulator offers slip up to 100 %; warehouse floors give a few percent, a wet patch
  // tens. Speeds: the tour's default and the wheels' limit.
  for (const double speed : {0.3, 1.1547}) {
    for (const double slip : {0.0, 0.02, 0.1, 0.2}) {
      const auto statistics = slipping_run(speed, slip, std::max(slip, 1e-3), 5);
      INFO("speed " << speed << " m/s, slip " << slip << ": mean NIS " << statistics.mean_nis
                    << ", " << 100 * statistics.rejected_share << " % rejected");
      // At 20 % the slip enters through 1 / (1 + s) too unevenly for one linearisation where it
      // is poorly seen (slow wheels): measured 3.37 at 0.3 m/s, 3.02 at the limit.
      CHECK(statistics.mean_nis == Approx(3.0).margin(slip > 0.1 ? 0.5 : 0.25));
      CHECK(statistics.rejected_share < 0.005);  // nominal 0.1 %
    }
  }
}

TEST_CASE("without slip states, slip that the wheels cannot see inflates the poses' NIS") {
  // The paper's six states at the wheels' limit on 10 % slip: the poses disagree with the
  // wheels by more than either's noise, and the gate rejects far beyond its nominal 0.1 %.
  const auto paper = slipping_run(1.1547, 0.1, 0.0, 3);
  INFO("mean NIS " << paper.mean_nis << ", " << 100 * paper.rejected_share << " % rejected");
  CHECK(paper.mean_nis > 5.0);
  CHECK(paper.rejected_share > 0.01);
}

TEST_CASE("the covariance and state match a plain dense Kalman filter in long double") {
  // The filter's predict works on 2x2 blocks and scales the slip rows in place; the reference
  // writes A, R and H out in full (eq. 8, 9, the Gauss-Markov slip) and multiplies them.
  using LongMatrix = Eigen::Matrix<long double, 9, 9>;
  using LongVector = Eigen::Matrix<long double, 9, 1>;
  const PlanarKalmanFilter::ProcessNoise noise{2.0, 3.0, 5.0, 0.05, 0.5};
  PlanarKalmanFilter filter(noise, std::numeric_limits<double>::infinity());
  Covariance prior = Covariance::Zero();
  prior.diagonal() << 1e-4, 0.1, 1e-4, 0.1, 1e-4, 0.1, 0.0025, 0.0025, 0.0025;
  filter.reset(State::Zero(), prior);
  LongMatrix a = LongMatrix::Identity(), r = LongMatrix::Zero();
  const long double dt = kDt;
  const std::array<long double, 3> k{2.0L, 3.0L, 5.0L};
  for (int axis = 0; axis < 3; ++axis) {
    const int p = 2 * axis;
    a(p, p + 1) = dt;
    r(p, p) = k[static_cast<std::size_t>(axis)] * dt * dt * dt * dt / 4;
    r(p, p + 1) = r(p + 1, p) = k[static_cast<std::size_t>(axis)] * dt * dt * dt / 2;
    r(p + 1, p + 1) = k[static_cast<std::size_t>(axis)] * dt * dt;
  }
  const long double keep = std::exp(-dt / 0.5L);
  for (int i = 6; i < 9; ++i) {
    a(i, i) = keep;
    r(i, i) = 0.05L * 0.05L * (1 - keep * keep);
  }
  LongMatrix p = prior.cast<long double>();
  LongVector x = LongVector::Zero();
  auto reference_update = [&](const Eigen::Matrix<long double, 3, 9>& h,
                              const Eigen::Matrix<long double, 3, 1>& innovation,
                              const Eigen::Matrix<long double, 3, 3>& q) {
    const Eigen::Matrix<long double, 3, 3> s = h * p * h.transpose() + q;
    const Eigen::Matrix<long double, 9, 3> gain = p * h.transpose() * s.inverse();
    x += gain * innovation;
    const LongMatrix i_kh = LongMatrix::Identity() - gain * h;
    p = i_kh * p * i_kh.transpose() + gain * q * gain.transpose();
  };
  std::mt19937_64 random(3);
  std::normal_distribution<double> normal;
  const Matrix3 wheel_q = velocity_covariance();
  for (int step = 1; step <= 3000; ++step) {
    filter.predict(kDt);
    x = a * x;
    p = a * p * a.transpose() + r;
    // A velocity update whose slip columns change every step, as the wheels' speeds do.
    const Vector3 measured(0.5 + 0.01 * normal(random), 0.1 * normal(random), 0.2);
    Matrix3 sensitivity;
    sensitivity << -1.0, 0.3 * std::sin(step * 0.01), 0.2, 0.1, -0.8, 0.4, 0.5, 0.5,
        -0.5 - 0.1 * std::cos(step * 0.02);
    PlanarKalmanFilter::Jacobian h = PlanarKalmanFilter::Jacobian::Zero();
    h(0, 1) = h(1, 3) = h(2, 5) = 1;
    h.block<3, 3>(0, 6) = sensitivity;
    const Vector3 innovation = measured - h * filter.state();
    filter.update_linearised(innovation, h, wheel_q, false);
    const Eigen::Matrix<long double, 3, 9> long_h = h.cast<long double>();
    reference_update(long_h, measured.cast<long double>() - long_h * x,
                     wheel_q.cast<long double>());
    if (camera_frame(step)) {
      const Vector3 pose(0.5 * step * kDt + 0.01 * normal(random), 0.01 * normal(random),
                         0.2 * step * kDt);
      filter.update_pose(pose, kPoseCovariance);
      Eigen::Matrix<long double, 3, 9> hp = Eigen::Matrix<long double, 3, 9>::Zero();
      hp(0, 0) = hp(1, 2) = hp(2, 4) = 1;
      reference_update(hp, pose.cast<long double>() - hp * x, kPoseCovariance.cast<long double>());
    }
  }
  const LongMatrix difference = filter.covariance().cast<long double>() - p;
  const long double relative = difference.norm() / p.norm();
  const long double state_error = (filter.state().cast<long double>() - x).norm();
  INFO("relative covariance difference " << static_cast<double>(relative) << ", state "
                                         << static_cast<double>(state_error));
  CHECK(relative < 1e-9);
  CHECK(state_error < 1e-9);
  // The slip states took part: they are correlated with the velocities.
  CHECK(std::abs(p(1, 6)) > 1e-6);
}
