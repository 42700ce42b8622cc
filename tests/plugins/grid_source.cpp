// Test fixture: publishes an occupancy grid drawn in a parameter ('#' blocked, '.' free, 'u'
// unknown, rows separated by '/', the first row at z = origin), and from change_at_s on a
// second drawing of the same size (a map being built).
#include <string>

#include "omniflow/plugin.hpp"

namespace {
using omniflow::ParamType;

constexpr omniflow::ParamDecl kParams[] = {
    {"rows", ParamType::kString, "", nullptr, 0, 0, nullptr, "Grid rows, '/' between rows"},
    {"resolution_m", ParamType::kDouble, "m", "0.1", 1e-6, 1e6, nullptr, "Cell size"},
    {"origin_x_m", ParamType::kDouble, "m", "0.0", -1e9, 1e9, nullptr, "x of the grid corner"},
    {"origin_z_m", ParamType::kDouble, "m", "0.0", -1e9, 1e9, nullptr, "z of the grid corner"},
    {"rows_after", ParamType::kString, "", "", 0, 0, nullptr,
     "The grid from change_at_s on; empty: it never changes"},
    {"change_at_s", ParamType::kDouble, "s", "0.0", 0, 1e9, nullptr, "When rows_after begins"},
};
constexpr omniflow::PortDecl kPorts[] = {
    {"grid", omniflow::PortDirection::kOutput, omniflow::OccupancyGrid::kTypeName, false,
     "The grid"},
};

class GridSource final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    if (const omniflow::Status s = draw(p, p.get_string("rows"), grid_); !s.is_ok()) return s;
    after_ = grid_;
    if (const std::string after = p.get_string("rows_after"); !after.empty()) {
      if (const omniflow::Status s = draw(p, after, after_); !s.is_ok()) return s;
      if (after_.width_cells != grid_.width_cells || after_.height_cells != grid_.height_cells)
        return omniflow::Status::error("rows_after differs in size from rows");
    }
    change_at_ns_ = static_cast<std::int64_t>(p.get_double("change_at_s") * 1e9);
    output_ = context.output<omniflow::OccupancyGrid>("grid");
    return omniflow::Status::ok();
  }
  omniflow::Status tick(const omniflow::TickContext& context) override {
    auto& grid = output_.write();
    grid = context.time_ns >= change_at_ns_ ? after_ : grid_;
    grid.header.stamp_ns = context.time_ns;
    return omniflow::Status::ok();
  }

 private:
  static omniflow::Status draw(const omniflow::Parameters& p, const std::string& rows,
                               omniflow::OccupancyGrid& out) {
    out = {};
    out.header.frame = omniflow::Frame::kWorld;
    out.resolution_m = p.get_double("resolution_m");
    out.origin_x_m = p.get_double("origin_x_m");
    out.origin_z_m = p.get_double("origin_z_m");
    std::size_t start = 0;
    while (start <= rows.size()) {
      const auto end = std::min(rows.find('/', start), rows.size());
      const std::string row = rows.substr(start, end - start);
      if (out.width_cells == 0) out.width_cells = static_cast<std::uint32_t>(row.size());
      if (row.size() != out.width_cells) return omniflow::Status::error("rows differ in length");
      for (char c : row)
        out.cells.push_back(c == '#'   ? omniflow::OccupancyGrid::kBlocked
                            : c == 'u' ? omniflow::OccupancyGrid::kUnknown
                                       : omniflow::OccupancyGrid::kFree);
      ++out.height_cells;
      start = end + 1;
    }
    return omniflow::Status::ok();
  }

  omniflow::OccupancyGrid grid_, after_;
  std::int64_t change_at_ns_ = 0;
  omniflow::Output<omniflow::OccupancyGrid> output_;
};
}  // namespace

OMNIFLOW_PLUGIN(GridSource, "grid_source", "1.0.0",
                "Test fixture: an occupancy grid from a parameter", kParams, kPorts)
