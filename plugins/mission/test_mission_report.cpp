// Eq. 11, the nearest point on a plan, goal files and the picture.
#include <cmath>
#include <fstream>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "graph_harness.hpp"
#include "mission_report.hpp"

namespace mission = omniflow::mission;

TEST_CASE("eq. 11: RMSE per axis and for the track") {
  mission::TrackingError error;
  error.add({1.0, 0.0}, {0.0, 0.0});
  error.add({0.0, 2.0}, {0.0, 0.0});
  CHECK(error.samples() == 2);
  CHECK(error.rmse_x() == Approx(std::sqrt(0.5)));
  CHECK(error.rmse_z() == Approx(std::sqrt(2.0)));
  CHECK(error.rmse_track() == Approx(std::sqrt(2.5)));
  CHECK(mission::TrackingError().rmse_track() == 0.0);
}

TEST_CASE("the desired position is the nearest point of the nearby segments") {
  const std::vector<omniflow::Waypoint> path{{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  auto at = [&](std::size_t first, std::size_t last, mission::Point p) {
    return mission::nearest_on_path(path, first, last, p);
  };
  const auto a = at(0, 3, {0.5, 0.2});
  CHECK(a.x_m == Approx(0.5));
  CHECK(a.z_m == Approx(0.0));
  const auto b = at(0, 3, {1.3, 0.6});
  CHECK(b.x_m == Approx(1.0));
  CHECK(b.z_m == Approx(0.6));
  // Restricted to the last segment, a point near the first one maps onto the last.
  const auto c = at(2, 3, {0.5, 0.2});
  CHECK(c.z_m == Approx(1.0));
  const std::vector<omniflow::Waypoint> single{{2, 3, 0}};
  CHECK(mission::nearest_on_path(single, 0, 5, {0, 0}).x_m == 2.0);
}

TEST_CASE("goal files load, and broken ones name the file, line and cause") {
  const auto dir = omniflow::testing::make_temp_dir("goals");
  auto write = [&](const std::string& text) {
    std::ofstream(dir / "goals.yaml") << text;
    return dir / "goals.yaml";
  };
  const auto goals = mission::load_goals(
      write("goals:\n  - {name: a, x_m: 1, z_m: 2}\n  - {x_m: 3, z_m: 4, theta_rad: 0.5}\n"));
  REQUIRE(goals.size() == 2);
  CHECK(goals[0].name == "a");
  CHECK(goals[1].name == "goal 2");
  CHECK(goals[1].theta_rad == 0.5);
  auto error = [&](const std::string& text) {
    try {
      mission::load_goals(write(text));
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  using Catch::Contains;
  CHECK_THAT(error("goals: []\n"), Contains("at least one goal"));
  CHECK_THAT(error("goals:\n  - {name: a, z_m: 2}\n"),
             Contains("goals.yaml:2:5: goal 'a' has no x_m"));
  CHECK_THAT(error("goals:\n  - {x_m: one, z_m: 2}\n"),
             Contains("goals.yaml:2:11: x_m must be a number"));
  CHECK_THAT(error("goals:\n  - {x_m: 1, z_m: 2, speed: 3}\n"),
             Contains("goals.yaml:2:22: unknown key 'speed'"));
  CHECK_THAT(error("goals: [\n"), Contains("goals.yaml:2:1:"));
  CHECK_THAT(error("goals:\n  - 5\n"), Contains("goals.yaml:2:5: a goal is"));
}

TEST_CASE("the picture shows the map with +z up, and the trajectories in their colours") {
  omniflow::OccupancyGrid grid;
  grid.width_cells = 200;
  grid.height_cells = 100;
  grid.resolution_m = 0.1;
  grid.cells.assign(200 * 100, omniflow::OccupancyGrid::kFree);
  grid.cells[0] = omniflow::OccupancyGrid::kBlocked;  // row 0, column 0: bottom-left
  const std::vector<mission::Point> truth{{2.0, 5.0}, {18.0, 5.0}};
  const std::vector<mission::Goal> goals{{"g", 18.0, 5.0, 0.0}};
  const auto file = omniflow::testing::make_temp_dir("picture") / "run.png";
  mission::write_picture(file, {&grid, {}, truth, {}, goals, {}});
  const cv::Mat image = cv::imread(file.string());
  REQUIRE(!image.empty());
  const int scale = 8;  // 1600 / 200
  CHECK(image.cols == 200 * scale);
  CHECK(image.rows == 100 * scale);
  const cv::Vec3b corner = image.at<cv::Vec3b>(image.rows - 2, 2);  // bottom-left cell
  CHECK(corner[0] < 100);
  const cv::Vec3b top_left = image.at<cv::Vec3b>(300, 2 * scale);  // a free cell
  CHECK(top_left == cv::Vec3b(255, 255, 255));
  const cv::Vec3b on_truth = image.at<cv::Vec3b>(image.rows - 50 * scale, 100 * scale);
  CHECK(on_truth[1] > on_truth[0]);  // green
  CHECK(on_truth[1] > on_truth[2]);
  CHECK_THROWS_WITH(mission::write_picture("/no/such/dir/x.png", {&grid, {}, truth, {}, goals, {}}),
                    Catch::Contains("cannot write"));
}
