// The grid the planner searches, derived from occupancy values and kept up to date cell by cell.
// No framework dependency (the benchmarks and tests use it directly); planner.cpp wraps it.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "grid_search.hpp"

namespace omniflow::planning {

/// How occupancy values (0 free .. 100 blocked, 255 unknown, as omniflow::OccupancyGrid) become
/// the grid that the search plans on. Radii are in cells, Euclidean between cell centres.
struct PlanningRules {
  bool unknown_is_blocked = true;
  /// With unknown cells free: unknown cells within this radius of a blocked cell count as
  /// blocked (an obstacle seen from one side goes on behind its face). 0: none do.
  double unknown_near_blocked_cells = 0.0;
  /// The robot's radius: every cell within it of a blocked cell is blocked for the search.
  double inflation_cells = 0.0;
  /// How many blocked cells within unknown_near_blocked_cells make an unknown cell blocked: 1, any;
  /// more, only near a face of several cells, so that one false obstacle in unexplored space (a
  /// depth that converged wrong) does not close an aisle with its whole disc.
  std::uint32_t unknown_near_blocked_min_cells = 1;
  /// A clearance band: a step into a cell within this radius of a mapped cell costs
  /// (1 + clearance_penalty) times its length, so that paths keep to the middle of a passage
  /// where it is wide enough (as Nav2's inflation cost beyond the inscribed radius). 0: none.
  double clearance_cells = 0.0;
  float clearance_penalty = 0.0F;
};

/// The searched grid as two layers over the occupancy values, each a count per cell of the
/// blocked cells within its radius (so that one cell's change is an update of its disc, not a
/// new pass over the grid):
///
///     blocked(v)   = v == 255 ? unknown_is_blocked : v >= 100
///     near(c)      = #{ c' within unknown_near_blocked_cells of c : blocked(v(c')) }
///     mapped(c)    = blocked(v(c)) or (v(c) == 255 and near(c) >= unknown_near_blocked_min_cells)
///     inflated(c)  = #{ c' within inflation_cells of c : mapped(c') }
///     searched(c)  = inflated(c) > 0
///     near(c)      = #{ c' within clearance_cells of c : mapped(c') } > 0   (the search's penalty)
///
/// update() diffs the new values against the last ones and carries only the changes through
/// the layers and into GridSearch::update(), so that the JPS+ table survives a changed map.
/// When a layer's changes would cost more than counting it anew (a first map, a map that
/// changed everywhere), that layer is counted anew with row prefix sums, in
/// O(cells x disc diameter). Either way the result is exactly that of a rebuild (tested against
/// inflate()).
class PlanningMap final {
 public:
  static constexpr std::uint8_t kBlocked = 100;
  static constexpr std::uint8_t kUnknown = 255;

  /// An all-free map of width x height cells; the first update() brings in the real values.
  PlanningMap(int width, int height, const PlanningRules& rules);
  PlanningMap(const PlanningMap&) = delete;  ///< The search refers to this map's grid.
  PlanningMap& operator=(const PlanningMap&) = delete;

  /// Brings the map to `values` (row-major, width x height, as the constructor's; anything
  /// else is a programming error and throws std::invalid_argument). Returns the number of
  /// searched cells that changed, plus those that entered or left the clearance band.
  std::size_t update(std::span<const std::uint8_t> values);

  int width() const { return searched_.width(); }
  int height() const { return searched_.height(); }
  /// What the search plans on: mapped() inflated by the robot's radius.
  const Grid& searched() const { return searched_; }
  /// Blocked before inflation: the obstacles and the unknown cells next to them.
  const Grid& mapped() const { return mapped_; }
  /// In the clearance band (its cells carry clearance_penalty in the search).
  bool in_clearance_band(Cell c) const {
    return clearance_layer_ && band_[searched_.index(c)] != 0;
  }
  GridSearch& search() { return *search_; }

 private:
  /// One counting layer: per cell, how many source cells within `radius` are set.
  struct Disc {
    int reach = 0;              ///< floor(radius)
    std::vector<int> half_row;  ///< Per dy + reach: the largest dx inside the radius.
    std::size_t cells = 0;      ///< Cells of the disc, for the cost estimate.
  };
  static Disc make_disc(double radius);
  bool value_blocked(std::uint8_t value) const {
    return value == kUnknown ? rules_.unknown_is_blocked : value >= kBlocked;
  }
  bool mapped_value(std::size_t cell) const;
  /// Adds deltas[k] to the counts of the disc around cells[k], for every k, in O(disc diameter)
  /// a cell plus one pass over the rows touched; cells whose count crossed `threshold` (reached
  /// it, or fell below it) are marked and appended to `crossed`.
  void add_discs(const Disc& disc, std::vector<std::uint32_t>& counts,
                 std::span<const std::uint32_t> cells, std::span<const int> deltas,
                 std::uint32_t threshold, std::vector<std::uint32_t>& crossed);
  /// Counts every cell anew from `source(cell)`, by prefix sums along rows.
  template <class Source>
  void recount(const Disc& disc, std::vector<std::uint32_t>& counts, Source&& source);
  bool mark(std::size_t cell);

  PlanningRules rules_;
  bool near_layer_;
  bool clearance_layer_;
  Disc near_disc_, inflation_disc_, clearance_disc_;
  std::vector<std::uint8_t> values_;
  std::vector<std::uint32_t> near_counts_, inflation_counts_, clearance_counts_;
  std::vector<std::uint8_t> band_;  ///< Per cell, 1 in the clearance band: what the search holds.
  Grid mapped_, searched_;
  std::unique_ptr<GridSearch> search_;
  // Scratch, kept between updates so that a steady map allocates nothing.
  std::vector<std::uint32_t> marks_;
  std::uint32_t stamp_ = 0;
  std::vector<std::uint32_t> changed_values_, candidates_, mapped_flips_, crossed_;
  std::vector<Cell> searched_changes_;
  std::vector<std::uint32_t> prefix_;
  std::vector<std::uint32_t> flip_cells_;
  std::vector<int> flip_deltas_;
  /// Per row of add_discs(): the changes of count at each cell (w + 1 a row), and the span
  /// [first, end] that holds them (empty when first > end).
  std::vector<std::int32_t> row_changes_;
  struct RowSpan {
    int first;
    int end;
  };
  std::vector<RowSpan> row_spans_;
  std::vector<int> dirty_rows_;
};

}  // namespace omniflow::planning
