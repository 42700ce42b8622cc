// Plays a recorded image sequence (TUM RGB-D, EuRoC, KITTI) as a camera: Mono8, undistorted to
// the calibration's pinhole K, at the sequence's own timestamps or at the node's rate, with the
// sequence's ground truth on its own port. A reader thread loads and undistorts frames ahead of
// the graph; the tick hands the ready buffer to the output slot by swapping vectors, so a frame
// is never copied on the tick.
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "omniflow/drivers/camera_calibration.hpp"
#include "omniflow/plugin.hpp"
#include "sequence_index.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
namespace sequence = omniflow::sequence;

constexpr omniflow::ParamDecl kParams[] = {
    {"path", ParamType::kDirectory, "", nullptr, 0, 0, nullptr, "The sequence's folder"},
    {"format", ParamType::kString, "", "auto", 0, 0, "auto|tum|euroc|kitti",
     "Layout of the folder; auto detects it from the index file present"},
    {"calibration", ParamType::kPath, "", nullptr, 0, 0, nullptr,
     "Camera calibration (ROS camera_info YAML, config/cameras/)"},
    {"timing", ParamType::kString, "", "sequence", 0, 0, "sequence|rate",
     "sequence: frame k at the first release at or after its own timestamp (minus the first "
     "frame's); rate: one frame per release"},
    {"loop", ParamType::kBool, "", "false", 0, 0, nullptr,
     "Start again after the last frame instead of ending the run"},
    {"max_frames", ParamType::kInt, "", "0", 0, 1e9, nullptr,
     "Stop after this many frames (0: the whole sequence)"},
    {"read_ahead_frames", ParamType::kInt, "", "8", 2, 256, nullptr,
     "Frames loaded and undistorted ahead of the graph"},
    {"ground_truth_tolerance_s", ParamType::kDouble, "s", "0.02", 0, 1, nullptr,
     "Largest time from an image to the ground-truth samples it is interpolated between"},
    {"camera_id", ParamType::kInt, "", "0", 0, 65535, nullptr, "Id written into every image"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"image", PortDirection::kOutput, omniflow::Image::kTypeName, false,
     "Mono8, undistorted, with the pinhole intrinsics it now has; stamp: the frame's own time "
     "from the first frame"},
    {"ground_truth", PortDirection::kOutput, omniflow::Pose3::kTypeName, false,
     "The camera's pose in the sequence's world frame, with each frame that has one"},
};

/// One frame loaded ahead: the undistorted pixels, or why it could not be loaded.
struct ReadySlot {
  std::vector<std::uint8_t> pixels;
  std::size_t frame = 0;
  std::string error;
};

class CameraSequence final : public omniflow::Node {
 public:
  ~CameraSequence() override { stop_reader(); }

  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    try {
      const std::string root = p.get_path("path");
      const std::string format_name = p.get_string("format");
      const auto format = format_name == "auto" ? sequence::detect_format(root)
                                                : *sequence::parse_format(format_name);
      sequence_ = sequence::open_sequence(root, format, p.get_double("ground_truth_tolerance_s"));
      calibration_ = omniflow::drivers::load_camera_calibration(p.get_path("calibration"));
      undistorter_.emplace(calibration_);
    } catch (const std::exception& e) {
      return omniflow::Status::error(e.what());
    }
    const auto max_frames = static_cast<std::size_t>(p.get_int("max_frames"));
    if (max_frames > 0 && max_frames < sequence_.frames.size()) sequence_.frames.resize(max_frames);
    follow_timestamps_ = p.get_string("timing") == "sequence";
    loop_ = p.get_bool("loop");
    camera_id_ = static_cast<std::uint32_t>(p.get_int("camera_id"));
    ring_.resize(static_cast<std::size_t>(p.get_int("read_ahead_frames")));
    for (auto& slot : ring_)
      slot.pixels.reserve(static_cast<std::size_t>(calibration_.width_px) * calibration_.height_px);

    if (context.period_ns() <= 0) {
      return omniflow::Status::error("camera_sequence needs a rate_hz (it is a source)");
    }
    if (follow_timestamps_) {
      for (std::size_t k = 1; k < sequence_.frames.size(); ++k) {
        const std::int64_t gap =
            sequence_.frames[k].timestamp_ns - sequence_.frames[k - 1].timestamp_ns;
        if (gap < context.period_ns()) {
          return omniflow::Status::error(fmt::format(
              "{}: frames {} and {} are {:.4f} s apart, less than the node's period ({:.4f} s): "
              "raise rate_hz to at least {:.0f} to follow the sequence's timestamps, or use "
              "timing: rate",
              sequence_.frames[k].index_location, k - 1, k, static_cast<double>(gap) * 1e-9,
              static_cast<double>(context.period_ns()) * 1e-9, 1e9 / static_cast<double>(gap)));
        }
      }
    }
    // The first image is read now, so a size that differs from the calibration fails before
    // anything runs rather than at the first tick.
    if (const std::string error = load(0, ring_[0]); !error.empty()) {
      return omniflow::Status::error(error);
    }
    image_out_ = context.output<omniflow::Image>("image");
    truth_out_ = context.output<omniflow::Pose3>("ground_truth");
    return omniflow::Status::ok();
  }

  omniflow::Status start() override {
    reader_ = std::jthread([this](std::stop_token stop) { read_ahead(stop); });
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    const std::size_t count = sequence_.frames.size();
    if (!loop_ && emitted_ == count) {
      return omniflow::Status::finished(fmt::format("end of sequence after {} frames", count));
    }
    const std::size_t frame = emitted_ % count;
    const std::int64_t lap = static_cast<std::int64_t>(emitted_ / count) * lap_ns();
    const std::int64_t due_ns =
        sequence_.frames[frame].timestamp_ns - sequence_.frames[0].timestamp_ns + lap;
    if (follow_timestamps_ && context.time_ns < due_ns) return omniflow::Status::ok();

    // Wait for the reader only when the disk is behind the graph: in simulated time the frame
    // must come whatever the wall clock says. Counted, and reported at stop.
    std::uint64_t produced = produced_.load(std::memory_order_acquire);
    if (produced == emitted_) {
      ++stalls_;
      while ((produced = produced_.load(std::memory_order_acquire)) == emitted_)
        produced_.wait(produced, std::memory_order_acquire);
    }
    ReadySlot& slot = ring_[emitted_ % ring_.size()];
    if (!slot.error.empty()) return omniflow::Status::error(slot.error);

    omniflow::Image& image = image_out_.write();
    image.header = {follow_timestamps_ ? due_ns : context.time_ns,
                    static_cast<std::uint32_t>(emitted_), omniflow::Frame::kCamera};
    image.camera_id = camera_id_;
    image.width_px = static_cast<std::uint32_t>(calibration_.width_px);
    image.height_px = static_cast<std::uint32_t>(calibration_.height_px);
    image.stride_bytes = image.width_px;
    image.format = omniflow::PixelFormat::kMono8;
    image.intrinsics = calibration_.undistorted_intrinsics();
    image.data.swap(slot.pixels);  // the slot takes the output's old buffer to fill next

    if (const auto& truth = sequence_.frames[frame].ground_truth; truth && truth_out_) {
      omniflow::Pose3& pose = truth_out_.write();
      pose.header = image.header;
      pose.header.frame = omniflow::Frame::kWorld;
      pose.child_frame = omniflow::Frame::kCamera;
      pose.position_m = truth->position_m;
      pose.orientation_wxyz = truth->orientation_wxyz;
    }
    ++emitted_;
    consumed_.store(emitted_, std::memory_order_release);
    consumed_.notify_one();
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    stop_reader();
    fmt::print("camera_sequence: {} frames of {} ({}){}\n", emitted_, sequence_.root.string(),
               sequence::to_string(sequence_.format),
               stalls_ == 0 ? std::string()
                            : fmt::format("; the graph waited for the disk at {} of them "
                                          "(simulated time runs as fast as frames load)",
                                          stalls_));
    return omniflow::Status::ok();
  }

 private:
  /// A loop's length: the last frame's time plus one mean frame interval.
  std::int64_t lap_ns() const {
    const auto& frames = sequence_.frames;
    const std::int64_t span = frames.back().timestamp_ns - frames.front().timestamp_ns;
    const auto n = static_cast<std::int64_t>(frames.size());
    return n > 1 ? span + span / (n - 1) : 1'000'000'000;
  }

  /// Reads and undistorts frame `frame` into `slot`; returns the error, or "".
  std::string load(std::size_t frame, ReadySlot& slot) const {
    const sequence::SequenceFrame& entry = sequence_.frames[frame];
    slot.frame = frame;
    slot.error.clear();
    std::error_code error;
    if (!std::filesystem::is_regular_file(entry.image, error)) {
      return slot.error =
                 fmt::format("{}: frame {}: cannot read {} ({})", entry.index_location, frame,
                             entry.image.string(),
                             std::filesystem::exists(entry.image, error) ? "not a regular file"
                                                                         : "no such file");
    }
    const cv::Mat raw = cv::imread(entry.image.string(), cv::IMREAD_GRAYSCALE);
    if (raw.empty()) {
      return slot.error = fmt::format(
                 "{}: frame {}: cannot read {} (not an image OpenCV can "
                 "decode, or permission denied)",
                 entry.index_location, frame, entry.image.string());
    }
    if (raw.cols != calibration_.width_px || raw.rows != calibration_.height_px) {
      return slot.error =
                 fmt::format("{}: is {}x{}, but the calibration ({}) is for {}x{} images",
                             entry.image.string(), raw.cols, raw.rows,
                             calibration_.camera_name.empty() ? "camera" : calibration_.camera_name,
                             calibration_.width_px, calibration_.height_px);
    }
    slot.pixels.resize(static_cast<std::size_t>(raw.cols) * raw.rows);
    cv::Mat target(raw.rows, raw.cols, CV_8UC1, slot.pixels.data());
    undistorter_->apply(raw, target);
    return {};
  }

  void read_ahead(const std::stop_token& stop) {
    const std::size_t count = sequence_.frames.size();
    const std::size_t total = loop_ ? SIZE_MAX : count;
    // Frame 0 was loaded in configure().
    produced_.store(1, std::memory_order_release);
    produced_.notify_one();
    for (std::uint64_t next = 1; next < total && !stop.stop_requested(); ++next) {
      std::uint64_t consumed = consumed_.load(std::memory_order_acquire);
      while (next - consumed >= ring_.size()) {
        if (stop.stop_requested()) return;
        consumed_.wait(consumed, std::memory_order_acquire);
        consumed = consumed_.load(std::memory_order_acquire);
      }
      ReadySlot& slot = ring_[next % ring_.size()];
      load(next % count, slot);
      produced_.store(next + 1, std::memory_order_release);
      produced_.notify_one();
      if (!slot.error.empty()) return;
    }
  }

  void stop_reader() {
    if (!reader_.joinable()) return;
    reader_.request_stop();
    // Wake a reader waiting for ring space: change the value it waits on, then notify.
    consumed_.fetch_add(ring_.size(), std::memory_order_release);
    consumed_.notify_all();
    reader_.join();
  }

  sequence::Sequence sequence_;
  omniflow::drivers::CameraCalibration calibration_;
  std::optional<omniflow::drivers::Undistorter> undistorter_;
  std::vector<ReadySlot> ring_;
  std::atomic<std::uint64_t> produced_{0};  // frames loaded (reader writes)
  std::atomic<std::uint64_t> consumed_{0};  // frames emitted (tick writes)
  std::jthread reader_;
  std::uint64_t emitted_ = 0;
  std::uint64_t stalls_ = 0;
  bool follow_timestamps_ = true;
  bool loop_ = false;
  std::uint32_t camera_id_ = 0;
  omniflow::Output<omniflow::Image> image_out_;
  omniflow::Output<omniflow::Pose3> truth_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(CameraSequence, "camera_sequence", "1.0.0",
                "Recorded image sequence (TUM, EuRoC, KITTI) as a camera, undistorted, with its "
                "ground truth",
                kParams, kPorts)
