// camera_sequence on the real sequences in ../shared/data (TUM, EuRoC, KITTI), and on small
// sequences written here with deliberately broken indexes and files.
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "graph_harness.hpp"
#include "omniflow/drivers/camera_calibration.hpp"
#include "sequence_index.hpp"

namespace {

namespace fs = std::filesystem;

fs::path shared_data(const std::string& name) {
  const fs::path path = fs::path(OMNIFLOW_SOURCE_DIR) / ".." / "shared" / "data" / name;
  REQUIRE(fs::is_directory(path));  // CI has ../shared beside the clone
  return fs::canonical(path);
}

std::string calibration(const std::string& name) {
  return (fs::path(OMNIFLOW_SOURCE_DIR) / "config" / "cameras" / name).string();
}

std::string graph(const fs::path& sequence, const std::string& calibration_file,
                  const std::string& extra = "", double duration_s = 30, int rate_hz = 1000) {
  return fmt::format(R"(
scheduler: {{base_rate_hz: 1000, duration_s: {}}}
nodes:
  - name: camera
    plugin: camera_sequence
    rate_hz: {}
    deadline_s: 0
    params: {{path: "{}", calibration: "{}"{}}}
)",
                     duration_s, rate_hz, sequence.string(), calibration_file, extra);
}

/// A small TUM-layout sequence of `frames` 64x48 images, 1/30 s apart, with ground truth.
fs::path write_tum(int frames) {
  const fs::path root = omniflow::testing::make_temp_dir("tum");
  fs::create_directories(root / "rgb");
  std::ofstream index(root / "rgb.txt");
  index << "# color images\n# timestamp filename\n";
  std::ofstream truth(root / "groundtruth.txt");
  truth << "# timestamp tx ty tz qx qy qz qw\n";
  for (int k = 0; k < frames; ++k) {
    cv::Mat image(48, 64, CV_8UC3, cv::Scalar(10 * k, 20, 30));
    cv::imwrite((root / "rgb" / fmt::format("{}.png", k)).string(), image);
    index << fmt::format("100.{:06d} rgb/{}.png\n", 33333 * k, k);
  }
  for (int k = 0; k < 10 * frames; ++k)  // 300 Hz, on a straight line x = t
    truth << fmt::format("{:.4f} {:.4f} 0 0 0 0 0 1\n", 99.99 + k / 300.0, 99.99 + k / 300.0);
  return root;
}

std::string small_calibration(int width = 64, int height = 48) {
  const fs::path file = omniflow::testing::make_temp_dir("calibration") / "small.yaml";
  std::ofstream(file) << fmt::format(R"(image_width: {}
image_height: {}
camera_name: small
camera_matrix: {{rows: 3, cols: 3, data: [50, 0, 32, 0, 50, 24, 0, 0, 1]}}
distortion_model: plumb_bob
distortion_coefficients: {{rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}}
)",
                                     width, height);
  return file.string();
}

void replace_line(const fs::path& file, int line, const std::string& text) {
  std::ifstream in(file);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);)
    lines.push_back(l);
  in.close();
  lines.at(static_cast<std::size_t>(line - 1)) = text;
  std::ofstream out(file);
  for (const auto& l : lines)
    out << l << "\n";
}

}  // namespace

TEST_CASE("seconds parse to exact nanoseconds, with or without an exponent") {
  using omniflow::sequence::parse_seconds_ns;
  CHECK(parse_seconds_ns("1305031102.175304") == 1305031102175304000LL);
  CHECK(parse_seconds_ns("1.044989e-01") == 104498900LL);
  CHECK(parse_seconds_ns("0.000000e+00") == 0);
  CHECK(parse_seconds_ns("5.2e1") == 52'000'000'000LL);
  CHECK(parse_seconds_ns("12") == 12'000'000'000LL);
  CHECK_FALSE(parse_seconds_ns("12a").has_value());
  CHECK_FALSE(parse_seconds_ns("-1").has_value());
  CHECK_FALSE(parse_seconds_ns("").has_value());
  CHECK_FALSE(parse_seconds_ns("1e").has_value());
}

TEST_CASE("TUM: 200 frames at their own times, undistorted, with interpolated ground truth") {
  const fs::path root = shared_data("tum_fr1_rpy_200");
  const auto outcome = omniflow::testing::run_graph(graph(root, calibration("tum_fr1.yaml")));
  REQUIRE(outcome.error.empty());
  CHECK(outcome.reason == omniflow::StopReason::kFinished);
  const auto& images = outcome.images.at("camera.image");
  REQUIRE(images.size() == 200);
  const auto sequence =
      omniflow::sequence::open_sequence(root, omniflow::sequence::SequenceFormat::kTum);
  for (std::size_t k = 0; k < images.size(); ++k) {
    CHECK(images[k].header.stamp_ns ==
          sequence.frames[k].timestamp_ns - sequence.frames[0].timestamp_ns);
  }
  CHECK(images[0].intrinsics.fx_px == 517.3);
  CHECK(images[0].format == omniflow::PixelFormat::kMono8);
  CHECK(images[0].data.size() == 640u * 480u);
  // The frame that left the node is the undistorted grey image, not the raw one.
  const cv::Mat raw = cv::imread(sequence.frames[5].image.string(), cv::IMREAD_GRAYSCALE);
  const omniflow::drivers::Undistorter undistorter(
      omniflow::drivers::load_camera_calibration(calibration("tum_fr1.yaml")));
  cv::Mat expected;
  undistorter.apply(raw, expected);
  const cv::Mat sent(480, 640, CV_8UC1, const_cast<std::uint8_t*>(images[5].data.data()));
  CHECK(cv::norm(sent, expected, cv::NORM_INF) == 0.0);
  CHECK(cv::norm(sent, raw, cv::NORM_L1) > 1e5);
  // Ground truth: 100 Hz motion capture, interpolated; every frame of this clip has a pair.
  const auto& truth = outcome.poses3.at("camera.ground_truth");
  CHECK(truth.size() == 200);
  CHECK(truth[0].header.stamp_ns == 0);
  CHECK(truth[0].header.frame == omniflow::Frame::kWorld);
  CHECK(truth[0].child_frame == omniflow::Frame::kCamera);
}

TEST_CASE("EuRoC: 95 global-shutter frames at 20 Hz, no ground truth") {
  const fs::path root = shared_data("euroc_v101_95");
  const auto outcome = omniflow::testing::run_graph(graph(root, calibration("euroc_cam0.yaml")));
  REQUIRE(outcome.error.empty());
  CHECK(outcome.reason == omniflow::StopReason::kFinished);
  const auto& images = outcome.images.at("camera.image");
  REQUIRE(images.size() == 95);
  CHECK(images[0].width_px == 752);
  CHECK(images[1].header.stamp_ns == 1403715273312143104LL - 1403715273262142976LL);
  CHECK(outcome.poses3.count("camera.ground_truth") == 0);
}

TEST_CASE("KITTI: 51 frames with one pose each, times written with exponents") {
  const fs::path root = shared_data("kitti06_51_stereo");
  const auto outcome = omniflow::testing::run_graph(graph(root, calibration("kitti06.yaml")));
  REQUIRE(outcome.error.empty());
  const auto& images = outcome.images.at("camera.image");
  REQUIRE(images.size() == 51);
  CHECK(images[1].header.stamp_ns == 104498900);
  const auto& truth = outcome.poses3.at("camera.ground_truth");
  REQUIRE(truth.size() == 51);
  for (double coordinate : truth[0].position_m)
    CHECK(std::abs(coordinate) < 1e-6);
  CHECK(truth[0].orientation_wxyz[0] == Approx(1.0));
  CHECK(truth[50].position_m[2] > 55.0);  // about 60 m straight ahead (the README says 59.9 m)
  // The images are rectified already: the calibration has no distortion, so they pass as read.
  const cv::Mat raw = cv::imread((root / "image_l" / "000007.png").string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat sent(370, 1226, CV_8UC1, const_cast<std::uint8_t*>(images[7].data.data()));
  CHECK(cv::norm(sent, raw, cv::NORM_INF) == 0.0);
}

TEST_CASE("timing: rate gives one frame per release, and loop starts again") {
  const fs::path root = write_tum(5);
  auto outcome =
      omniflow::testing::run_graph(graph(root, small_calibration(), ", timing: rate", 1.0, 10));
  REQUIRE(outcome.error.empty());
  auto& images = outcome.images.at("camera.image");
  REQUIRE(images.size() == 5);
  CHECK(images[3].header.stamp_ns == 300'000'000);
  outcome = omniflow::testing::run_graph(graph(root, small_calibration(), ", loop: true", 0.5));
  REQUIRE(outcome.error.empty());
  CHECK(outcome.reason == omniflow::StopReason::kCompleted);
  const auto& looped = outcome.images.at("camera.image");
  REQUIRE(looped.size() >= 14);  // 0.5 s at 30 Hz
  CHECK(looped[5].data == outcome.images.at("camera.image")[0].data);
  CHECK(looped[5].header.stamp_ns > looped[4].header.stamp_ns);
  // A lower node rate than the sequence's frame rate cannot follow its timestamps.
  outcome = omniflow::testing::run_graph(graph(root, small_calibration(), "", 1.0, 10));
  CHECK_THAT(outcome.error, Catch::Contains("raise rate_hz to at least 30"));
}

TEST_CASE("broken sequences: each error names the file, the line and the cause") {
  auto error_of = [](const fs::path& root, const std::string& calibration_file,
                     const std::string& extra = "") {
    const auto outcome = omniflow::testing::run_graph(graph(root, calibration_file, extra, 2.0));
    if (!outcome.error.empty()) return outcome.error;
    if (outcome.reason != omniflow::StopReason::kNodeFailure) return std::string();
    return outcome.scheduler->node_failure(outcome.scheduler->graph().find_node("camera"));
  };
  const std::string good = small_calibration();
  {
    const fs::path root = write_tum(4);
    CHECK(error_of(root, good).empty());
    replace_line(root / "rgb.txt", 4, "100.033333 rgb/1.png extra");
    CHECK_THAT(error_of(root, good),
               Catch::Contains("rgb.txt:4: expected 'timestamp filename', got 3 fields"));
    replace_line(root / "rgb.txt", 4, "soon rgb/1.png");
    CHECK_THAT(error_of(root, good),
               Catch::Contains("rgb.txt:4: timestamp 'soon' is not a number"));
    replace_line(root / "rgb.txt", 4, "99.5 rgb/1.png");
    CHECK_THAT(error_of(root, good), Catch::Contains("rgb.txt:4: timestamps must increase"));
  }
  {
    const fs::path root = write_tum(4);
    fs::remove(root / "rgb" / "2.png");
    CHECK_THAT(error_of(root, good), Catch::Contains("rgb.txt:5: frame 2: cannot read") &&
                                         Catch::Contains("no such file"));
    std::ofstream(root / "rgb" / "2.png") << "not a png";
    CHECK_THAT(error_of(root, good), Catch::Contains("rgb.txt:5: frame 2: cannot read") &&
                                         Catch::Contains("not an image OpenCV can decode"));
  }
  {
    const fs::path root = write_tum(4);
    CHECK_THAT(
        error_of(root, small_calibration(640, 480)),
        Catch::Contains("0.png: is 64x48, but the calibration (small) is for 640x480 images"));
    replace_line(root / "groundtruth.txt", 3, "99.99 1 2 3 0 0 0 0.5");
    CHECK_THAT(error_of(root, good),
               Catch::Contains("groundtruth.txt:3: the quaternion has norm 0.5"));
    fs::remove(root / "rgb.txt");
    CHECK_THAT(error_of(root, good), Catch::Contains("not a sequence: no rgb.txt (TUM)"));
    CHECK_THAT(error_of(root, good, ", format: tum"), Catch::Contains("rgb.txt: no such file"));
  }
  {
    // KITTI: a pose file one line short.
    const fs::path root = omniflow::testing::make_temp_dir("kitti");
    fs::create_directories(root / "image_0");
    std::ofstream times(root / "times.txt"), poses(root / "poses.txt");
    for (int k = 0; k < 3; ++k) {
      cv::imwrite((root / "image_0" / fmt::format("{:06d}.png", k)).string(),
                  cv::Mat(48, 64, CV_8UC1, cv::Scalar(k)));
      times << fmt::format("{:e}\n", k * 0.1);
      if (k < 2) poses << "1 0 0 0 0 1 0 0 0 0 1 0\n";
    }
    times.close();
    poses.close();
    CHECK_THAT(error_of(root, good), Catch::Contains("poses.txt: has 2 poses for 3 frames"));
    std::ofstream(root / "poses.txt", std::ios::app) << "1 0 0 0 0 1 0 0 0 0 1\n";
    CHECK_THAT(error_of(root, good),
               Catch::Contains("poses.txt:3: expected the 12 numbers of a 3x4 pose, got 11"));
  }
  {
    // EuRoC: a line with no comma.
    const fs::path root = omniflow::testing::make_temp_dir("euroc");
    fs::create_directories(root / "mav0" / "cam0" / "data");
    std::ofstream(root / "mav0" / "cam0" / "data.csv")
        << "#timestamp [ns],filename\n1000 1000.png\n";
    CHECK_THAT(error_of(root, good),
               Catch::Contains("data.csv:2: expected 'timestamp [ns],filename', got 1 fields"));
  }
}

TEST_CASE("a sequence plays identically twice, with one thread or two") {
  const fs::path root = shared_data("euroc_v101_95");
  const auto a = omniflow::testing::run_graph(graph(root, calibration("euroc_cam0.yaml")),
                                              {"camera.read_ahead_frames=2"});
  const auto b = omniflow::testing::run_graph(graph(root, calibration("euroc_cam0.yaml")),
                                              {"scheduler.threads=2"});
  REQUIRE(a.error.empty());
  REQUIRE(b.error.empty());
  CHECK(a.combined_digest == b.combined_digest);
}
