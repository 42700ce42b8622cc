// Test fixture: reports where the image it read lives, to prove no copy was made.
#include <cstdint>

#include "omniflow/plugin.hpp"

namespace {
using omniflow::PortDirection;

constexpr omniflow::PortDecl kPorts[] = {
    {"image", PortDirection::kInput, omniflow::Image::kTypeName, true, "Image to inspect"},
    {"address", PortDirection::kOutput, omniflow::Scalar::kTypeName, false,
     "Address of the pixel buffer"},
    {"frame_index", PortDirection::kOutput, omniflow::Scalar::kTypeName, false,
     "header.sequence_number of the image"},
};

class ImageProbe final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    image_ = context.input<omniflow::Image>("image");
    address_ = context.output<omniflow::Scalar>("address");
    frame_ = context.output<omniflow::Scalar>("frame_index");
    return omniflow::Status::ok();
  }
  omniflow::Status tick(const omniflow::TickContext& context) override {
    const omniflow::Image* image = image_.get();
    if (image == nullptr) return omniflow::Status::ok();
    address_.write() = {{context.time_ns, 0, omniflow::Frame::kUnspecified},
                        static_cast<double>(reinterpret_cast<std::uintptr_t>(image->data.data()))};
    frame_.write() = {{context.time_ns, 0, omniflow::Frame::kUnspecified},
                      static_cast<double>(image->header.sequence_number)};
    return omniflow::Status::ok();
  }

 private:
  omniflow::Input<omniflow::Image> image_;
  omniflow::Output<omniflow::Scalar> address_;
  omniflow::Output<omniflow::Scalar> frame_;
};
}  // namespace

OMNIFLOW_PLUGIN(ImageProbe, "image_probe", "1.0.0", "Test fixture: where the image buffer lives",
                std::span<const omniflow::ParamDecl>{}, kPorts)
