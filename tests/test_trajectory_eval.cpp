// omniflow eval-traj against answers known by construction: a rotated, shifted and scaled copy
// of a real ground truth (TUM fr1_rpy) gives ATE 0 and its scale back; a known drift gives a
// known RPE; broken files and the exit codes.
#include <cmath>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/trajectory_eval.hpp"

namespace {

namespace fs = std::filesystem;
using omniflow::evaluation::Alignment;
using omniflow::evaluation::StampedPose;

fs::path tum_ground_truth() {
  const fs::path path = fs::path(OMNIFLOW_SOURCE_DIR) / ".." / "shared" / "data" /
                        "tum_fr1_rpy_200" / "groundtruth.txt";
  REQUIRE(fs::exists(path));  // CI has ../shared beside the clone
  return path;
}

fs::path write(const std::vector<StampedPose>& poses, const std::string& name) {
  const fs::path file = omniflow::testing::make_temp_dir("traj") / name;
  std::ofstream out(file);
  out << "# timestamp tx ty tz qx qy qz qw\n";
  for (const auto& p : poses) {
    out << fmt::format("{:.6f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f}\n", p.time_s,
                       p.position.x(), p.position.y(), p.position.z(), p.orientation.x(),
                       p.orientation.y(), p.orientation.z(), p.orientation.w());
  }
  return file;
}

/// Every third pose of `truth`, moved by x -> s R x + t (and its orientation by R).
std::vector<StampedPose> transformed(const std::vector<StampedPose>& truth, double scale,
                                     const Eigen::Quaterniond& rotation,
                                     const Eigen::Vector3d& shift) {
  std::vector<StampedPose> out;
  for (std::size_t k = 0; k < truth.size(); k += 3) {
    StampedPose p = truth[k];
    p.position = scale * (rotation * p.position) + shift;
    p.orientation = rotation * p.orientation;
    out.push_back(p);
  }
  return out;
}

}  // namespace

TEST_CASE("a rotated, shifted and scaled copy of a ground truth: ATE 0 and the scale back") {
  const auto truth = omniflow::evaluation::read_tum_trajectory(tum_ground_truth());
  REQUIRE(truth.size() > 1000);
  const Eigen::Quaterniond rotation(
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, -1.0, 0.2).normalized()));
  const Eigen::Vector3d shift(4.0, -2.0, 0.5);
  // Rigid copy: SE(3) alignment recovers it exactly.
  const auto rigid = transformed(truth, 1.0, rotation, shift);
  auto errors = omniflow::evaluation::evaluate_trajectory(rigid, truth, Alignment::kSE3);
  CHECK(errors.associated == rigid.size());
  CHECK(errors.ate_rmse_m < 1e-6);
  CHECK(errors.rpe_second_translation_rmse_m < 1e-6);
  CHECK(errors.rpe_second_rotation_rmse_deg < 1e-3);
  // Without alignment the same copy is metres off.
  errors = omniflow::evaluation::evaluate_trajectory(rigid, truth, Alignment::kNone);
  CHECK(errors.ate_rmse_m > 1.0);
  // Scaled copy, as monocular VO gives: Sim(3) finds 1 / s; SE(3) cannot.
  const auto scaled = transformed(truth, 0.37, rotation, shift);
  errors = omniflow::evaluation::evaluate_trajectory(scaled, truth, Alignment::kSim3);
  CHECK(errors.scale == Approx(1.0 / 0.37).epsilon(1e-6));
  CHECK(errors.ate_rmse_m < 1e-6);
  CHECK(errors.rpe_metre_translation_rmse_m < 1e-6);
  errors = omniflow::evaluation::evaluate_trajectory(scaled, truth, Alignment::kSE3);
  CHECK(errors.ate_rmse_m > 0.02);  // the clip spans only 0.57 m
}

TEST_CASE("a known drift gives a known error") {
  // A straight ground truth at 1 m/s along x for 20 s, 10 Hz; the estimate drifts 0.05 m/s in y.
  std::vector<StampedPose> truth, estimate;
  for (int k = 0; k <= 200; ++k) {
    StampedPose p;
    p.time_s = 0.1 * k;
    p.position = {p.time_s, 0.0, 0.0};
    truth.push_back(p);
    p.position.y() = 0.05 * p.time_s;
    estimate.push_back(p);
  }
  const auto errors = omniflow::evaluation::evaluate_trajectory(estimate, truth, Alignment::kNone);
  CHECK(errors.rpe_second_translation_rmse_m == Approx(0.05).epsilon(1e-6));
  CHECK(errors.rpe_metre_translation_rmse_m == Approx(0.05).epsilon(1e-6));
  CHECK(errors.ate_max_m == Approx(1.0).epsilon(1e-9));  // 0.05 m/s for 20 s
  CHECK(errors.ate_median_m == Approx(0.5).epsilon(1e-9));
  CHECK(errors.ate_mean_m == Approx(0.5).epsilon(1e-9));
  CHECK(errors.ate_rmse_m ==
        Approx(std::sqrt(0.05 * 0.05 * 0.01 * 200 * 201 * 401 / 6.0 / 201)).epsilon(1e-9));
  CHECK(errors.rpe_second_pairs == 191);  // pairs 1 s apart within 20 s at 10 Hz
}

TEST_CASE("association pairs by time, within --max-dt, each ground-truth pose once") {
  std::vector<StampedPose> truth, estimate;
  for (int k = 0; k < 50; ++k) {
    StampedPose p;
    p.time_s = k;
    p.position = {static_cast<double>(k), 0, 0};
    truth.push_back(p);
    p.time_s = k + 0.015;
    estimate.push_back(p);
  }
  CHECK(omniflow::evaluation::evaluate_trajectory(estimate, truth, Alignment::kNone, 0.02)
            .associated == 50);
  CHECK_THROWS_WITH(
      omniflow::evaluation::evaluate_trajectory(estimate, truth, Alignment::kNone, 0.01),
      Catch::Contains("only 0 of 50 estimated poses have a ground-truth pose within 0.01 s"));
}

TEST_CASE("broken trajectory files name the file, the line and the cause") {
  const fs::path dir = omniflow::testing::make_temp_dir("broken-traj");
  auto error_of = [&](const std::string& text) {
    std::ofstream(dir / "t.txt") << text;
    try {
      omniflow::evaluation::read_tum_trajectory(dir / "t.txt");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  CHECK(error_of("# c\n1 0 0 0 0 0 0 1\n").empty());
  CHECK_THAT(error_of("# c\n1 0 0 0 0 0 0\n"),
             Catch::Contains("t.txt:2: expected 'timestamp tx ty tz qx qy qz qw', got 7 fields"));
  CHECK_THAT(error_of("1 0 0 0 0 0 0 1\n2 0 x 0 0 0 0 1\n"),
             Catch::Contains("t.txt:2: 'x' is not a number"));
  CHECK_THAT(error_of("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n"),
             Catch::Contains("t.txt:2: timestamps must increase"));
  CHECK_THAT(error_of("1 0 0 0 0 0 0 2\n"), Catch::Contains("t.txt:1: the quaternion has norm 2"));
  CHECK_THAT(error_of("# nothing\n"), Catch::Contains("t.txt: holds no poses"));
  CHECK_THROWS_WITH(omniflow::evaluation::read_tum_trajectory(dir / "missing.txt"),
                    Catch::Contains("missing.txt: no such file"));
  CHECK_THROWS_WITH(omniflow::evaluation::read_tum_trajectory(dir),
                    Catch::Contains("is a directory"));
}

TEST_CASE("omniflow eval-traj: figures, plot and exit codes") {
  const auto truth = omniflow::evaluation::read_tum_trajectory(tum_ground_truth());
  const auto scaled = transformed(
      truth, 2.0, Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ())), {1, 2, 3});
  const fs::path estimate = write(scaled, "estimate.txt");
  const fs::path plot = estimate.parent_path() / "plot.png";
  std::string output;
  CHECK(omniflow::testing::run_cli(
            fmt::format("eval-traj {} {} --align sim3 --plot {}", estimate.string(),
                        tum_ground_truth().string(), plot.string()),
            output) == 0);
  CHECK_THAT(output, Catch::Contains("alignment: sim3, scale 0.500000"));
  CHECK_THAT(output, Catch::Contains("ATE (m):        rmse 0.0000"));
  CHECK(fs::file_size(plot) > 1000);
  CHECK(omniflow::testing::run_cli(fmt::format("eval-traj {} {} --max-ate 0.01", estimate.string(),
                                               tum_ground_truth().string()),
                                   output) == 1);
  CHECK_THAT(output, Catch::Contains("exceeds --max-ate 0.01 m"));
  CHECK(omniflow::testing::run_cli(fmt::format("eval-traj {} /nonexistent.txt", estimate.string()),
                                   output) == 2);
  CHECK_THAT(output, Catch::Contains("/nonexistent.txt: no such file"));
}
