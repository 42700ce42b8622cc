// camera_v4l2 in a graph on a machine with no camera: each error at start() says which. The
// capture hand-off and its drop counting are tested in drivers/camera/test_camera_driver.cpp.
#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"

namespace {

std::string graph(const std::string& device, const std::string& calibration = "prototype.yaml",
                  const std::string& extra = "") {
  return fmt::format(R"(
scheduler: {{base_rate_hz: 100, duration_s: 0.1, mode: realtime}}
nodes:
  - name: camera
    plugin: camera_v4l2
    rate_hz: 100
    params: {{device: "{}", calibration: "{}/config/cameras/{}"{}}}
)",
                     device, OMNIFLOW_SOURCE_DIR, calibration, extra);
}

}  // namespace

TEST_CASE("camera_v4l2: a missing device, a file and a non-V4L2 device fail at start, each said") {
  CHECK_THAT(omniflow::testing::run_graph(graph("/dev/video97")).error,
             Catch::Contains("/dev/video97: no such device"));
  CHECK_THAT(omniflow::testing::run_graph(graph("/dev/null")).error,
             Catch::Contains("/dev/null: not a V4L2 device"));
  CHECK_THAT(omniflow::testing::run_graph(graph("/etc/hostname")).error,
             Catch::Contains("/etc/hostname: is not a device"));
}

TEST_CASE("camera_v4l2: a calibration for another size is refused at configure") {
  CHECK_THAT(omniflow::testing::run_graph(graph("/dev/video97", "tum_fr1.yaml")).error,
             Catch::Contains("is for 640x480 images, but the capture size is 752x480"));
  CHECK_THAT(omniflow::testing::check_graph(
                 graph("/dev/video0", "prototype.yaml", ", pixel_format: RGB3")),
             Catch::Contains("pixel_format"));
}
