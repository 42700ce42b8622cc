#include "omniflow/drivers/v4l2_camera.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <time.h>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace omniflow::drivers {
namespace {

std::uint32_t fourcc(const std::string& code) {
  if (code.size() != 4) throw std::invalid_argument("a pixel format is four characters");
  return v4l2_fourcc(code[0], code[1], code[2], code[3]);
}

/// Closes a file descriptor on every path out of the probe.
struct FileDescriptor final {
  int fd = -1;
  ~FileDescriptor() {
    if (fd >= 0) ::close(fd);
  }
};

}  // namespace

std::string probe_v4l2_device(const std::string& device, const std::string& pixel_format) {
  struct stat info {};
  if (::stat(device.c_str(), &info) != 0) {
    return errno == ENOENT ? fmt::format(
                                 "{}: no such device (is the camera plugged in? `ls "
                                 "/dev/video*` lists the cameras)",
                                 device)
                           : fmt::format("{}: {}", device, std::strerror(errno));
  }
  if (!S_ISCHR(info.st_mode))
    return fmt::format("{}: is not a device (a V4L2 camera is a character device)", device);
  FileDescriptor file{::open(device.c_str(), O_RDWR | O_NONBLOCK)};
  if (file.fd < 0) {
    if (errno == EACCES || errno == EPERM) {
      return fmt::format("{}: permission denied (add the user to the 'video' group)", device);
    }
    if (errno == EBUSY)
      return fmt::format("{}: busy (another program is using the camera)", device);
    return fmt::format("{}: cannot open: {}", device, std::strerror(errno));
  }
  v4l2_capability capability{};
  if (::ioctl(file.fd, VIDIOC_QUERYCAP, &capability) != 0) {
    return fmt::format("{}: not a V4L2 device ({})", device, std::strerror(errno));
  }
  const std::uint32_t caps = (capability.capabilities & V4L2_CAP_DEVICE_CAPS)
                                 ? capability.device_caps
                                 : capability.capabilities;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) {
    return fmt::format("{}: '{}' is a V4L2 device but not a video capture device", device,
                       reinterpret_cast<const char*>(capability.card));
  }
  v4l2_format format{};
  format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (::ioctl(file.fd, VIDIOC_G_FMT, &format) == 0) {
    format.fmt.pix.pixelformat = fourcc(pixel_format);
    if (::ioctl(file.fd, VIDIOC_S_FMT, &format) != 0) {
      if (errno == EBUSY) {
        return fmt::format("{}: busy (another program is streaming from the camera)", device);
      }
    } else if (format.fmt.pix.pixelformat != fourcc(pixel_format)) {
      return fmt::format("{}: the camera refuses pixel format {}", device, pixel_format);
    }
  }
  return {};
}

CaptureThread::CaptureThread(const CapturedFrame& initial, Grab grab)
    : frames_(initial), grab_(std::move(grab)), thread_([this] {
        while (running_.load(std::memory_order_acquire)) {
          CapturedFrame& frame = frames_.back();
          if (!grab_(frame)) {
            failed_.store(true, std::memory_order_release);
            return;
          }
          frames_.publish();
        }
      }) {}

CaptureThread::~CaptureThread() {
  stop();
}

void CaptureThread::stop() {
  running_.store(false, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

CaptureThread::Grab open_v4l2_camera(const V4l2Settings& settings) {
  if (const std::string problem = probe_v4l2_device(settings.device, settings.pixel_format);
      !problem.empty()) {
    throw std::runtime_error(problem);
  }
  auto capture = std::make_shared<cv::VideoCapture>();
  if (!capture->open(settings.device, cv::CAP_V4L2)) {
    throw std::runtime_error(
        fmt::format("{}: OpenCV's V4L2 backend cannot open it", settings.device));
  }
  const std::string& f = settings.pixel_format;
  capture->set(cv::CAP_PROP_FOURCC, cv::VideoWriter::fourcc(f[0], f[1], f[2], f[3]));
  capture->set(cv::CAP_PROP_FRAME_WIDTH, settings.width_px);
  capture->set(cv::CAP_PROP_FRAME_HEIGHT, settings.height_px);
  capture->set(cv::CAP_PROP_FPS, settings.fps);
  // V4L2 exposure_absolute is in units of 100 us; auto exposure is 3 (aperture priority), manual 1.
  if (settings.exposure_s > 0.0) {
    capture->set(cv::CAP_PROP_AUTO_EXPOSURE, 1);
    capture->set(cv::CAP_PROP_EXPOSURE, settings.exposure_s * 1e4);
  } else {
    capture->set(cv::CAP_PROP_AUTO_EXPOSURE, 3);
  }
  if (settings.gain >= 0.0) capture->set(cv::CAP_PROP_GAIN, settings.gain);
  const int width = static_cast<int>(capture->get(cv::CAP_PROP_FRAME_WIDTH));
  const int height = static_cast<int>(capture->get(cv::CAP_PROP_FRAME_HEIGHT));
  const double fps = capture->get(cv::CAP_PROP_FPS);
  if (width != settings.width_px || height != settings.height_px ||
      (fps > 0.0 && std::abs(fps - settings.fps) > 0.5)) {
    throw std::runtime_error(fmt::format(
        "{}: the camera refuses {}x{} at {} fps in {} (it offers {}x{} at {} fps; `v4l2-ctl "
        "--list-formats-ext` lists its modes)",
        settings.device, settings.width_px, settings.height_px, settings.fps, f, width, height,
        fps));
  }
  return [capture, raw = cv::Mat()](CapturedFrame& frame) mutable {
    if (!capture->grab() || !capture->retrieve(raw)) return false;
    // The driver's buffer timestamp (CLOCK_MONOTONIC) in ms, as V4L2 reports it to OpenCV.
    const double stamp_ms = capture->get(cv::CAP_PROP_POS_MSEC);
    timespec now{};
    ::clock_gettime(CLOCK_MONOTONIC, &now);
    frame.capture_monotonic_ns = stamp_ms > 0.0 ? static_cast<std::int64_t>(stamp_ms * 1e6)
                                                : now.tv_sec * 1'000'000'000LL + now.tv_nsec;
    if (raw.channels() == 1) {
      raw.copyTo(frame.grey);
    } else {
      cv::cvtColor(raw, frame.grey, cv::COLOR_BGR2GRAY);
    }
    ++frame.index;
    return true;
  };
}

}  // namespace omniflow::drivers
