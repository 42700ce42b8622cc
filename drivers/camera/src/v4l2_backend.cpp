// The V4L2 capture backend: OpenCV's VideoCapture on the V4L2 backend, in a library of its own
// that open_v4l2_camera() loads when a graph starts a camera (see v4l2_camera.cpp for why).
#include <linux/videodev2.h>
#include <time.h>

#include <cmath>
#include <memory>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "v4l2_backend.hpp"

namespace {
using namespace omniflow::drivers;

CaptureThread::Grab open_capture(const V4l2Settings& settings) {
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

}  // namespace

extern "C" __attribute__((visibility("default"))) bool omniflow_v4l2_open(
    const V4l2Settings& settings, CaptureThread::Grab& grab, std::string& error) {
  try {
    grab = open_capture(settings);
    return true;
  } catch (const std::exception& e) {
    error = e.what();
    return false;
  }
}
