#include "occupancy_mapper.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace omniflow::grid_mapping {

namespace {

std::int32_t floor_cell(double coordinate_m, double resolution_m) {
  return static_cast<std::int32_t>(std::floor(coordinate_m / resolution_m));
}

bool before(const CellEvidence& a, const CellEvidence& b) {
  return a.cell.v != b.cell.v ? a.cell.v < b.cell.v : a.cell.h < b.cell.h;
}

}  // namespace

OccupancyMapper::OccupancyMapper(const MapperSettings& settings) : settings_(settings) {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument(what);
  };
  require(settings.resolution_m > 0.0 && std::isfinite(settings.resolution_m),
          "resolution_m must be positive");
  require(settings.min_height_m < settings.max_height_m,
          "min_height_m must be below max_height_m (the band of heights that block the robot)");
  require(settings.max_range_m > 0.0, "max_range_m must be positive");
  require(settings.floor_tolerance_m >= 0.0, "floor_tolerance_m must not be negative");
  require(settings.carve_margin_m >= 0.0 && settings.carve_margin_fraction >= 0.0 &&
              settings.carve_margin_fraction < 1.0,
          "carve_margin_m must not be negative and carve_margin_fraction must lie in [0, 1)");
  require(settings.hit_log_odds > 0.0, "hit_log_odds must be positive");
  require(settings.miss_log_odds < 0.0, "miss_log_odds must be negative");
  require(settings.free_log_odds < settings.blocked_log_odds,
          "free_log_odds must be below blocked_log_odds");
  require(settings.growth_margin_m >= 0.0, "growth_margin_m must not be negative");
  require(settings.blocked_min_keyframes >= 1, "blocked_min_keyframes must be at least 1");
  if (settings.initial_max_x_m > settings.initial_min_x_m &&
      settings.initial_max_z_m > settings.initial_min_z_m) {
    const CellIndex low = cell_of(settings.initial_min_x_m, settings.initial_min_z_m);
    // The last cell that starts below the upper bound: [min, max) is covered.
    const auto last_cell = [&](double max_m) {
      return static_cast<std::int32_t>(std::ceil(max_m / settings.resolution_m - 1e-9)) - 1;
    };
    const CellIndex high{last_cell(settings.initial_max_x_m), last_cell(settings.initial_max_z_m)};
    const double margin = settings_.growth_margin_m;
    settings_.growth_margin_m = 0.0;  // the initial extents exactly
    cover(low, {std::max(high.h, low.h), std::max(high.v, low.v)});
    settings_.growth_margin_m = margin;
  }
}

CellIndex OccupancyMapper::cell_of(double x_m, double z_m) const {
  return {floor_cell(x_m, settings_.resolution_m), floor_cell(z_m, settings_.resolution_m)};
}

void OccupancyMapper::check_size(CellIndex low, CellIndex high) const {
  // Checked before a ray is traversed, not only when the grid grows: a point a kilometre away
  // would otherwise make millions of entries before the grid refused it.
  if (width_ > 0) {
    low = {std::min(low.h, origin_.h), std::min(low.v, origin_.v)};
    high = {std::max(high.h, origin_.h + width_ - 1), std::max(high.v, origin_.v + height_ - 1)};
  }
  const std::int64_t width = static_cast<std::int64_t>(high.h) - low.h + 1;
  const std::int64_t height = static_cast<std::int64_t>(high.v) - low.v + 1;
  if (width * height > kMaxCells) {
    throw std::runtime_error("the map would exceed 100 million cells (" + std::to_string(width) +
                             " x " + std::to_string(height) +
                             "): a point far outside the building, or a resolution too fine");
  }
}

void OccupancyMapper::cover(CellIndex low, CellIndex high) {
  if (width_ > 0 && low.h >= origin_.h && low.v >= origin_.v && high.h < origin_.h + width_ &&
      high.v < origin_.v + height_) {
    return;
  }
  const auto margin =
      static_cast<std::int32_t>(std::ceil(settings_.growth_margin_m / settings_.resolution_m));
  // Only the sides that must move, each by the margin beyond what it must hold.
  CellIndex new_low{low.h - margin, low.v - margin};
  CellIndex new_high{high.h + margin, high.v + margin};
  if (width_ > 0) {
    const CellIndex old_high{origin_.h + width_ - 1, origin_.v + height_ - 1};
    new_low = {low.h < origin_.h ? new_low.h : origin_.h,
               low.v < origin_.v ? new_low.v : origin_.v};
    new_high = {high.h > old_high.h ? new_high.h : old_high.h,
                high.v > old_high.v ? new_high.v : old_high.v};
  }
  check_size(new_low, new_high);
  const std::int64_t new_width = static_cast<std::int64_t>(new_high.h) - new_low.h + 1;
  const std::int64_t new_height = static_cast<std::int64_t>(new_high.v) - new_low.v + 1;
  std::vector<std::uint32_t> hits(static_cast<std::size_t>(new_width * new_height), 0);
  std::vector<std::uint32_t> misses(hits.size(), 0);
  std::vector<std::uint32_t> hit_keyframes(hits.size(), 0);
  for (std::int32_t v = 0; v < height_; ++v) {
    for (std::int32_t h = 0; h < width_; ++h) {
      const std::size_t from = static_cast<std::size_t>(v) * width_ + h;
      const std::size_t to = static_cast<std::size_t>(v + origin_.v - new_low.v) * new_width +
                             (h + origin_.h - new_low.h);
      hits[to] = hits_[from];
      misses[to] = misses_[from];
      hit_keyframes[to] = hit_keyframes_[from];
    }
  }
  hits_ = std::move(hits);
  misses_ = std::move(misses);
  hit_keyframes_ = std::move(hit_keyframes);
  origin_ = new_low;
  width_ = static_cast<std::int32_t>(new_width);
  height_ = static_cast<std::int32_t>(new_height);
}

// For each point: a point in the band is a hit in its cell; the cells its ray crossed on the
// way are free, up to the carve margin before the point (the point's depth and the keyframe's
// pose are uncertain: a point that lands a few centimetres behind the surface it lies on would
// otherwise free that surface's cell). A floor point (below the band) frees its ray the same
// way; a point too far below the floor is a depth error and counts for nothing. A point above
// the band frees only the part of its ray still below the band's top (beyond, the ray passes
// over whatever the robot would hit).
void OccupancyMapper::collect(const Point3& viewpoint, std::span<const Point3> points,
                              std::vector<CellEvidence>& out, std::size_t& hit_count) const {
  const double resolution = settings_.resolution_m;
  const double vx = viewpoint.x_m, vz = viewpoint.z_m, view_height = -viewpoint.y_m;
  for (const Point3& point : points) {
    const double px = point.x_m, pz = point.z_m, height = -point.y_m;
    if (!std::isfinite(px) || !std::isfinite(pz) || !std::isfinite(height)) continue;
    const double dx = px - vx, dz = pz - vz;
    const double range = std::hypot(dx, dz);
    if (range > settings_.max_range_m) continue;
    if (height < -settings_.floor_tolerance_m) continue;
    const bool hit = is_obstacle_point(settings_, viewpoint, point);
    const CellIndex last = cell_of(px, pz);
    if (hit) {
      out.push_back({last, 1, 0});
      ++hit_count;
    }
    // The part of the ray (t in [0, 1]) that is free evidence: short of the margin, and within
    // the band's top.
    const double margin = settings_.carve_margin_m + settings_.carve_margin_fraction * range;
    double t_end = range > margin ? (range - margin) / range : 0.0;
    if (height > settings_.max_height_m) {
      t_end =
          std::min(t_end, view_height >= settings_.max_height_m
                              ? 0.0
                              : (settings_.max_height_m - view_height) / (height - view_height));
    }
    if (t_end <= 0.0) continue;
    // Cells along the ray in order (Amanatides and Woo's traversal), up to t_end.
    CellIndex cell = cell_of(vx, vz);
    check_size({std::min(cell.h, last.h), std::min(cell.v, last.v)},
               {std::max(cell.h, last.h), std::max(cell.v, last.v)});
    const int step_h = dx > 0 ? 1 : -1, step_v = dz > 0 ? 1 : -1;
    const double inf = std::numeric_limits<double>::infinity();
    const double delta_h = dx != 0.0 ? resolution / std::abs(dx) : inf;
    const double delta_v = dz != 0.0 ? resolution / std::abs(dz) : inf;
    double next_h = dx != 0.0 ? ((cell.h + (dx > 0 ? 1 : 0)) * resolution - vx) / dx : inf;
    double next_v = dz != 0.0 ? ((cell.v + (dz > 0 ? 1 : 0)) * resolution - vz) / dz : inf;
    const std::int64_t max_steps = std::abs(static_cast<std::int64_t>(last.h) - cell.h) +
                                   std::abs(static_cast<std::int64_t>(last.v) - cell.v) + 1;
    for (std::int64_t step = 0; step < max_steps; ++step) {
      // A cell the ray leaves beyond t_end is only partly crossed: the margin covers it.
      if (std::min(next_h, next_v) > t_end) break;
      out.push_back({cell, 0, 1});
      if (next_h < next_v) {
        next_h += delta_h;
        cell.h += step_h;
      } else {
        next_v += delta_v;
        cell.v += step_v;
      }
    }
  }
  // One entry per cell, in row-major order: the record stays small and its order fixed.
  std::sort(out.begin(), out.end(), before);
  std::size_t kept = 0;
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (kept > 0 && out[kept - 1].cell == out[i].cell) {
      out[kept - 1].hits += out[i].hits;
      out[kept - 1].misses += out[i].misses;
    } else {
      out[kept++] = out[i];
    }
  }
  out.resize(kept);
  // Within one keyframe, a cell that holds points is not also free: the rays that cross it on
  // their way to points just behind (the same surface, its depth a little long) say nothing
  // against it. Across keyframes the evidence still adds up.
  if (settings_.keyframe_hits_first) {
    for (CellEvidence& e : out) {
      if (e.hits > 0) e.misses = 0;
    }
  }
}

void OccupancyMapper::apply(const std::vector<CellEvidence>& evidence, int sign) {
  for (const CellEvidence& e : evidence) {
    const std::size_t index = static_cast<std::size_t>(e.cell.v - origin_.v) * width_ +
                              static_cast<std::size_t>(e.cell.h - origin_.h);
    if (sign > 0) {
      hits_[index] += e.hits;
      misses_[index] += e.misses;
      hit_keyframes_[index] += e.hits > 0 ? 1 : 0;
    } else {
      hits_[index] -= e.hits;
      misses_[index] -= e.misses;
      hit_keyframes_[index] -= e.hits > 0 ? 1 : 0;
    }
  }
}

std::size_t OccupancyMapper::integrate(std::uint32_t keyframe_id, const Point3& viewpoint,
                                       std::span<const Point3> points) {
  std::vector<CellEvidence> evidence;
  evidence.reserve(points.size() * 8);
  std::size_t hit_count = 0;
  collect(viewpoint, points, evidence, hit_count);
  if (!evidence.empty()) {
    CellIndex low = evidence.front().cell, high = low;
    for (const CellEvidence& e : evidence) {
      low = {std::min(low.h, e.cell.h), std::min(low.v, e.cell.v)};
      high = {std::max(high.h, e.cell.h), std::max(high.v, e.cell.v)};
    }
    cover(low, high);
  }
  auto existing = contributions_.find(keyframe_id);
  if (existing != contributions_.end()) {
    apply(existing->second, -1);  // its cells are inside: the grid never shrinks
    existing->second = std::move(evidence);
    apply(existing->second, +1);
  } else {
    apply(evidence, +1);
    contributions_.emplace(keyframe_id, std::move(evidence));
    points_integrated_ += points.size();
  }
  if (settings_.window_keyframes > 0) {
    // The newest keyframe sets the window; the map is ordered by index, so the oldest go first.
    const std::uint32_t newest = contributions_.rbegin()->first;
    while (!contributions_.empty() &&
           newest - contributions_.begin()->first >= settings_.window_keyframes) {
      apply(contributions_.begin()->second, -1);
      contributions_.erase(contributions_.begin());
      ++forgotten_;
    }
  }
  return hit_count;
}

std::uint8_t OccupancyMapper::classify_totals(std::uint32_t hits, std::uint32_t misses,
                                              std::uint32_t hit_keyframes) const {
  if (settings_.rule == MapRule::kPaperCount) {
    return hits > static_cast<std::uint32_t>(settings_.blocked_count) ? OccupancyGrid::kBlocked
                                                                      : OccupancyGrid::kFree;
  }
  const double log_odds = hits * settings_.hit_log_odds + misses * settings_.miss_log_odds;
  if (log_odds >= settings_.blocked_log_odds) {
    return hit_keyframes >= settings_.blocked_min_keyframes ? OccupancyGrid::kBlocked
                                                            : OccupancyGrid::kUnknown;
  }
  if (log_odds <= settings_.free_log_odds) return OccupancyGrid::kFree;
  return OccupancyGrid::kUnknown;
}

CellEvidence OccupancyMapper::evidence(CellIndex cell) const {
  const std::int32_t h = cell.h - origin_.h, v = cell.v - origin_.v;
  if (h < 0 || v < 0 || h >= width_ || v >= height_) return {cell, 0, 0};
  const std::size_t index = static_cast<std::size_t>(v) * width_ + h;
  return {cell, hits_[index], misses_[index], hit_keyframes_[index]};
}

std::uint8_t OccupancyMapper::classify(CellIndex cell) const {
  const CellEvidence e = evidence(cell);
  return classify_totals(e.hits, e.misses, e.hit_keyframes);
}

void OccupancyMapper::fill(OccupancyGrid& grid) const {
  grid.width_cells = static_cast<std::uint32_t>(width_);
  grid.height_cells = static_cast<std::uint32_t>(height_);
  grid.resolution_m = settings_.resolution_m;
  grid.origin_x_m = origin_.h * settings_.resolution_m;
  grid.origin_z_m = origin_.v * settings_.resolution_m;
  grid.cells.resize(hits_.size());
  for (std::size_t i = 0; i < hits_.size(); ++i)
    grid.cells[i] = classify_totals(hits_[i], misses_[i], hit_keyframes_[i]);
}

}  // namespace omniflow::grid_mapping
