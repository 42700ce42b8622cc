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

#include <dlfcn.h>

#include <filesystem>
#include <vector>

#include <fmt/format.h>

#include "v4l2_backend.hpp"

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
  // OpenCV's videoio pulls in some 250 libraries (FFmpeg, GStreamer...). Linked into the
  // plugin, they would load with every `omniflow check`, since plugin discovery opens every
  // plugin; so they live in a backend opened here, by the graphs that use a camera.
  Dl_info self{};
  ::dladdr(reinterpret_cast<void*>(&open_v4l2_camera), &self);
  const std::filesystem::path here =
      self.dli_fname ? std::filesystem::path(self.dli_fname).parent_path() : ".";
  std::vector<std::filesystem::path> candidates{
      here.parent_path() / "backends" / kBackendFile,
      std::filesystem::path(OMNIFLOW_BACKEND_BUILD_DIR) / kBackendFile};
  std::string errors;
  for (const auto& candidate : candidates) {
    void* library = ::dlopen(candidate.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (library == nullptr) {
      errors += fmt::format("\n  {}: {}", candidate.string(), ::dlerror());
      continue;
    }
    auto open = reinterpret_cast<OpenBackendFn>(::dlsym(library, kBackendSymbol));
    if (open == nullptr) {
      errors += fmt::format("\n  {}: no {} in it", candidate.string(), kBackendSymbol);
      continue;
    }
    CaptureThread::Grab grab;
    std::string error;
    if (!open(settings, grab, error)) throw std::runtime_error(error);
    return grab;  // the backend stays loaded for the life of the process
  }
  throw std::runtime_error("cannot load the V4L2 capture backend (built with the drivers):" +
                           errors);
}

}  // namespace omniflow::drivers
