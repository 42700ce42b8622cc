// Grid search for the planner plugin and its benchmarks: the paper's time-optimised A*
// (Algorithm 1) with its baselines, and jump point search. No framework dependency, so the
// benchmarks and tests call it directly.
//
// Conventions: a cell is (x, y) = (column, row), row 0 at the top, as in MovingAI files. A straight
// step costs 1 and a diagonal step sqrt(2) (in cells). Diagonal steps never cut corners: (dx, dy)
// from (x, y) is legal only if (x+dx, y+dy), (x+dx, y) and (x, y+dy) are all free.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace omniflow::planning {

struct Cell {
  int x = 0;
  int y = 0;
  friend bool operator==(const Cell&, const Cell&) = default;
};

/// A passability grid. Row-major, blocked[y * width + x].
class Grid final {
 public:
  Grid() = default;
  Grid(int width, int height)
      : width_(width),
        height_(height),
        blocked_(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), 0) {}

  int width() const { return width_; }
  int height() const { return height_; }
  bool inside(Cell c) const { return c.x >= 0 && c.y >= 0 && c.x < width_ && c.y < height_; }
  bool free(Cell c) const { return inside(c) && blocked_[index(c)] == 0; }
  bool blocked(Cell c) const { return !free(c); }
  void set_blocked(Cell c, bool value) { blocked_[index(c)] = value ? 1 : 0; }
  std::size_t index(Cell c) const {
    return static_cast<std::size_t>(c.y) * static_cast<std::size_t>(width_) +
           static_cast<std::size_t>(c.x);
  }
  Cell cell(std::size_t index) const {
    return {static_cast<int>(index % static_cast<std::size_t>(width_)),
            static_cast<int>(index / static_cast<std::size_t>(width_))};
  }
  std::size_t cell_count() const { return blocked_.size(); }

 private:
  int width_ = 0;
  int height_ = 0;
  std::vector<std::uint8_t> blocked_;
};

/// Every cell within `radius_cells` (Euclidean, cell centres) of a blocked cell becomes blocked:
/// planning on the result keeps a robot of that radius off the obstacles.
Grid inflate(const Grid& grid, double radius_cells);

enum class Connectivity { kFour, kEight };

enum class PlanStatus { kFound, kNoPath, kStartBlocked, kGoalBlocked, kOutOfMap };
const char* to_string(PlanStatus status);

struct SearchStats {
  std::size_t expanded = 0;      ///< Nodes taken from the open set and expanded.
  std::size_t pushed = 0;        ///< Insertions into the open set.
  std::size_t peak_open = 0;     ///< Largest size of the open set.
  std::size_t memory_bytes = 0;  ///< Search state for this query (open, closed, g, parents).
};

struct PlanResult {
  PlanStatus status = PlanStatus::kNoPath;
  std::vector<Cell> cells;  ///< Start to goal, every cell (adjacent steps), when found.
  double length = 0.0;      ///< In cells.
  SearchStats stats;
  std::string reason;  ///< Why there is no path, in words, when status != kFound.
};

enum class ClosedSet {
  kIndexed,  ///< Arrays over the whole grid, reset by generation stamps (no clearing per query).
  kHashed,   ///< Hash maps over the cells actually touched.
};

/// How the binary heap handles a cell whose g improves while it is open.
enum class HeapUpdate {
  kDecreaseKey,   ///< Each cell knows its heap index; the improved entry moves up in place.
  kLazyDeletion,  ///< The cell is pushed again; the stale entry is skipped when it comes up.
};

/// The heuristic admissible and consistent for the connectivity: Manhattan (4) or octile (8).
double heuristic(Cell from, Cell to, Connectivity connectivity);

/// Reusable search state: planning many queries on one grid allocates only on the first.
class GridSearch final {
 public:
  /// Keeps a reference to `grid`, which must outlive the search.
  explicit GridSearch(const Grid& grid);
  GridSearch(Grid&&) = delete;  ///< A temporary grid would be gone before the first query.

  /// A* with a binary-heap open set and the given closed set; f = g + h. Successors with f no
  /// larger than the current cell's skip the heap (see README); in the heap, ties on f go to the
  /// larger g, then to the lower cell index, so results never depend on anything but the inputs.
  PlanResult astar(Cell start, Cell goal, Connectivity connectivity,
                   ClosedSet closed = ClosedSet::kIndexed,
                   HeapUpdate update = HeapUpdate::kDecreaseKey);
  /// Dijkstra: the same search with h = 0.
  PlanResult dijkstra(Cell start, Cell goal, Connectivity connectivity);
  /// The paper's baseline: A* whose open set is a linked list scanned for the minimum.
  PlanResult astar_list(Cell start, Cell goal, Connectivity connectivity);
  /// Jump point search (Harabor and Grastien), 8-connected, no corner cutting. Optimal: returns
  /// the same lengths as A*. Jumps are found online by scanning the grid 64 cells at a time, so
  /// it needs nothing but the grid.
  PlanResult jump_point_search(Cell start, Cell goal);
  /// JPS+: the same search over the same jump points, with every jump read from a table built
  /// once per grid (the distance to the next jump point or wall, per cell and direction).
  /// Identical paths and expansions to jump_point_search(); much less work per expansion. On a
  /// grid with a side over 32,766 cells it is jump_point_search().
  PlanResult jump_point_search_plus(Cell start, Cell goal);
  /// Bytes of the JPS+ table (8 directions x 2 bytes per cell), built by the first
  /// jump_point_search_plus() on this grid; 0 before, and 0 for grids too large for it.
  std::size_t jump_table_bytes() const { return jump_table_.size() * sizeof(JumpDistances); }

  /// The grid this search was built on has changed at `changed` (already written into it; a
  /// cell may be listed more than once). Updates the padded copy, the legal moves, the bit lines
  /// and, once built, the JPS+ table, touching only what those cells can reach: a straight entry
  /// is recomputed along its line from the change until it comes out as it was, a diagonal one
  /// row by row while it changes. Afterwards every query answers exactly as a search newly built
  /// on the grid would (tested against a rebuild). Allocates nothing once its scratch has grown.
  void update(std::span<const Cell> changed);
  /// A cost of travel through `cell` on top of its length: a step into it costs its length times
  /// (1 + penalty). astar() and dijkstra() honour it (their paths are then the cheapest, and
  /// PlanResult::length stays the geometric length); the jump point searches, astar_list() and
  /// the JPS+ table do not, since jumping over cells needs uniform costs. Penalties are kept by
  /// the search, across update(); all are 0 until one is set. `penalty` >= 0.
  void set_penalty(Cell cell, float penalty);
  bool has_penalties() const { return !penalty_.empty(); }
  /// Frees the JPS+ table; the next jump_point_search_plus() builds it again. For a grid that
  /// changes faster than it is searched, where keeping the table costs more than the online scan.
  void drop_jump_table() { std::vector<JumpDistances>().swap(jump_table_); }
  /// True when both hold the same grid, legal moves, bit lines and JPS+ table: for the tests of
  /// update(), which must leave nothing different from a rebuild.
  bool same_tables_as(const GridSearch& other) const;

 private:
  /// 16 bytes: f, then h, then the cell, as two integers whose order is the open-set order.
  /// f and h are non-negative, and the bit patterns of non-negative IEEE doubles and floats sort
  /// as the values do, so the heap compares integers without branching on each field.
  struct OpenEntry {
    std::uint64_t f_bits;     ///< std::bit_cast<std::uint64_t>(f).
    std::uint64_t tie_break;  ///< bit_cast<uint32_t>(float(h)) << 32 | padded cell index.
    OpenEntry(double f, float h, std::uint32_t cell);
    double f() const;
    std::uint32_t cell() const { return static_cast<std::uint32_t>(tie_break); }
  };

 public:
  /// Per cell, 16 bytes, so one cache line serves g, parent and state together.
  struct NodeState {
    double g;
    std::uint32_t parent;
    std::uint32_t visit;  ///< 2 * generation: reached this query; 2 * generation + 1: closed.
  };

 private:
  /// Per cell and move direction (the 8-connected move order), steps to the first jump point
  /// when positive; otherwise minus the number of legal steps before a wall. Goal-independent:
  /// the goal is handled at query time. 16 bits, so one cell's eight entries share a quarter of
  /// a cache line (measured 6-11 % faster than 32 bits); grids with a side over kMaxTableSide
  /// fall back to the online scan.
  struct JumpDistances {
    std::int16_t steps[8];
    friend bool operator==(const JumpDistances&, const JumpDistances&) = default;
  };
  static constexpr int kMaxTableSide = 32766;
  class ScanJumps;
  class TableJumps;
  template <class Jumps>
  PlanResult jps_search(Cell start, Cell goal, const Jumps& jumps);
  void build_jump_table();
  void update_jump_table(std::span<const Cell> changed);
  std::uint8_t legal_moves_at(std::size_t cell) const;
  /// Entry k of `cell` from the grid and the entries of the cell one step along move k.
  template <std::size_t k>
  std::int16_t jump_entry(int cell) const;
  std::int16_t jump_entry(std::size_t k, int cell) const;

  bool check_endpoints(Cell start, Cell goal, PlanResult& result) const;
  PlanResult heap_search(Cell start, Cell goal, Connectivity connectivity, bool use_heuristic,
                         ClosedSet closed, HeapUpdate update);
  void begin_query();
  std::uint32_t padded(Cell c) const {
    return static_cast<std::uint32_t>((c.y + 1) * padded_width_ + (c.x + 1));
  }
  Cell unpadded(std::uint32_t p) const {
    return {static_cast<int>(p % static_cast<std::uint32_t>(padded_width_)) - 1,
            static_cast<int>(p / static_cast<std::uint32_t>(padded_width_)) - 1};
  }
  std::uint32_t jump_straight(std::uint32_t from, int step, std::uint32_t goal) const;
  std::uint32_t jump_diagonal(std::uint32_t from, int dx, int dy, std::uint32_t goal) const;
  std::vector<Cell> cells_of(const std::vector<std::uint32_t>& padded_path) const;

  const Grid& grid_;
  int padded_width_;
  std::vector<std::uint8_t> blocked_;  ///< The grid with a blocked border: no bounds checks.
  /// Per padded cell, bit k set when move k of the 8-connected list is legal from it (target
  /// free, no corner cut): A* tests one byte per expansion instead of up to 24.
  std::vector<std::uint8_t> legal_moves_;
  int padded_height_;

  /// Free cells of the padded grid as bits, one bit row per grid line, so that a straight jump
  /// tests 64 cells per step (block-based JPS, Harabor and Grastien 2014).
  struct BitRows {
    int length = 0;          ///< Cells per line.
    int words_per_line = 0;  ///< Including one spare word, so a 64-bit window never overruns.
    std::vector<std::uint64_t> words;
    bool free(int line, int position) const {
      return (words[static_cast<std::size_t>(line * words_per_line + (position >> 6))] >>
              (position & 63)) &
             1U;
    }
    /// Bits position..position+63 of a line (bit i = cell position + i); position >= 0.
    std::uint64_t window(int line, int position) const;
  };
  /// Scans one line from `position` toward larger positions; returns the first jump point's
  /// position, or -1 at an obstacle. `goal` is the goal's position on this line, or -1.
  static int scan(const BitRows& bits, int line, int position, int goal);
  BitRows rows_;           ///< Lines are rows; positions grow with x.
  BitRows rows_reversed_;  ///< Positions grow with -x.
  BitRows columns_;        ///< Lines are columns; positions grow with y.
  BitRows columns_reversed_;
  std::vector<JumpDistances> jump_table_;  ///< Per padded cell; JPS+.
  /// Scratch of update(): per padded line, the lowest and highest changed position (empty when
  /// low > high), the lines touched, and the diagonal entries still to recompute.
  struct Span {
    int low;
    int high;
  };
  std::vector<Span> row_spans_, column_spans_;
  std::vector<int> dirty_rows_, dirty_columns_;
  std::vector<std::uint32_t> diagonal_seeds_[4], ordered_seeds_, carry_, next_carry_;
  std::vector<std::size_t> row_starts_;
  std::vector<NodeState> nodes_;
  std::vector<std::uint32_t> heap_positions_;  ///< Per padded cell, for decrease-key.
  std::uint32_t generation_ = 0;
  std::vector<OpenEntry> heap_;
  std::vector<std::uint32_t> same_f_;  ///< Successors that bypass the heap (see astar()).
  std::vector<float> penalty_;         ///< Per padded cell (set_penalty()); empty: none.
};

/// Checks that `cells` is a legal path from start to goal (each step one cell, free cells, no
/// corner cutting, 4- or 8-connected) and recomputes its length. Empty `why` when valid.
double validate_path(const Grid& grid, const std::vector<Cell>& cells, Cell start, Cell goal,
                     Connectivity connectivity, std::string& why);

/// A MovingAI .map file. Throws std::runtime_error naming file, line and cause.
Grid load_movingai_map(const std::filesystem::path& file);

struct Scenario {
  int bucket = 0;
  std::string map;
  int width = 0;
  int height = 0;
  Cell start;
  Cell goal;
  double optimal_length = 0.0;
};

/// A MovingAI .scen file (version 1). Throws std::runtime_error naming file, line and cause.
std::vector<Scenario> load_movingai_scenarios(const std::filesystem::path& file);

}  // namespace omniflow::planning
