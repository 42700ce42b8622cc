// The kalman_filter node: visual pose and wheel encoders in, fused planar state out (README.md).
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "omniflow/omni_geometry_params.hpp"
#include "omniflow/omni_kinematics.hpp"
#include "omniflow/plugin.hpp"
#include "planar_kalman_filter.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
using omniflow::estimation::PlanarKalmanFilter;

constexpr omniflow::ParamDecl kOwnParams[] = {
    {"k1", ParamType::kDouble, "m^2/s^4", "30.0", 0.0, 1e6, nullptr,
     "Eq. 9: variance of x'' per predict step (README: from the acceleration limit)"},
    {"k2", ParamType::kDouble, "m^2/s^4", "30.0", 0.0, 1e6, nullptr,
     "Eq. 9: variance of z'' per predict step"},
    {"k3", ParamType::kDouble, "rad^2/s^4", "480.0", 0.0, 1e6, nullptr,
     "Eq. 9: variance of theta'' per predict step (the paper's Fig. 11 uses 0.1^2)"},
    {"pose_stddev_m", ParamType::kDouble, "m", "0.01", 1e-9, 100.0, nullptr,
     "Eq. 10: standard deviation of the visual x and z"},
    {"pose_stddev_rad", ParamType::kDouble, "rad", "0.01", 1e-9, 10.0, nullptr,
     "Eq. 10: standard deviation of the visual theta"},
    {"wheel_speed_stddev_rad_per_s", ParamType::kDouble, "rad/s", "1.0", 1e-9, 100.0, nullptr,
     "White-noise equivalent of each encoder speed's error at the update rate that does not "
     "grow with speed (quantisation, motor ripple); carried through eq. 6"},
    {"slip_stddev", ParamType::kDouble, "", "0.0", 0.0, 1.0, nullptr,
     "Wheel slip relative to the wheel's speed, stationary standard deviation: each wheel's "
     "slip is a state that the visual poses estimate (0: none, the paper's six states)"},
    {"slip_correlation_time_s", ParamType::kDouble, "s", "0.5", 1e-6, 1e6, nullptr,
     "How long slip stays correlated: the time constant of its Gauss-Markov model"},
    {"nis_gate_probability", ParamType::kDouble, "", "0.999", 0.5, 1.0, nullptr,
     "Visual poses whose NIS exceeds this chi-square(3) quantile are rejected (1 disables)"},
    {"reinitialise_after_rejections", ParamType::kInt, "", "30", 1, 1e9, nullptr,
     "After this many visual poses in a row fail the gate, the filter restarts from the next"},
    {"initial_speed_stddev_m_per_s", ParamType::kDouble, "m/s", "0.1", 1e-9, 100.0, nullptr,
     "Prior on x' and z' when the first pose initialises the filter"},
    {"initial_rate_stddev_rad_per_s", ParamType::kDouble, "rad/s", "0.1", 1e-9, 100.0, nullptr,
     "Prior on theta' when the first pose initialises the filter"},
    {"start_at_initial_pose", ParamType::kBool, "", "false", 0, 0, nullptr,
     "Start at initial_x_m, initial_z_m, initial_theta_rad (a known dock) at the first tick, "
     "instead of waiting for the first visual pose"},
    {"initial_x_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr,
     "The known start, world frame (start_at_initial_pose)"},
    {"initial_z_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr, "The known start"},
    {"initial_theta_rad", ParamType::kDouble, "rad", "0", -10, 10, nullptr, "The known start"},
    {"initial_pose_stddev_m", ParamType::kDouble, "m", "0.01", 1e-9, 100.0, nullptr,
     "Standard deviation of the known start's x and z (its theta: pose_stddev_rad)"},
    {"max_pose_delay_s", ParamType::kDouble, "s", "0.1", 0.0, 10.0, nullptr,
     "Visual poses stamped up to this long ago are fused at their stamp (the state is rolled "
     "back and the encoders replayed); older ones are dropped and counted"},
};
constexpr auto kParams = omniflow::join_params(kOwnParams, omniflow::kOmniGeometryParams);

constexpr omniflow::PortDecl kPorts[] = {
    {"pose", PortDirection::kInput, omniflow::PlanarPose::kTypeName, false,
     "Visual pose (x, z, theta), world frame, at camera rate"},
    {"wheel_speeds", PortDirection::kInput, omniflow::WheelSpeeds::kTypeName, false,
     "Encoder wheel speeds, at encoder rate"},
    {"state", PortDirection::kOutput, omniflow::FilterState::kTypeName, false,
     "[x, x', z, z', theta, theta'] and covariance, world frame"},
    {"estimate", PortDirection::kOutput, omniflow::PlanarPose::kTypeName, false,
     "Filtered pose, world frame"},
};

class KalmanFilterNode final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    if (context.period_ns() <= 0) {
      return omniflow::Status::error("kalman_filter predicts at a fixed rate: give it rate_hz");
    }
    dt_s_ = static_cast<double>(context.period_ns()) * 1e-9;
    const double probability = p.get_double("nis_gate_probability");
    const double gate = probability >= 1.0
                            ? std::numeric_limits<double>::infinity()
                            : omniflow::estimation::chi_square_quantile(probability, 3);
    filter_.emplace(
        PlanarKalmanFilter::ProcessNoise{p.get_double("k1"), p.get_double("k2"), p.get_double("k3"),
                                         p.get_double("slip_stddev"),
                                         p.get_double("slip_correlation_time_s")},
        gate);
    kinematics_.emplace(omniflow::omni_kinematics_from(p));
    const double pose_m = p.get_double("pose_stddev_m");
    const double pose_rad = p.get_double("pose_stddev_rad");
    pose_covariance_ =
        PlanarKalmanFilter::Vector3(pose_m * pose_m, pose_m * pose_m, pose_rad * pose_rad)
            .asDiagonal();
    wheel_variance_ = std::pow(p.get_double("wheel_speed_stddev_rad_per_s"), 2);
    slip_variance_ = std::pow(p.get_double("slip_stddev"), 2);
    start_at_initial_pose_ = p.get_bool("start_at_initial_pose");
    initial_pose_ = {p.get_double("initial_x_m"), p.get_double("initial_z_m"),
                     p.get_double("initial_theta_rad")};
    initial_pose_variance_ = std::pow(p.get_double("initial_pose_stddev_m"), 2);
    // One entry per tick over the longest delay, plus the current one. Reserved here: the tick
    // allocates nothing.
    history_.resize(
        static_cast<std::size_t>(std::ceil(p.get_double("max_pose_delay_s") / dt_s_ - 1e-9)) + 1);
    reinitialise_after_ = p.get_int("reinitialise_after_rejections");
    initial_speed_variance_ = std::pow(p.get_double("initial_speed_stddev_m_per_s"), 2);
    initial_rate_variance_ = std::pow(p.get_double("initial_rate_stddev_rad_per_s"), 2);
    pose_in_ = context.input<omniflow::PlanarPose>("pose");
    wheels_in_ = context.input<omniflow::WheelSpeeds>("wheel_speeds");
    state_out_ = context.output<omniflow::FilterState>("state");
    estimate_out_ = context.output<omniflow::PlanarPose>("estimate");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    PlanarKalmanFilter& filter = *filter_;
    const omniflow::PlanarPose* pose = pose_in_.fresh() ? pose_in_.get() : nullptr;
    const omniflow::WheelSpeeds* wheels = wheels_in_.fresh() ? wheels_in_.get() : nullptr;
    if (!initialised_) {
      // Until the first visual pose (or the known start) there is nothing to anchor the
      // position to. A filter whose poses keep failing the gate has lost track (a kidnapped
      // robot, a wrong prior) and starts again the same way, rather than ignoring the camera for
      // ever.
      PlanarKalmanFilter::State s = PlanarKalmanFilter::State::Zero();
      PlanarKalmanFilter::Covariance p = PlanarKalmanFilter::Covariance::Zero();
      if (start_at_initial_pose_ && !started_) {
        s[PlanarKalmanFilter::kX] = initial_pose_[0];
        s[PlanarKalmanFilter::kZ] = initial_pose_[1];
        s[PlanarKalmanFilter::kTheta] = initial_pose_[2];
        p(PlanarKalmanFilter::kX, PlanarKalmanFilter::kX) = initial_pose_variance_;
        p(PlanarKalmanFilter::kZ, PlanarKalmanFilter::kZ) = initial_pose_variance_;
      } else {
        if (pose == nullptr) return omniflow::Status::ok();
        s[PlanarKalmanFilter::kX] = pose->x_m;
        s[PlanarKalmanFilter::kZ] = pose->z_m;
        s[PlanarKalmanFilter::kTheta] = pose->theta_rad;
        p(PlanarKalmanFilter::kX, PlanarKalmanFilter::kX) = pose_covariance_(0, 0);
        p(PlanarKalmanFilter::kZ, PlanarKalmanFilter::kZ) = pose_covariance_(1, 1);
        pose = nullptr;  // used up by the initialisation
      }
      p(PlanarKalmanFilter::kTheta, PlanarKalmanFilter::kTheta) = pose_covariance_(2, 2);
      p(PlanarKalmanFilter::kVx, PlanarKalmanFilter::kVx) = initial_speed_variance_;
      p(PlanarKalmanFilter::kVz, PlanarKalmanFilter::kVz) = initial_speed_variance_;
      p(PlanarKalmanFilter::kOmega, PlanarKalmanFilter::kOmega) = initial_rate_variance_;
      for (int i = PlanarKalmanFilter::kFirstSlip; i < PlanarKalmanFilter::kStates; ++i)
        p(i, i) = slip_variance_;  // unknown: its stationary spread; s = 0
      filter.reset(s, p);
      initialised_ = true;
      started_ = true;
      history_count_ = 0;
    } else {
      filter.predict(dt_s_);
    }
    if (wheels != nullptr) update_from_wheels(*wheels);
    remember(context.time_ns, wheels);
    if (pose != nullptr) fuse_pose(*pose);
    publish(context);
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    fmt::print(
        "kalman_filter: {} pose and {} wheel updates, {} rejected by the NIS gate, {} restarts; "
        "{} poses fused at their stamp in the past, {} too late to fuse\n",
        pose_updates_, wheel_updates_, filter_ ? filter_->rejected() : 0, reinitialisations_,
        delayed_poses_, late_poses_);
    return omniflow::Status::ok();
  }

 private:
  void update_from_wheels(const omniflow::WheelSpeeds& wheels, bool count = true) {
    wheel_updates_ += count ? 1 : 0;
    // Not gated: the encoders are the sensor that sees a real change of speed first, so a
    // gate would reject exactly the accelerations the constant-velocity model did not expect.
    filter_->update_wheels(*kinematics_, wheels.wheel_rad_per_s, wheel_variance_,
                           /*gated=*/false);
  }

  /// The posterior of this tick and the encoder reading it used, for fusing late poses.
  struct HistoryEntry final {
    std::int64_t time_ns = 0;
    PlanarKalmanFilter::State state;
    PlanarKalmanFilter::Covariance covariance;
    bool has_wheels = false;
    omniflow::WheelSpeeds wheels;
  };

  void remember(std::int64_t time_ns, const omniflow::WheelSpeeds* wheels) {
    HistoryEntry& entry = history_[history_next_];
    entry.time_ns = time_ns;
    entry.state = filter_->state();
    entry.covariance = filter_->covariance();
    entry.has_wheels = wheels != nullptr;
    if (wheels) entry.wheels = *wheels;
    history_next_ = (history_next_ + 1) % history_.size();
    history_count_ = std::min(history_count_ + 1, history_.size());
  }

  HistoryEntry& history_back(std::size_t age) {  // 0: this tick
    return history_[(history_next_ + history_.size() - 1 - age) % history_.size()];
  }

  // A visual pose describes the instant its image was taken, a camera frame and VO's deadline
  // before it arrives: fusing it as if it were current would pull the estimate back along the
  // path by the distance driven meanwhile. It is fused at the tick of its stamp, and the
  // encoder updates since are replayed on top.
  void fuse_pose(const omniflow::PlanarPose& pose) {
    std::size_t age = 0;
    while (age < history_count_ && history_back(age).time_ns > pose.header.stamp_ns)
      ++age;
    if (age == history_count_) {
      ++late_poses_;  // older than the history (or than the filter's start)
      return;
    }
    if (age > 0) {
      ++delayed_poses_;
      const HistoryEntry& then = history_back(age);
      filter_->reset(then.state, then.covariance);
    }
    ++pose_updates_;
    const auto result =
        filter_->update_pose({pose.x_m, pose.z_m, pose.theta_rad}, pose_covariance_);
    consecutive_rejections_ =
        result == PlanarKalmanFilter::Update::kRejected ? consecutive_rejections_ + 1 : 0;
    HistoryEntry& fused = history_back(age);
    fused.state = filter_->state();
    fused.covariance = filter_->covariance();
    for (std::size_t later = age; later-- > 0;) {
      HistoryEntry& entry = history_back(later);
      filter_->predict(dt_s_);
      if (entry.has_wheels) update_from_wheels(entry.wheels, /*count=*/false);
      entry.state = filter_->state();
      entry.covariance = filter_->covariance();
    }
    if (consecutive_rejections_ >= reinitialise_after_) {
      initialised_ = false;
      consecutive_rejections_ = 0;
      ++reinitialisations_;
    }
  }

  void publish(const omniflow::TickContext& context) {
    const auto& s = filter_->state();
    const auto& p = filter_->covariance();
    const auto sequence = static_cast<std::uint32_t>(context.release_index);
    omniflow::FilterState& state = state_out_.write();
    state.header = {context.time_ns, sequence, omniflow::Frame::kWorld};
    for (int i = 0; i < 6; ++i) {
      state.state[static_cast<std::size_t>(i)] = s[i];
      for (int j = 0; j < 6; ++j)
        state.covariance[static_cast<std::size_t>(6 * i + j)] = p(i, j);
    }
    omniflow::PlanarPose& estimate = estimate_out_.write();
    estimate.header = state.header;
    estimate.x_m = s[PlanarKalmanFilter::kX];
    estimate.z_m = s[PlanarKalmanFilter::kZ];
    estimate.theta_rad = s[PlanarKalmanFilter::kTheta];
  }

  std::optional<PlanarKalmanFilter> filter_;
  std::optional<omniflow::OmniKinematics> kinematics_;
  double dt_s_ = 0.0;
  PlanarKalmanFilter::Matrix3 pose_covariance_ = PlanarKalmanFilter::Matrix3::Identity();
  double wheel_variance_ = 1.0;
  double slip_variance_ = 0.0;
  double initial_speed_variance_ = 0.0;
  double initial_rate_variance_ = 0.0;
  bool initialised_ = false;
  bool started_ = false;
  bool start_at_initial_pose_ = false;
  std::array<double, 3> initial_pose_{};
  double initial_pose_variance_ = 0.0;
  std::vector<HistoryEntry> history_;
  std::size_t history_next_ = 0, history_count_ = 0;
  std::uint64_t delayed_poses_ = 0, late_poses_ = 0;
  std::int64_t reinitialise_after_ = 30;
  std::int64_t consecutive_rejections_ = 0;
  std::uint64_t reinitialisations_ = 0;
  std::uint64_t pose_updates_ = 0;
  std::uint64_t wheel_updates_ = 0;
  omniflow::Input<omniflow::PlanarPose> pose_in_;
  omniflow::Input<omniflow::WheelSpeeds> wheels_in_;
  omniflow::Output<omniflow::FilterState> state_out_;
  omniflow::Output<omniflow::PlanarPose> estimate_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(KalmanFilterNode, "kalman_filter", "0.1.0",
                "Linear Kalman filter (Algorithm 2) fusing visual pose and wheel encoders", kParams,
                kPorts)
