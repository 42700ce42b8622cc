// Calibration files, undistortion against OpenCV's own point undistortion, the newest-frame
// hand-off, and the V4L2 error paths that need no camera.
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>
#include <thread>

#include <catch2/catch.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "../src/v4l2_backend.hpp"
#include "omniflow/drivers/camera_calibration.hpp"
#include "omniflow/drivers/latest_value.hpp"
#include "omniflow/drivers/v4l2_camera.hpp"

#include <dlfcn.h>
#include <unistd.h>

namespace {

namespace fs = std::filesystem;
using omniflow::drivers::CameraCalibration;
using omniflow::drivers::DistortionModel;

fs::path config(const std::string& name) {
  return fs::path(OMNIFLOW_SOURCE_DIR) / "config" / "cameras" / name;
}

std::string load_error(const std::string& yaml) {
  // One file per test process, removed however the load ends, so that nothing is left in /tmp
  // and two runs of the suite at once do not write each other's file.
  struct RemovedAtExit final {
    fs::path path;
    ~RemovedAtExit() {
      std::error_code ignored;
      fs::remove(path, ignored);
    }
  };
  const RemovedAtExit file{fs::temp_directory_path() /
                           ("omniflow-test-calibration-" + std::to_string(::getpid()) + ".yaml")};
  std::ofstream(file.path) << yaml;
  try {
    omniflow::drivers::load_camera_calibration(file.path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

const std::string kGood = R"(image_width: 640
image_height: 480
camera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [0.1, -0.2, 0, 0, 0]}
)";

std::string with(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  REQUIRE(at != std::string::npos);
  return text.substr(0, at) + to + text.substr(at + from.size());
}

/// Centroid of the brightest blob's neighbourhood, with sub-pixel precision.
cv::Point2d centroid(const cv::Mat& image) {
  cv::Point peak;
  cv::minMaxLoc(image, nullptr, nullptr, nullptr, &peak);
  double sum = 0.0, sum_u = 0.0, sum_v = 0.0;
  for (int v = std::max(0, peak.y - 8); v <= std::min(image.rows - 1, peak.y + 8); ++v) {
    for (int u = std::max(0, peak.x - 8); u <= std::min(image.cols - 1, peak.x + 8); ++u) {
      const double w = image.at<std::uint8_t>(v, u);
      sum += w;
      sum_u += w * u;
      sum_v += w * v;
    }
  }
  return {sum_u / sum, sum_v / sum};
}

}  // namespace

TEST_CASE("every shipped calibration loads, with the values of its sequence's README") {
  for (const char* name :
       {"tum_fr1.yaml", "euroc_cam0.yaml", "kitti06.yaml", "sim.yaml", "prototype.yaml"}) {
    INFO(name);
    CHECK_NOTHROW(omniflow::drivers::load_camera_calibration(config(name)));
  }
  const CameraCalibration tum = omniflow::drivers::load_camera_calibration(config("tum_fr1.yaml"));
  CHECK(tum.width_px == 640);
  CHECK(tum.camera_matrix(0, 0) == 517.3);
  CHECK(tum.camera_matrix(1, 2) == 255.3);
  CHECK(tum.distortion.size() == 5);
  CHECK(tum.distortion[4] == 1.1633);
  const CameraCalibration prototype =
      omniflow::drivers::load_camera_calibration(config("prototype.yaml"));
  CHECK(prototype.model == DistortionModel::kEquidistant);
  CHECK(prototype.undistorted_intrinsics().fx_px > prototype.camera_matrix(0, 0));
}

TEST_CASE("a broken calibration names the file, the line and the cause") {
  CHECK(load_error(kGood).empty());
  CHECK_THAT(load_error(with(kGood, "image_height: 480\n", "")),
             Catch::Contains("omniflow-test-calibration-") &&
                 Catch::Contains(".yaml:1:1: missing key 'image_height'"));
  CHECK_THAT(load_error(with(kGood, "cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]",
                             "cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0]")),
             Catch::Contains(":3:") && Catch::Contains("says 3x3 but has 8 numbers"));
  CHECK_THAT(load_error(with(kGood, "plumb_bob", "kannala")),
             Catch::Contains(":4:") && Catch::Contains("unknown distortion_model 'kannala'"));
  CHECK_THAT(
      load_error(with(kGood, "distortion_model: plumb_bob", "distortion_model: equidistant")),
      Catch::Contains("equidistant takes 4 coefficients"));
  CHECK_THAT(load_error(with(kGood, "[500, 0, 320, 0, 500, 240, 0, 0, 1]",
                             "[-5, 0, 320, 0, 500, 240, 0, 0, 1]")),
             Catch::Contains("not an intrinsic matrix"));
  CHECK_THAT(load_error(kGood + "rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, "
                                "0, 0, 0.1, 1]}\n"),
             Catch::Contains(":6:") && Catch::Contains("must be the identity"));
  CHECK_THAT(load_error(with(kGood, "image_width: 640", "image_width: 0")),
             Catch::Contains("must be in [1, 16384]"));
  CHECK_THAT(load_error("image_width: [\n"),
             Catch::Contains("omniflow-test-calibration-") && Catch::Contains(".yaml:"));
  CHECK_THROWS_WITH(omniflow::drivers::load_camera_calibration("/nonexistent/cam.yaml"),
                    Catch::Contains("/nonexistent/cam.yaml: no such camera calibration file"));
  // Text after the end of the document (where yaml-cpp's LoadAll would loop) is an error, not
  // ignored.
  CHECK_THAT(
      load_error("  image_width: 640\n , image_height: 480\n"),
      Catch::Contains(":2:2: the camera calibration file holds more than one YAML document"));
  CHECK_THROWS_WITH(omniflow::drivers::load_camera_calibration(fs::temp_directory_path()),
                    Catch::Contains("is a directory"));
}

TEST_CASE("undistortion moves each pixel where OpenCV's undistortPoints says") {
  for (const char* name : {"tum_fr1.yaml", "euroc_cam0.yaml", "prototype.yaml"}) {
    INFO(name);
    CameraCalibration calibration = omniflow::drivers::load_camera_calibration(config(name));
    if (calibration.model == DistortionModel::kEquidistant) {
      calibration.distortion = {0.05, -0.01, 0.002, 0.0};  // make the fisheye terms matter
    }
    const omniflow::drivers::Undistorter undistorter(calibration);
    REQUIRE_FALSE(undistorter.is_identity());
    const cv::Mat camera(calibration.camera_matrix);
    const cv::Mat coefficients(calibration.distortion);
    const cv::Mat target(calibration.undistorted_matrix);
    int checked = 0;
    for (double fu : {0.2, 0.5, 0.8}) {
      for (double fv : {0.25, 0.5, 0.75}) {
        const cv::Point2d distorted(fu * calibration.width_px, fv * calibration.height_px);
        std::vector<cv::Point2d> in{distorted}, out;
        if (calibration.model == DistortionModel::kEquidistant) {
          cv::fisheye::undistortPoints(in, out, camera, coefficients, cv::Matx33d::eye(), target);
        } else {
          cv::undistortPoints(in, out, camera, coefficients, cv::noArray(), target);
        }
        // A small Gaussian spot at the distorted position, undistorted as a whole image.
        cv::Mat image(calibration.height_px, calibration.width_px, CV_8UC1, cv::Scalar(0));
        for (int v = 0; v < image.rows; ++v) {
          for (int u = 0; u < image.cols; ++u) {
            const double r2 =
                (u - distorted.x) * (u - distorted.x) + (v - distorted.y) * (v - distorted.y);
            if (r2 < 100.0)
              image.at<std::uint8_t>(v, u) =
                  cv::saturate_cast<std::uint8_t>(250.0 * std::exp(-r2 / 8.0));
          }
        }
        cv::Mat undistorted;
        undistorter.apply(image, undistorted);
        const cv::Point2d found = centroid(undistorted);
        INFO("distorted " << distorted << " expected " << out[0] << " found " << found);
        CHECK(cv::norm(found - out[0]) < 0.25);
        // The check would fail without undistortion wherever the distortion is more than 0.25 px.
        ++checked;
      }
    }
    CHECK(checked == 9);
  }
}

TEST_CASE("a calibration without distortion and with K kept undistorts as a copy") {
  const CameraCalibration kitti =
      omniflow::drivers::load_camera_calibration(config("kitti06.yaml"));
  const omniflow::drivers::Undistorter undistorter(kitti);
  CHECK(undistorter.is_identity());
  cv::Mat image(kitti.height_px, kitti.width_px, CV_8UC1);
  cv::randu(image, 0, 255);
  cv::Mat out;
  undistorter.apply(image, out);
  CHECK(cv::norm(image, out, cv::NORM_INF) == 0.0);
}

TEST_CASE("the newest-value hand-off returns the newest and counts what it replaced") {
  omniflow::drivers::LatestValue<int> latest(0);
  CHECK(latest.take() == nullptr);
  for (int i = 1; i <= 3; ++i) {
    latest.back() = i;
    latest.publish();
  }
  int* value = latest.take();
  REQUIRE(value != nullptr);
  CHECK(*value == 3);
  CHECK(latest.dropped() == 2);
  CHECK(latest.take() == nullptr);
  latest.back() = 4;
  latest.publish();
  CHECK(*latest.take() == 4);
  CHECK(latest.dropped() == 2);
  CHECK(latest.published() == 4);
}

TEST_CASE("a capture thread faster than the graph: every frame is taken or counted as dropped") {
  omniflow::drivers::CapturedFrame initial;
  initial.grey = cv::Mat(4, 4, CV_8UC1, cv::Scalar(0));
  std::uint64_t delivered = 0;  // the capture thread's own
  omniflow::drivers::CaptureThread capture(initial, [&](omniflow::drivers::CapturedFrame& frame) {
    if (delivered == 5000) return false;  // the device goes away after 5000 frames
    frame.index = ++delivered;
    frame.grey.setTo(cv::Scalar(static_cast<double>(frame.index % 251)));
    return true;
  });
  std::uint64_t taken = 0, last_index = 0;
  bool ordered = true, consistent = true;
  auto take = [&] {
    if (auto* frame = capture.take()) {
      ++taken;
      ordered = ordered && frame->index > last_index;
      consistent = consistent && frame->grey.at<std::uint8_t>(3, 3) == frame->index % 251;
      last_index = frame->index;
    }
  };
  while (!capture.failed())
    take();
  take();  // the last frame, published before the failure
  CHECK(ordered);
  CHECK(consistent);
  CHECK(last_index == 5000);
  CHECK(taken + capture.dropped() == capture.captured());
  CHECK(capture.captured() == 5000);
}

TEST_CASE("a capture thread whose device goes away reports it") {
  omniflow::drivers::CaptureThread capture({},
                                           [](omniflow::drivers::CapturedFrame&) { return false; });
  for (int i = 0; i < 1000 && !capture.failed(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  CHECK(capture.failed());
}

TEST_CASE("V4L2 errors say which: no device, not a device, not a V4L2 device") {
  using omniflow::drivers::probe_v4l2_device;
  CHECK_THAT(probe_v4l2_device("/dev/video97", "GREY"),
             Catch::Contains("/dev/video97: no such device"));
  const fs::path file = fs::temp_directory_path() / "omniflow-not-a-camera";
  std::ofstream(file) << "x";
  CHECK_THAT(probe_v4l2_device(file.string(), "GREY"), Catch::Contains("is not a device"));
  CHECK_THAT(probe_v4l2_device("/dev/null", "GREY"),
             Catch::Contains("/dev/null: not a V4L2 device"));
  CHECK_THROWS_WITH(omniflow::drivers::open_v4l2_camera({.device = "/dev/video97"}),
                    Catch::Contains("no such device"));
}

#ifndef OMNIFLOW_SANITIZE_BUILD
// LeakSanitizer's exit-time scan crashes inside some of the ~250 libraries that OpenCV's videoio
// loads (FFmpeg, GStreamer), so the sanitizer build leaves this one to the normal build.
TEST_CASE("the V4L2 backend loads, and OpenCV's refusal comes back as an error") {
  void* library =
      dlopen(OMNIFLOW_BACKEND_BUILD_DIR "/omniflow_v4l2_backend.so", RTLD_NOW | RTLD_LOCAL);
  INFO((library ? "" : dlerror()));
  REQUIRE(library != nullptr);
  auto open = reinterpret_cast<omniflow::drivers::OpenBackendFn>(
      dlsym(library, omniflow::drivers::kBackendSymbol));
  REQUIRE(open != nullptr);
  omniflow::drivers::CaptureThread::Grab grab;
  std::string error;
  CHECK_FALSE(open({.device = "/dev/null"}, grab, error));
  CHECK_THAT(error, Catch::Contains("/dev/null: OpenCV's V4L2 backend cannot open it"));
}
#endif
