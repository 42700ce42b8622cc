// The checks every remote command passes before it reaches the graph (README.md). Pure
// functions of the command, the clock and the map, so that each refusal has its own test.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>

#include "omniflow/messages.hpp"

namespace omniflow::remote {

enum class Verdict : std::uint8_t {
  kAccepted = 0,
  kAcceptedUnstamped,
  kNotFinite,
  kWrongFrame,
  kNotPlanar,
  kStale,
  kFromTheFuture,
  kUnknownRobot,
  kNoRobot,
  kUnknownKind,
  kNoMap,
  kOutsideMap,
  kBlockedCell,
  kBusy,
};

inline bool accepted(Verdict verdict) {
  return verdict == Verdict::kAccepted || verdict == Verdict::kAcceptedUnstamped;
}

/// The verdict in words, for CommandStatus.reason; `detail` adds the numbers.
inline std::string describe(Verdict verdict) {
  switch (verdict) {
    case Verdict::kAccepted:
      return "accepted";
    case Verdict::kAcceptedUnstamped:
      return "accepted (the request had no stamp, so its age was not checked)";
    case Verdict::kNotFinite:
      return "refused: a coordinate is NaN or infinite";
    case Verdict::kWrongFrame:
      return "refused: the goal is not in the world frame ('map')";
    case Verdict::kNotPlanar:
      return "refused: the orientation is not a unit rotation about the vertical";
    case Verdict::kStale:
      return "refused: the request is stale (older than max_age_s)";
    case Verdict::kFromTheFuture:
      return "refused: the request is stamped in the future (clocks apart by more than max_age_s)";
    case Verdict::kUnknownRobot:
      return "refused: the request is for another robot";
    case Verdict::kNoRobot:
      return "refused: the request names no robot";
    case Verdict::kUnknownKind:
      return "refused: unknown command kind";
    case Verdict::kNoMap:
      return "refused: no map has arrived yet to check the goal against";
    case Verdict::kOutsideMap:
      return "refused: the goal lies outside the map";
    case Verdict::kBlockedCell:
      return "refused: the goal is on or within clearance_m of a blocked cell";
    case Verdict::kBusy:
      return "refused: too many commands at once (64 waiting)";
  }
  return "refused";
}

/// Age of a stamp against `now`, both ns of CLOCK_REALTIME; 0 means unstamped.
inline Verdict check_stamp(std::int64_t stamp_ns, std::int64_t now_ns, double max_age_s) {
  if (stamp_ns == 0) return Verdict::kAcceptedUnstamped;
  const double age_s = static_cast<double>(now_ns - stamp_ns) * 1e-9;
  if (age_s > max_age_s) return Verdict::kStale;
  if (age_s < -max_age_s) return Verdict::kFromTheFuture;
  return Verdict::kAccepted;
}

inline bool finite(double x, double z, double theta) {
  return std::isfinite(x) && std::isfinite(z) && std::isfinite(theta);
}

/// A goal against the map: inside it, and no blocked cell within clearance_m of it (unknown
/// cells pass: a map still being built has them where nobody has looked yet).
inline Verdict check_goal_on_map(const OccupancyGrid& grid, double x_m, double z_m,
                                 double clearance_m) {
  if (grid.width_cells == 0 || grid.height_cells == 0 || !(grid.resolution_m > 0.0)) {
    return Verdict::kNoMap;
  }
  const double column = std::floor((x_m - grid.origin_x_m) / grid.resolution_m);
  const double row = std::floor((z_m - grid.origin_z_m) / grid.resolution_m);
  if (column < 0.0 || row < 0.0 || column >= grid.width_cells || row >= grid.height_cells) {
    return Verdict::kOutsideMap;
  }
  const auto reach = static_cast<std::int64_t>(std::ceil(clearance_m / grid.resolution_m));
  const auto c0 = static_cast<std::int64_t>(column), r0 = static_cast<std::int64_t>(row);
  for (std::int64_t r = r0 - reach; r <= r0 + reach; ++r) {
    for (std::int64_t c = c0 - reach; c <= c0 + reach; ++c) {
      if (r < 0 || c < 0 || r >= grid.height_cells || c >= grid.width_cells) continue;
      // Distance from the goal to the cell's nearest point.
      const double cx = grid.origin_x_m + static_cast<double>(c) * grid.resolution_m;
      const double cz = grid.origin_z_m + static_cast<double>(r) * grid.resolution_m;
      const double dx = std::max({cx - x_m, 0.0, x_m - (cx + grid.resolution_m)});
      const double dz = std::max({cz - z_m, 0.0, z_m - (cz + grid.resolution_m)});
      if (dx * dx + dz * dz > clearance_m * clearance_m) continue;
      const auto index =
          static_cast<std::size_t>(r) * grid.width_cells + static_cast<std::size_t>(c);
      if (grid.cells[index] == OccupancyGrid::kBlocked) return Verdict::kBlockedCell;
    }
  }
  return Verdict::kAccepted;
}

}  // namespace omniflow::remote
