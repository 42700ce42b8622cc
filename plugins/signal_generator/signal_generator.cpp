// Seeded test-signal source: sine, square or Gaussian noise on a scalar port.
#include <cmath>
#include <numbers>
#include <random>

#include "omniflow/plugin.hpp"
#include "omniflow/random.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;

constexpr double kUnbounded = 1e308;

constexpr omniflow::ParamDecl kParams[] = {
    {"waveform", ParamType::kString, "", "sine", 0, 0, "sine|square|noise", "Shape of the signal"},
    {"amplitude", ParamType::kDouble, "", "1.0", 0.0, kUnbounded, nullptr,
     "Peak value A (the unit is whatever the consumer expects)"},
    {"frequency_hz", ParamType::kDouble, "Hz", "1.0", 0.0, kUnbounded, nullptr,
     "Frequency f of sine and square"},
    {"offset", ParamType::kDouble, "", "0.0", -kUnbounded, kUnbounded, nullptr,
     "Constant c added to every sample"},
    {"noise_stddev", ParamType::kDouble, "", "0.0", 0.0, kUnbounded, nullptr,
     "Standard deviation sigma of Gaussian noise added to every sample (seeded)"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"value", PortDirection::kOutput, omniflow::Scalar::kTypeName, false,
     "y(t) = c + A w(2 pi f t) + N(0, sigma^2)"},
};

class SignalGenerator final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    const std::string& waveform = p.get_string("waveform");
    shape_ = waveform == "sine"     ? Shape::kSine
             : waveform == "square" ? Shape::kSquare
                                    : Shape::kNoise;
    amplitude_ = p.get_double("amplitude");
    frequency_hz_ = p.get_double("frequency_hz");
    offset_ = p.get_double("offset");
    noise_stddev_ = p.get_double("noise_stddev");
    // mt19937_64's sequence is fixed by the C++ standard, so runs repeat across machines.
    standard_normal_ = omniflow::StandardNormal(context.seed());
    output_ = context.output<omniflow::Scalar>("value");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    const double t = static_cast<double>(context.time_ns) * 1e-9;
    const double phase = 2.0 * std::numbers::pi * frequency_hz_ * t;
    double y = offset_;
    if (shape_ == Shape::kSine) y += amplitude_ * std::sin(phase);
    if (shape_ == Shape::kSquare) y += std::sin(phase) >= 0.0 ? amplitude_ : -amplitude_;
    if (shape_ == Shape::kNoise || noise_stddev_ > 0.0) {
      const double sigma =
          shape_ == Shape::kNoise && noise_stddev_ == 0.0 ? amplitude_ : noise_stddev_;
      y += sigma * standard_normal_();
    }
    auto& message = output_.write();
    message.header = {context.time_ns, static_cast<std::uint32_t>(context.release_index),
                      omniflow::Frame::kUnspecified};
    message.value = y;
    return omniflow::Status::ok();
  }

 private:
  enum class Shape { kSine, kSquare, kNoise };

  Shape shape_ = Shape::kSine;
  double amplitude_ = 1.0;
  double frequency_hz_ = 1.0;
  double offset_ = 0.0;
  double noise_stddev_ = 0.0;
  omniflow::StandardNormal standard_normal_{0};
  omniflow::Output<omniflow::Scalar> output_;
};

}  // namespace

OMNIFLOW_PLUGIN(SignalGenerator, "signal_generator", "1.0.0",
                "Seeded sine, square or Gaussian-noise scalar source", kParams, kPorts)
