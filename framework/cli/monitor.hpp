// `omniflow monitor`: a robot's DDS topics from another process or machine, with no access to
// its graph file (docs/dds.md).
#pragma once

#include <atomic>
#include <string>

#include <CLI/CLI.hpp>

namespace omniflow::cli {

struct MonitorOptions {
  std::uint32_t domain_id = 0;
  std::string config;           ///< Cyclone DDS XML; empty: CYCLONEDDS_URI
  std::string robot_namespace;  ///< Resolves relative topic names
  std::string topic;
  double wait_s = 2.0;           ///< discovery wait, or how long to wait for data
  double seconds = 5.0;          ///< hz: how long to measure
  int count = 1;                 ///< echo: samples to print (0: until stopped)
  std::size_t max_elements = 8;  ///< echo: sequence elements shown
  bool raw = false;              ///< echo: hex CDR instead of fields
  double goal_x_m = 0.0;         ///< goal
  double goal_z_m = 0.0;
  double goal_theta_rad = 0.0;
  double stamp_age_s = 0.0;
  bool once = false;  ///< dashboard: one frame and exit
  std::string
      out;  ///< snapshot: the PNG  ///< goal/cancel/stop/resume: backdate the request (tests)
};

/// Adds `monitor list|hz|echo` to the app; the returned subcommand is the `monitor` one.
CLI::App* add_monitor_command(CLI::App& app, MonitorOptions& options);
/// Runs whichever monitor subcommand was given. Exit codes as docs/cli.md says.
int run_monitor(const CLI::App& monitor, const MonitorOptions& options,
                const std::atomic<bool>& stop);

}  // namespace omniflow::cli
