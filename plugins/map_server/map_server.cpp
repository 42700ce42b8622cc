// The map_server node: publishes a known occupancy map from config/maps/ (README.md).
#include <optional>
#include <stdexcept>

#include "map_file.hpp"
#include "omniflow/plugin.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;

constexpr omniflow::ParamDecl kParams[] = {
    {"map", ParamType::kPath, "", nullptr, 0, 0, nullptr,
     "Map description (ROS map_server YAML: image, resolution, origin, thresholds)"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"grid", PortDirection::kOutput, omniflow::OccupancyGrid::kTypeName, false,
     "The map, world frame, published once at the first tick"},
};

class MapServer final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    try {
      map_ = omniflow::mapping::load_map(context.params().get_path("map"));
    } catch (const std::runtime_error& e) {
      return omniflow::Status::error(e.what());
    }
    grid_out_ = context.output<omniflow::OccupancyGrid>("grid");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    // Readers keep the latest message, so one publication serves the whole run; publishing
    // again would make every reader rebuild its search state for nothing.
    if (published_) return omniflow::Status::ok();
    omniflow::OccupancyGrid& grid = grid_out_.write();
    grid = map_;  // the only copy, at the first tick
    grid.header = {context.time_ns, 0, omniflow::Frame::kWorld};
    published_ = true;
    return omniflow::Status::ok();
  }

 private:
  omniflow::OccupancyGrid map_;
  bool published_ = false;
  omniflow::Output<omniflow::OccupancyGrid> grid_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(MapServer, "map_server", "0.1.0",
                "Publishes a known occupancy map (ROS map_server YAML + PGM/PNG)", kParams, kPorts)
