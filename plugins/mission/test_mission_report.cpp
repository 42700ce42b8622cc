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
  mission::write_picture(file, {&grid, nullptr, {}, truth, {}, goals, {}});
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
  CHECK_THROWS_WITH(
      mission::write_picture("/no/such/dir/x.png", {&grid, nullptr, {}, truth, {}, goals, {}}),
      Catch::Contains("cannot write"));
}

namespace {
/// A grid from rows of '.' (free), '#' (blocked) and '?' (unknown); the first row is z = 0.
omniflow::OccupancyGrid grid_of(const std::vector<std::string>& rows, double origin_x_m = 0.0) {
  omniflow::OccupancyGrid g;
  g.width_cells = static_cast<std::uint32_t>(rows.front().size());
  g.height_cells = static_cast<std::uint32_t>(rows.size());
  g.resolution_m = 1.0;
  g.origin_x_m = origin_x_m;
  for (const auto& row : rows) {
    for (const char c : row) {
      g.cells.push_back(c == '#'   ? omniflow::OccupancyGrid::kBlocked
                        : c == '?' ? omniflow::OccupancyGrid::kUnknown
                                   : omniflow::OccupancyGrid::kFree);
    }
  }
  return g;
}
}  // namespace

TEST_CASE("the map score: Table I's extents and errors, precision and recall within a cell") {
  // True room (1 m cells): walls around it and a two-cell wall at (3..4, 3).
  const auto truth = grid_of({"##########",  // z = 0
                              "#........#",  //
                              "#........#",  //
                              "#..##....#",  //
                              "#........#",  //
                              "#........#",  //
                              "##########"});
  // Built from x = -1: the south wall reaching one cell too far west (within one cell of the
  // true corner: still a true positive), one cell of the inner wall, and a false obstacle at
  // (6, 4), more than a cell from anything true.
  const auto built = grid_of({"##########?",  //
                              "?.........?",  //
                              "?.........?",  //
                              "?...#.....?",  //
                              "?......#..?",  //
                              "?.........?",  //
                              "???????????"},
                             -1.0);
  const std::vector<mission::Point> path{{1.5, 1.5}, {2.5, 1.5}};
  const auto score = mission::score_map(built, truth, path, 2.0);
  // Eq. 5's extents in whole cells: built h -1..8, v 0..4; true h 0..9, v 0..6.
  CHECK(score.built.x_min == -1);
  CHECK(score.built.x_max == 8);
  CHECK(score.built.z_max == 4);
  CHECK(score.built.length_m == Approx(10.0));
  CHECK(score.built.width_m == Approx(5.0));
  CHECK(score.truth.length_m == Approx(10.0));
  CHECK(score.truth.width_m == Approx(7.0));
  CHECK(score.length_error == Approx(0.0).margin(1e-12));
  CHECK(score.width_error == Approx(2.0 / 7.0));
  CHECK(score.ratio_error == Approx(2.0 / (10.0 / 7.0) - 1.0));
  CHECK(score.built_blocked == 12);
  CHECK(score.true_positives == 11);
  // Within 2 m of the path's cells (1, 1) and (2, 1), the obstacle surfaces are (1..3, 0) and
  // (0, 1..2) (the corner (0, 0) has no free neighbour, the inner wall is too far). All but
  // (0, 2) have a built obstacle within a cell.
  CHECK(score.visible_surface == 5);
  CHECK(score.surface_found == 4);
  // Behind a wall is out of sight: the same path beside a wall that hides the room's north.
  const auto hidden = grid_of({"#####",  //
                               "#...#",  //
                               "#####",  //
                               "#...#",  //
                               "#####"});
  const std::vector<mission::Point> inside{{2.5, 1.5}};
  const auto behind = mission::score_map(hidden, hidden, inside, 3.0);
  // Seen: the row-0 wall (1..3, 0), (0, 1), (4, 1) and the row-2 wall (1..3, 2). The far
  // room's walls at rows 3 and 4 are within 3 m but behind row 2.
  CHECK(behind.visible_surface == 8);
  CHECK(behind.surface_found == 8);
}
