// Test fixture: publishes an occupancy grid drawn in a parameter ('#' blocked, '.' free, 'u'
// unknown, rows separated by '/', the first row at z = origin).
#include <string>

#include "omniflow/plugin.hpp"

namespace {
using omniflow::ParamType;

constexpr omniflow::ParamDecl kParams[] = {
    {"rows", ParamType::kString, "", nullptr, 0, 0, nullptr, "Grid rows, '/' between rows"},
    {"resolution_m", ParamType::kDouble, "m", "0.1", 1e-6, 1e6, nullptr, "Cell size"},
    {"origin_x_m", ParamType::kDouble, "m", "0.0", -1e9, 1e9, nullptr, "x of the grid corner"},
    {"origin_z_m", ParamType::kDouble, "m", "0.0", -1e9, 1e9, nullptr, "z of the grid corner"},
};
constexpr omniflow::PortDecl kPorts[] = {
    {"grid", omniflow::PortDirection::kOutput, omniflow::OccupancyGrid::kTypeName, false,
     "The grid"},
};

class GridSource final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    std::string rows = p.get_string("rows");
    grid_.header.frame = omniflow::Frame::kWorld;
    grid_.resolution_m = p.get_double("resolution_m");
    grid_.origin_x_m = p.get_double("origin_x_m");
    grid_.origin_z_m = p.get_double("origin_z_m");
    std::size_t start = 0;
    while (start <= rows.size()) {
      const auto end = std::min(rows.find('/', start), rows.size());
      const std::string row = rows.substr(start, end - start);
      if (grid_.width_cells == 0) grid_.width_cells = static_cast<std::uint32_t>(row.size());
      if (row.size() != grid_.width_cells) return omniflow::Status::error("rows differ in length");
      for (char c : row)
        grid_.cells.push_back(c == '#'   ? omniflow::OccupancyGrid::kBlocked
                              : c == 'u' ? omniflow::OccupancyGrid::kUnknown
                                         : omniflow::OccupancyGrid::kFree);
      ++grid_.height_cells;
      start = end + 1;
    }
    output_ = context.output<omniflow::OccupancyGrid>("grid");
    return omniflow::Status::ok();
  }
  omniflow::Status tick(const omniflow::TickContext& context) override {
    auto& grid = output_.write();
    grid = grid_;
    grid.header.stamp_ns = context.time_ns;
    return omniflow::Status::ok();
  }

 private:
  omniflow::OccupancyGrid grid_;
  omniflow::Output<omniflow::OccupancyGrid> output_;
};
}  // namespace

OMNIFLOW_PLUGIN(GridSource, "grid_source", "1.0.0",
                "Test fixture: an occupancy grid from a parameter", kParams, kPorts)
