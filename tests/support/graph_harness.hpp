// Helpers for tests: run or check a graph given as YAML text, with the build's plugins and the
// test fixture plugins on the search path, and capture what every channel published.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "omniflow/graph.hpp"
#include "omniflow/scheduler.hpp"

namespace omniflow::testing {

/// Directory holding the fixture plugins (bad ABI, throwing nodes...).
std::filesystem::path fixture_plugin_dir();
/// The omniflow executable of this build.
std::filesystem::path cli_path();
/// A fresh directory under the system temp directory, unique to this process and call; removed
/// when the process exits (OMNIFLOW_KEEP_TEST_FILES=1 keeps it).
std::filesystem::path make_temp_dir(const std::string& label);
/// Writes `yaml` to `graph.yaml` in a fresh temp directory and returns the path.
std::filesystem::path write_graph(const std::string& yaml, const std::string& label = "graph");

struct ScalarSample {
  std::int64_t time_ns = 0;  ///< When the message became visible.
  std::int64_t stamp_ns = 0;
  std::uint32_t sequence = 0;
  double value = 0.0;
};

struct RunOutcome {
  std::string error;  ///< Diagnostics or lifecycle errors; empty on success.
  StopReason reason = StopReason::kCompleted;
  std::map<std::string, std::vector<ScalarSample>> scalars;  ///< By "node.port".
  std::map<std::string, std::vector<Path>> paths;            ///< By "node.port".
  std::map<std::string, std::vector<PlanarPose>> poses;      ///< By "node.port".
  std::map<std::string, std::vector<WheelCommand>> wheel_commands;
  std::map<std::string, std::vector<WheelSpeeds>> wheel_speeds;
  std::map<std::string, std::vector<FilterState>> filter_states;
  std::map<std::string, std::vector<TrackingStatus>> tracking;
  std::map<std::string, std::vector<Image>> images;  ///< Every frame kept: keep runs short.
  std::map<std::string, std::vector<Pose3>> poses3;
  std::map<std::string, std::vector<VisualOdometryStatus>> vo_status;
  std::map<std::string, std::vector<OccupancyGrid>> grids;  ///< Every one kept: keep runs short.
  std::map<std::string, std::vector<PointSet>> point_sets;
  std::map<std::string, std::vector<CanFrames>> can_frames;
  std::map<std::string, std::vector<DriveStatus>> drive_status;
  std::map<std::string, std::uint64_t> digests;  ///< By "node.port".
  std::uint64_t combined_digest = 0;
  std::unique_ptr<Scheduler> scheduler;  ///< Kept for statistics; already stopped.
};

/// Loads (with the fixture plugins on the path), configures, starts, runs to the end, stops.
RunOutcome run_graph(const std::string& yaml, const std::vector<std::string>& overrides = {});

/// The same for a graph file on disk (relative paths in it resolve from its directory).
RunOutcome run_graph_file(const std::filesystem::path& file,
                          const std::vector<std::string>& overrides = {});
std::optional<ResolvedGraph> resolve_file(const std::filesystem::path& file, std::string& errors,
                                          const std::vector<std::string>& overrides = {});

/// Loads and resolves only; returns all diagnostics, one per line, as `omniflow check` prints.
std::string check_graph(const std::string& yaml, const std::vector<std::string>& overrides = {});

/// Loads and resolves `yaml`; on failure returns nothing and puts the diagnostics in `errors`.
std::optional<ResolvedGraph> resolve(const std::string& yaml, std::string& errors,
                                     const std::vector<std::string>& overrides = {});

/// Runs `omniflow ARGS`, capturing stdout and stderr together; returns the exit code.
int run_cli(const std::string& arguments, std::string& output);
/// Same, under `setpriv SETPRIV_ARGUMENTS` (to run without privileges).
int run_cli_as(const std::string& setpriv_arguments, const std::string& arguments,
               std::string& output);
/// Same, after SHELL_COMMANDS in the same shell (`ulimit -f 1024` for a disk that fills up).
int run_cli_after(const std::string& shell_commands, const std::string& arguments,
                  std::string& output);

}  // namespace omniflow::testing
