#include "grid_search.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <fstream>
#include <limits>
#include <list>
#include <numbers>
#include <span>
#include <sstream>
#include <stdexcept>
#include <type_traits>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include <fmt/format.h>

namespace omniflow::planning {

namespace {

constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
constexpr double kSqrt2 = std::numbers::sqrt2;

int sign(int v) {
  return (v > 0) - (v < 0);
}

bool diagonal_ok(const Grid& grid, Cell from, int dx, int dy) {
  return grid.free({from.x + dx, from.y + dy}) && grid.free({from.x + dx, from.y}) &&
         grid.free({from.x, from.y + dy});
}

/// Binary-heap order: lower f first; on equal f the larger g (nearer the goal); then the lower
/// cell index. Returns true when a should come after b.
template <class Entry>
bool after(const Entry& a, const Entry& b) {
  if (a.f != b.f) return a.f > b.f;
  if (a.g != b.g) return a.g < b.g;
  return a.cell > b.cell;
}

double octile(int dx, int dy) {
  dx = std::abs(dx);
  dy = std::abs(dy);
  const int diagonal = std::min(dx, dy);
  return kSqrt2 * diagonal + static_cast<double>(std::max(dx, dy) - diagonal);
}

/// g, parent and state per cell in one array over the padded grid, reset in O(1) per query by
/// the generation in `visit`.
struct IndexedState {
  std::vector<GridSearch::NodeState>& nodes;
  std::uint32_t open_mark;  ///< 2 * generation.
  /// Per cell, its index in the heap (decrease-key). Never reset: a stale index is recognised
  /// because the heap entry there belongs to another cell.
  std::vector<std::uint32_t>& heap_positions;

  std::uint32_t& heap_position(std::uint32_t c) { return heap_positions[c]; }
  bool known(std::uint32_t c) const { return nodes[c].visit >= open_mark; }
  double g_of(std::uint32_t c) const { return nodes[c].g; }
  std::uint32_t parent_of(std::uint32_t c) const { return nodes[c].parent; }
  void set(std::uint32_t c, double g, std::uint32_t from) { nodes[c] = {g, from, open_mark}; }
  bool is_closed(std::uint32_t c) const { return nodes[c].visit == open_mark + 1; }
  void close(std::uint32_t c) { nodes[c].visit = open_mark + 1; }
  std::size_t memory_bytes() const {
    return nodes.size() * (sizeof(GridSearch::NodeState) + sizeof(std::uint32_t));
  }
};

/// g and parent in hash maps, for the cells the search touches.
struct HashedState {
  struct Entry {
    double g;
    std::uint32_t parent;
    std::uint32_t heap_position;
  };
  std::unordered_map<std::uint32_t, Entry> nodes;

  std::uint32_t& heap_position(std::uint32_t c) { return nodes.at(c).heap_position; }
  std::unordered_set<std::uint32_t> closed_cells;

  bool known(std::uint32_t c) const { return nodes.contains(c); }
  double g_of(std::uint32_t c) const { return nodes.at(c).g; }
  std::uint32_t parent_of(std::uint32_t c) const { return nodes.at(c).parent; }
  void set(std::uint32_t c, double value, std::uint32_t from) {
    auto& entry = nodes[c];
    entry.g = value;
    entry.parent = from;
  }
  bool is_closed(std::uint32_t c) const { return closed_cells.contains(c); }
  void close(std::uint32_t c) { closed_cells.insert(c); }
  std::size_t memory_bytes() const {
    // libstdc++ nodes: the value, a next pointer and the cached hash; plus the bucket array.
    constexpr std::size_t node_overhead = 2 * sizeof(void*);
    return nodes.size() * (sizeof(std::pair<const std::uint32_t, Entry>) + node_overhead) +
           nodes.bucket_count() * sizeof(void*) +
           closed_cells.size() * (sizeof(std::uint32_t) + node_overhead) +
           closed_cells.bucket_count() * sizeof(void*);
  }
};

template <class State>
std::vector<std::uint32_t> parent_chain(const State& state, std::uint32_t start,
                                        std::uint32_t goal) {
  std::vector<std::uint32_t> chain;
  for (std::uint32_t c = goal;; c = state.parent_of(c)) {
    chain.push_back(c);
    if (c == start) break;
  }
  std::reverse(chain.begin(), chain.end());
  return chain;
}

/// The moves of a padded grid: index offset, the side cells a diagonal needs free, and cost.
struct Move {
  int dx;
  int dy;
  int offset;
  double cost;
};

struct Moves {
  std::array<Move, 8> move;
  int count;
  const Move* begin() const { return move.data(); }
  const Move* end() const { return move.data() + count; }
};

Moves moves_for(Connectivity connectivity, int padded_width) {
  Moves moves{{{{1, 0, 1, 1.0},
                {-1, 0, -1, 1.0},
                {0, 1, padded_width, 1.0},
                {0, -1, -padded_width, 1.0},
                {1, 1, 1 + padded_width, kSqrt2},
                {-1, 1, -1 + padded_width, kSqrt2},
                {1, -1, 1 - padded_width, kSqrt2},
                {-1, -1, -1 - padded_width, kSqrt2}}},
              connectivity == Connectivity::kEight ? 8 : 4};
  return moves;
}

/// Open-set order: lower f first; on equal f the smaller h (so the larger g, nearer the goal);
/// then the lower cell index. True when a should come after b. A function object rather than a
/// function pointer, so the heap operations inline it.
struct HeapAfter {
  template <class Entry>
  bool operator()(const Entry& a, const Entry& b) const {
    // Lexicographic (f, h, cell) as two integer comparisons. (A branch-free form measured
    // slower: f ties are common on grids, and then the branch predicts well.)
    if (a.f_bits != b.f_bits) return a.f_bits > b.f_bits;
    return a.tie_break > b.tie_break;
  }
};

/// Binary heap with lazy deletion: an improved cell is pushed again, and its stale entry is
/// skipped when it comes up. Exact here: the heuristics are consistent (octile or Manhattan on
/// the grid, and on JPS's jump graph, whose edges are octile distances), so a cell's first pop
/// carries its optimal g and every later entry for it finds it closed.
template <class Entry>
class LazyDeletionHeap final {
 public:
  using value_type = Entry;
  template <class State>
  LazyDeletionHeap(std::vector<Entry>& heap, State& /*state*/) : heap_(heap) {}
  void insert(const Entry& entry, bool /*was_open*/) {
    heap_.push_back(entry);
    std::push_heap(heap_.begin(), heap_.end(), HeapAfter{});
  }
  Entry pop() {
    std::pop_heap(heap_.begin(), heap_.end(), HeapAfter{});
    const Entry top = heap_.back();
    heap_.pop_back();
    return top;
  }
  std::vector<Entry>& entries() { return heap_; }

 private:
  std::vector<Entry>& heap_;
};

/// Binary heap with decrease-key: each cell knows its index in the heap, so an improved cell
/// moves up in place rather than being pushed again. Where many cells are improved after they
/// are first reached (rooms, random obstacles) this saves the stale pops. A pop moves its hole
/// down to a leaf along the better child (one comparison per level), then sifts the last entry
/// up from there, as libstdc++'s pop_heap does.
template <class Entry, class State>
class DecreaseKeyHeap final {
 public:
  using value_type = Entry;
  DecreaseKeyHeap(std::vector<Entry>& heap, State& state) : heap_(heap), state_(state) {}
  /// `was_open`: the cell had a g before this one, so it may be in the heap already.
  void insert(const Entry& entry, bool was_open) {
    const std::uint32_t at = was_open ? state_.heap_position(entry.cell()) : kNone;
    if (at < heap_.size() && heap_[at].cell() == entry.cell()) {
      sift_up(at, entry);  // f only decreases: the entry can only move up
    } else {
      heap_.push_back(entry);
      sift_up(static_cast<std::uint32_t>(heap_.size() - 1), entry);
    }
  }
  Entry pop() {
    const Entry top = heap_.front();
    const Entry last = heap_.back();
    heap_.pop_back();
    if (!heap_.empty()) sift_down_from_root(last);
    return top;
  }
  std::vector<Entry>& entries() { return heap_; }

 private:
  void place(std::uint32_t at, const Entry& entry) {
    heap_[at] = entry;
    state_.heap_position(entry.cell()) = at;
  }
  void sift_up(std::uint32_t at, const Entry& entry) {
    while (at > 0) {
      const std::uint32_t parent = (at - 1) / 2;
      if (!HeapAfter{}(heap_[parent], entry)) break;
      place(at, heap_[parent]);
      at = parent;
    }
    place(at, entry);
  }
  void sift_down_from_root(const Entry& entry) {
    const auto size = static_cast<std::uint32_t>(heap_.size());
    std::uint32_t hole = 0;
    for (std::uint32_t child = 1; child < size; child = 2 * hole + 1) {
      if (child + 1 < size && HeapAfter{}(heap_[child], heap_[child + 1])) ++child;
      place(hole, heap_[child]);
      hole = child;
    }
    sift_up(hole, entry);
  }

  std::vector<Entry>& heap_;
  State& state_;
};

/// The open set of Algorithm 1: a binary heap (either of the above), in front of which sits a
/// stack for successors whose f is no larger than that of the cell being expanded. Such a
/// successor is the best open cell there is (with a consistent h, f never decreases from one
/// expansion to the next), so it can skip the heap. Heading straight or diagonally toward the
/// goal keeps f constant, and on open ground most successors do. Among equal f the stack goes
/// first, newest first; the order depends on nothing but the inputs. A cell moved to the stack
/// may leave an entry in the heap; that entry finds the cell closed when it comes up.
template <class Heap>
class OpenSet final {
 public:
  OpenSet(Heap heap, std::vector<std::uint32_t>& same_f, SearchStats& stats)
      : heap_(heap), same_f_(same_f), stats_(stats) {
    heap_.entries().clear();
    same_f_.clear();
  }

  /// `was_open`: the cell had a g before this one.
  void add(double g, double h, std::uint32_t cell, bool was_open) {
    ++stats_.pushed;
    const double f = g + h;
    if (f <= current_f_) {
      same_f_.push_back(cell);
    } else {
      heap_.insert({f, static_cast<float>(h), cell}, was_open);
    }
    stats_.peak_open = std::max(stats_.peak_open, heap_.entries().size() + same_f_.size());
  }

  /// Takes the best open cell that is not yet closed and closes it; kNone when none is left.
  template <class State>
  std::uint32_t take(State& state) {
    while (!same_f_.empty()) {
      const std::uint32_t cell = same_f_.back();
      same_f_.pop_back();
      if (accept(state, cell)) return cell;
    }
    while (!heap_.entries().empty()) {
      const auto top = heap_.pop();
      current_f_ = top.f();
      if (accept(state, top.cell())) return top.cell();
    }
    return kNone;
  }

  std::size_t memory_bytes() const { return stats_.peak_open * sizeof(typename Heap::value_type); }

 private:
  template <class State>
  bool accept(State& state, std::uint32_t cell) {
    if (state.is_closed(cell)) return false;
    state.close(cell);
    ++stats_.expanded;
    return true;
  }

  Heap heap_;
  std::vector<std::uint32_t>& same_f_;
  SearchStats& stats_;
  double current_f_ = -1.0;  ///< f of the last cell taken from the heap; none yet.
};

}  // namespace

GridSearch::OpenEntry::OpenEntry(double f, float h, std::uint32_t cell)
    : f_bits(std::bit_cast<std::uint64_t>(f)),
      tie_break(std::uint64_t{std::bit_cast<std::uint32_t>(h)} << 32 | cell) {}

double GridSearch::OpenEntry::f() const {
  return std::bit_cast<double>(f_bits);
}

const char* to_string(PlanStatus status) {
  switch (status) {
    case PlanStatus::kFound:
      return "found";
    case PlanStatus::kNoPath:
      return "no path";
    case PlanStatus::kStartBlocked:
      return "start blocked";
    case PlanStatus::kGoalBlocked:
      return "goal blocked";
    case PlanStatus::kOutOfMap:
      return "out of map";
  }
  return "?";
}

double heuristic(Cell from, Cell to, Connectivity connectivity) {
  if (connectivity == Connectivity::kFour) {
    return static_cast<double>(std::abs(from.x - to.x) + std::abs(from.y - to.y));
  }
  // Octile distance: as many diagonal steps as the shorter side, the rest straight.
  return octile(from.x - to.x, from.y - to.y);
}

Grid inflate(const Grid& grid, double radius_cells) {
  Grid out = grid;
  if (radius_cells <= 0.0) return out;
  const int reach = static_cast<int>(std::floor(radius_cells));
  std::vector<Cell> disc;
  for (int dy = -reach; dy <= reach; ++dy) {
    for (int dx = -reach; dx <= reach; ++dx) {
      if (dx * dx + dy * dy <= radius_cells * radius_cells) disc.push_back({dx, dy});
    }
  }
  for (int y = 0; y < grid.height(); ++y) {
    for (int x = 0; x < grid.width(); ++x) {
      if (grid.free({x, y})) continue;
      for (const Cell& d : disc) {
        const Cell c{x + d.x, y + d.y};
        if (out.inside(c)) out.set_blocked(c, true);
      }
    }
  }
  return out;
}

GridSearch::GridSearch(const Grid& grid)
    : grid_(grid),
      padded_width_(grid.width() + 2),
      blocked_(
          static_cast<std::size_t>(grid.width() + 2) * static_cast<std::size_t>(grid.height() + 2),
          1),
      padded_height_(grid.height() + 2),
      nodes_(blocked_.size(), NodeState{0.0, kNone, 0}),
      heap_positions_(blocked_.size(), kNone) {
  for (int y = 0; y < grid.height(); ++y) {
    for (int x = 0; x < grid.width(); ++x) {
      blocked_[padded({x, y})] = grid.blocked({x, y}) ? 1 : 0;
    }
  }
  const int pw = padded_width_;
  const int ph = padded_height_;
  legal_moves_.assign(blocked_.size(), 0);
  for (int y = 1; y + 1 < ph; ++y) {
    for (int x = 1; x + 1 < pw; ++x) {
      const auto cell = static_cast<std::size_t>(y * pw + x);
      legal_moves_[cell] = legal_moves_at(cell);
    }
  }
  auto build = [&](BitRows& bits, int lines, int length, auto&& is_free) {
    bits.length = length;
    bits.words_per_line = (length + 63) / 64 + 1;
    bits.words.assign(static_cast<std::size_t>(lines * bits.words_per_line), 0);
    for (int line = 0; line < lines; ++line) {
      for (int position = 0; position < length; ++position) {
        if (is_free(line, position)) {
          bits.words[static_cast<std::size_t>(line * bits.words_per_line + position / 64)] |=
              std::uint64_t{1} << (position % 64);
        }
      }
    }
  };
  auto free_xy = [&](int x, int y) { return blocked_[static_cast<std::size_t>(y * pw + x)] == 0; };
  build(rows_, ph, pw, [&](int y, int x) { return free_xy(x, y); });
  build(rows_reversed_, ph, pw, [&](int y, int x) { return free_xy(pw - 1 - x, y); });
  build(columns_, pw, ph, [&](int x, int y) { return free_xy(x, y); });
  build(columns_reversed_, pw, ph, [&](int x, int y) { return free_xy(x, ph - 1 - y); });
}

std::uint8_t GridSearch::legal_moves_at(std::size_t cell) const {
  if (blocked_[cell] != 0) return 0;  // also every border cell, whose neighbours lie outside
  const int pw = padded_width_;
  const Moves moves = moves_for(Connectivity::kEight, pw);
  std::uint8_t legal = 0;
  for (std::size_t k = 0; k < moves.move.size(); ++k) {
    const Move& m = moves.move[k];
    const bool corner_free =
        m.dx == 0 || m.dy == 0 ||
        (blocked_[cell + static_cast<std::size_t>(m.dx)] == 0 &&
         blocked_[static_cast<std::size_t>(static_cast<int>(cell) + m.dy * pw)] == 0);
    if (blocked_[static_cast<std::size_t>(static_cast<int>(cell) + m.offset)] == 0 && corner_free) {
      legal = static_cast<std::uint8_t>(legal | (1U << k));
    }
  }
  return legal;
}

void GridSearch::update(std::span<const Cell> changed) {
  const int pw = padded_width_;
  const int ph = padded_height_;
  auto set_bit = [](BitRows& bits, int line, int position, bool free) {
    std::uint64_t& word =
        bits.words[static_cast<std::size_t>(line * bits.words_per_line + position / 64)];
    const std::uint64_t bit = std::uint64_t{1} << (position % 64);
    word = free ? word | bit : word & ~bit;
  };
  for (const Cell c : changed) {
    const bool free = grid_.free(c);
    blocked_[padded(c)] = free ? 0 : 1;
    const int x = c.x + 1;
    const int y = c.y + 1;
    set_bit(rows_, y, x, free);
    set_bit(rows_reversed_, y, pw - 1 - x, free);
    set_bit(columns_, x, y, free);
    set_bit(columns_reversed_, x, ph - 1 - y, free);
  }
  // A cell's legal moves read its eight neighbours, so they follow once every cell is written.
  for (const Cell c : changed) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const auto cell = static_cast<std::size_t>(static_cast<int>(padded(c)) + dy * pw + dx);
        legal_moves_[cell] = legal_moves_at(cell);
      }
    }
  }
  if (!jump_table_.empty()) update_jump_table(changed);
}

// What a change reaches in the table, given how build_jump_table() computes it:
// - a straight entry of cell c reads its own line from c on (the cells ahead, and the forced
//   test's cells beside and behind them on the two neighbouring lines). A change at position p
//   of line l therefore reaches lines l-1..l+1, at positions from p+-1 back against the move;
//   beyond that span the recomputation stops at the first entry that comes out unchanged, since
//   from there on it reads only unchanged cells and that entry.
// - a diagonal entry of c reads the three cells of its step, whether the two straight entries
//   of c + d are positive, and the diagonal entry of c + d. Its seeds are the cells whose first
//   two inputs changed; a changed entry passes the change on to c - d, one row further in the
//   order in which the table was built, so rows are done in that order, each before the next.
void GridSearch::update_jump_table(std::span<const Cell> changed) {
  const int pw = padded_width_;
  const int ph = padded_height_;
  const Moves moves = moves_for(Connectivity::kEight, pw);
  constexpr Span kEmpty{std::numeric_limits<int>::max(), std::numeric_limits<int>::min()};
  if (row_spans_.size() != static_cast<std::size_t>(ph)) row_spans_.assign(ph, kEmpty);
  if (column_spans_.size() != static_cast<std::size_t>(pw)) column_spans_.assign(pw, kEmpty);
  auto entry = [&](int cell) -> JumpDistances& {
    return jump_table_[static_cast<std::size_t>(cell)];
  };
  auto widen = [&](std::vector<Span>& spans, std::vector<int>& dirty, int line, int lines, int low,
                   int high) {
    if (line < 1 || line > lines - 2) return;
    Span& span = spans[static_cast<std::size_t>(line)];
    if (span.low > span.high) dirty.push_back(line);
    span.low = std::min(span.low, low);
    span.high = std::max(span.high, high);
  };
  dirty_rows_.clear();
  dirty_columns_.clear();
  for (auto& seeds : diagonal_seeds_)
    seeds.clear();
  for (const Cell c : changed) {
    const int x = c.x + 1;
    const int y = c.y + 1;
    for (int line = y - 1; line <= y + 1; ++line)
      widen(row_spans_, dirty_rows_, line, ph, x - 1, x + 1);
    for (int line = x - 1; line <= x + 1; ++line)
      widen(column_spans_, dirty_columns_, line, pw, y - 1, y + 1);
    const int cell = static_cast<int>(padded(c));
    for (std::size_t k = 4; k < 8; ++k) {
      const Move& move = moves.move[k];
      for (const int seed : {cell, cell - move.offset, cell - move.dx, cell - move.dy * pw})
        diagonal_seeds_[k - 4].push_back(static_cast<std::uint32_t>(seed));
    }
  }
  // Straight move k (0: +x, 1: -x, 2: +y, 3: -y) and the diagonals that test it.
  constexpr std::array<std::array<std::size_t, 2>, 4> kDiagonalsReading{
      {{4, 6}, {5, 7}, {4, 5}, {6, 7}}};
  auto straight_pass = [&](std::size_t k, int base, int stride, int length, Span span) {
    const Move& move = moves.move[k];
    const int sign = move.dx + move.dy;  // the move's direction along its line
    const int low = std::max(span.low, 1);
    const int high = std::min(span.high, length - 2);
    for (int position = sign > 0 ? high : low; position >= 1 && position <= length - 2;
         position -= sign) {
      const int cell = base + position * stride;
      const std::int16_t value = jump_entry(k, cell);
      std::int16_t& stored = entry(cell).steps[k];
      if (value == stored) {
        if (sign > 0 ? position < low : position > high) break;
        continue;
      }
      if ((value > 0) != (stored > 0)) {
        for (const std::size_t diagonal : kDiagonalsReading[k]) {
          diagonal_seeds_[diagonal - 4].push_back(
              static_cast<std::uint32_t>(cell - moves.move[diagonal].offset));
        }
      }
      stored = value;
    }
  };
  for (const int row : dirty_rows_) {
    Span& span = row_spans_[static_cast<std::size_t>(row)];
    straight_pass(0, row * pw, 1, pw, span);
    straight_pass(1, row * pw, 1, pw, span);
    span = kEmpty;
  }
  for (const int column : dirty_columns_) {
    Span& span = column_spans_[static_cast<std::size_t>(column)];
    straight_pass(2, column, pw, ph, span);
    straight_pass(3, column, pw, ph, span);
    span = kEmpty;
  }
  for (std::size_t k = 4; k < 8; ++k) {
    const Move& move = moves.move[k];
    // The build's order: rows against the move's dy, so that c + d is final before c. The
    // seeds are put in that order by counting them per row (a cell seeded twice is visited
    // twice, the second time to no effect).
    const auto& unordered = diagonal_seeds_[k - 4];
    row_starts_.assign(static_cast<std::size_t>(ph) + 1, 0);
    for (const std::uint32_t cell : unordered) {
      const int row = static_cast<int>(cell) / pw;
      ++row_starts_[static_cast<std::size_t>(move.dy > 0 ? ph - 1 - row : row) + 1];
    }
    for (std::size_t r = 1; r < row_starts_.size(); ++r)
      row_starts_[r] += row_starts_[r - 1];
    auto& seeds = ordered_seeds_;
    seeds.resize(unordered.size());
    for (const std::uint32_t cell : unordered) {
      const int row = static_cast<int>(cell) / pw;
      seeds[row_starts_[static_cast<std::size_t>(move.dy > 0 ? ph - 1 - row : row)]++] = cell;
    }
    auto visit = [&](std::uint32_t at) {
      const int cell = static_cast<int>(at);
      const std::int16_t value = jump_entry(k, cell);
      std::int16_t& stored = entry(cell).steps[k];
      if (value == stored) return;
      stored = value;
      next_carry_.push_back(static_cast<std::uint32_t>(cell - move.offset));
    };
    carry_.clear();
    int carry_row = 0;
    for (std::size_t i = 0; i < seeds.size() || !carry_.empty();) {
      const int row = carry_.empty() ? static_cast<int>(seeds[i]) / pw : carry_row;
      next_carry_.clear();
      for (const std::uint32_t cell : carry_)
        visit(cell);
      for (; i < seeds.size() && static_cast<int>(seeds[i]) / pw == row; ++i)
        visit(seeds[i]);
      std::swap(carry_, next_carry_);
      carry_row = row - move.dy;
    }
  }
}

bool GridSearch::same_tables_as(const GridSearch& other) const {
  auto same_bits = [](const BitRows& a, const BitRows& b) {
    return a.length == b.length && a.words_per_line == b.words_per_line && a.words == b.words;
  };
  return padded_width_ == other.padded_width_ && padded_height_ == other.padded_height_ &&
         blocked_ == other.blocked_ && legal_moves_ == other.legal_moves_ &&
         same_bits(rows_, other.rows_) && same_bits(rows_reversed_, other.rows_reversed_) &&
         same_bits(columns_, other.columns_) &&
         same_bits(columns_reversed_, other.columns_reversed_) && jump_table_ == other.jump_table_;
}

// The same jump rules as scan() and jump_diagonal(), tabulated by dynamic programming along
// each direction: a cell's entry follows from that of the next cell in the direction.
void GridSearch::build_jump_table() {
  const int pw = padded_width_;
  const int ph = padded_height_;
  jump_table_.assign(blocked_.size(), JumpDistances{});
  const Moves moves = moves_for(Connectivity::kEight, pw);
  auto is_free = [&](int cell) { return blocked_[static_cast<std::size_t>(cell)] == 0; };
  auto entry = [&](int cell) -> JumpDistances& {
    return jump_table_[static_cast<std::size_t>(cell)];
  };
  auto for_cells = [&](int dx, int dy, auto&& visit) {
    // Visit a cell after the cell one step along (dx, dy) from it.
    for (int row = 1; row + 1 < ph; ++row) {
      const int y = dy > 0 ? ph - 1 - row : row;
      for (int column = 1; column + 1 < pw; ++column) {
        const int x = dx > 0 ? pw - 1 - column : column;
        const int cell = y * pw + x;
        if (is_free(cell)) visit(cell);
      }
    }
  };
  // Straight moves first: a diagonal entry reads the straight entries of the cell it steps to.
  [&]<std::size_t... k>(std::index_sequence<k...>) {
    (for_cells(moves.move[k].dx, moves.move[k].dy,
               [&](int cell) { entry(cell).steps[k] = jump_entry<k>(cell); }),
     ...);
  }
  (std::make_index_sequence<8>{});
}

// The one statement of the jump rules as a table entry, for the build and for update().
// A template on the move, so that the build's inner loops are specialised per direction (a
// run-time move measured twice the build time).
template <std::size_t k>
std::int16_t GridSearch::jump_entry(int cell) const {
  static constexpr int kDx[8] = {1, -1, 0, 0, 1, -1, 1, -1};  // moves_for()'s order
  static constexpr int kDy[8] = {0, 0, 1, -1, 1, 1, -1, -1};
  const int pw = padded_width_;
  auto is_free = [&](int c) { return blocked_[static_cast<std::size_t>(c)] == 0; };
  // Continues a run by one step: a jump point one step further, or a wall one step further.
  // |steps| < the padded side <= kMaxTableSide + 2 fits in 16 bits.
  auto extend = [](std::int16_t next) {
    return static_cast<std::int16_t>(next > 0 ? next + 1 : next - 1);
  };
  if (!is_free(cell)) return 0;
  const int dx = kDx[k];
  const int dy = kDy[k];
  const int step = dx + dy * pw;
  const int next = cell + step;
  const JumpDistances& there = jump_table_[static_cast<std::size_t>(next)];
  if constexpr (k < 4) {  // straight: stop before a wall, or at a cell with a forced neighbour
    if (!is_free(next)) return 0;
    const int side = dx != 0 ? pw : 1;
    const bool forced = (is_free(next + side) && !is_free(next + side - step)) ||
                        (is_free(next - side) && !is_free(next - side - step));
    return forced ? 1 : extend(there.steps[k]);
  }
  // Diagonal: stop where a straight jump from the next cell finds a point.
  if (!is_free(next) || !is_free(cell + dx) || !is_free(cell + dy * pw)) return 0;
  const std::size_t along_x = dx > 0 ? 0 : 1;
  const std::size_t along_y = dy > 0 ? 2 : 3;
  return there.steps[along_x] > 0 || there.steps[along_y] > 0 ? 1 : extend(there.steps[k]);
}

std::int16_t GridSearch::jump_entry(std::size_t k, int cell) const {
  switch (k) {
    case 0:
      return jump_entry<0>(cell);
    case 1:
      return jump_entry<1>(cell);
    case 2:
      return jump_entry<2>(cell);
    case 3:
      return jump_entry<3>(cell);
    case 4:
      return jump_entry<4>(cell);
    case 5:
      return jump_entry<5>(cell);
    case 6:
      return jump_entry<6>(cell);
    default:
      return jump_entry<7>(cell);
  }
}

std::uint64_t GridSearch::BitRows::window(int line, int position) const {
  const std::size_t base = static_cast<std::size_t>(line * words_per_line + (position >> 6));
  const int shift = position & 63;
  if (shift == 0) return words[base];
  return (words[base] >> shift) | (words[base + 1] << (64 - shift));
}

// One straight jump toward larger positions, 64 cells at a time. A cell stops the jump when it
// is blocked (no jump point), is the goal, or has a forced neighbour: on a neighbouring line the
// cell beside it is free while the one behind it is blocked (F(p) and not F(p - 1)).
int GridSearch::scan(const BitRows& bits, int line, int position, int goal) {
  for (int start = position + 1; start < bits.length; start += 64) {
    const std::uint64_t here = bits.window(line, start);
    const std::uint64_t before = bits.window(line - 1, start);
    const std::uint64_t before_behind = bits.window(line - 1, start - 1);
    const std::uint64_t after = bits.window(line + 1, start);
    const std::uint64_t after_behind = bits.window(line + 1, start - 1);
    const std::uint64_t forced = (before & ~before_behind) | (after & ~after_behind);
    std::uint64_t stops = ~here | forced;
    if (goal >= start && goal < start + 64) stops |= std::uint64_t{1} << (goal - start);
    if (stops == 0) continue;
    const int offset = std::countr_zero(stops);
    const int at = start + offset;
    if (at == goal) return at;
    if (((here >> offset) & 1U) == 0) return -1;
    return at;
  }
  return -1;
}

void GridSearch::begin_query() {
  if (++generation_ >= (1U << 31)) {
    // The marks would wrap: clear once so that no old mark looks current.
    for (auto& node : nodes_)
      node.visit = 0;
    generation_ = 1;
  }
  heap_.clear();
}

std::vector<Cell> GridSearch::cells_of(const std::vector<std::uint32_t>& padded_path) const {
  std::vector<Cell> cells;
  cells.reserve(padded_path.size());
  for (std::uint32_t p : padded_path)
    cells.push_back(unpadded(p));
  return cells;
}

bool GridSearch::check_endpoints(Cell start, Cell goal, PlanResult& result) const {
  if (!grid_.inside(start) || !grid_.inside(goal)) {
    const bool start_inside = grid_.inside(start);
    const Cell outside = start_inside ? goal : start;
    result.status = PlanStatus::kOutOfMap;
    result.reason =
        fmt::format("{} ({}, {}) is outside the {}x{} map", start_inside ? "goal" : "start",
                    outside.x, outside.y, grid_.width(), grid_.height());
    return false;
  }
  if (grid_.blocked(start)) {
    result.status = PlanStatus::kStartBlocked;
    result.reason = fmt::format("start ({}, {}) is in a blocked cell", start.x, start.y);
    return false;
  }
  if (grid_.blocked(goal)) {
    result.status = PlanStatus::kGoalBlocked;
    result.reason = fmt::format("goal ({}, {}) is in a blocked cell", goal.x, goal.y);
    return false;
  }
  return true;
}

namespace {
/// Algorithm 1 of the paper with a binary heap: the open set ordered by f = g + h, lazy
/// deletion instead of decrease-key, and the closed set given by State.
template <class HeapKind, class State, class Heap>
PlanResult run_heap_search(const std::vector<std::uint8_t>& legal_moves, int padded_width,
                           State& state, Heap& heap, std::vector<std::uint32_t>& same_f,
                           std::uint32_t start, std::uint32_t goal, Connectivity connectivity,
                           bool use_heuristic, const float* penalty) {
  PlanResult result;
  const auto pw = static_cast<std::uint32_t>(padded_width);
  const int goal_x = static_cast<int>(goal % pw);
  const int goal_y = static_cast<int>(goal / pw);
  const bool eight = connectivity == Connectivity::kEight;
  auto h = [&](int x, int y) {
    if (!use_heuristic) return 0.0;
    return eight ? octile(x - goal_x, y - goal_y)
                 : static_cast<double>(std::abs(x - goal_x) + std::abs(y - goal_y));
  };
  OpenSet<HeapKind> open(HeapKind(heap, state), same_f, result.stats);
  const Moves moves = moves_for(connectivity, padded_width);
  const unsigned move_mask = eight ? 0xFFU : 0x0FU;
  state.set(start, 0.0, start);
  open.add(0.0, h(static_cast<int>(start % pw), static_cast<int>(start / pw)), start, false);
  for (std::uint32_t cell; (cell = open.take(state)) != kNone;) {
    const double cell_g = state.g_of(cell);
    if (cell == goal) {
      result.status = PlanStatus::kFound;
      result.length = cell_g;
      break;
    }
    const int x = static_cast<int>(cell % pw);
    const int y = static_cast<int>(cell / pw);
    // Legal moves (free target, no corner cutting) come precomputed, one bit per move.
    for (unsigned legal = legal_moves[cell] & move_mask; legal != 0; legal &= legal - 1) {
      const Move& move = moves.move[static_cast<std::size_t>(std::countr_zero(legal))];
      const auto n = static_cast<std::uint32_t>(static_cast<int>(cell) + move.offset);
      if (state.is_closed(n)) continue;
      // A penalty only adds to a step's cost, so the heuristic stays admissible and consistent.
      const double g = cell_g + (penalty == nullptr ? move.cost : move.cost * (1.0 + penalty[n]));
      const bool was_open = state.known(n);
      if (!was_open || g < state.g_of(n)) {
        state.set(n, g, cell);
        open.add(g, h(x + move.dx, y + move.dy), n, was_open);
      }
    }
  }
  if (result.status != PlanStatus::kFound) {
    result.status = PlanStatus::kNoPath;
    result.reason = "the goal is not reachable from the start";
  }
  result.stats.memory_bytes = state.memory_bytes() + open.memory_bytes();
  return result;
}
}  // namespace

PlanResult GridSearch::heap_search(Cell start, Cell goal, Connectivity connectivity,
                                   bool use_heuristic, ClosedSet closed, HeapUpdate update) {
  PlanResult result;
  if (!check_endpoints(start, goal, result)) return result;
  begin_query();
  const std::uint32_t s = padded(start);
  const std::uint32_t g = padded(goal);
  const float* penalty = penalty_.empty() ? nullptr : penalty_.data();
  auto search = [&](auto& state) {
    using State = std::remove_reference_t<decltype(state)>;
    result = update == HeapUpdate::kDecreaseKey
                 ? run_heap_search<DecreaseKeyHeap<OpenEntry, State>>(
                       legal_moves_, padded_width_, state, heap_, same_f_, s, g, connectivity,
                       use_heuristic, penalty)
                 : run_heap_search<LazyDeletionHeap<OpenEntry>>(legal_moves_, padded_width_, state,
                                                                heap_, same_f_, s, g, connectivity,
                                                                use_heuristic, penalty);
    if (result.status == PlanStatus::kFound) result.cells = cells_of(parent_chain(state, s, g));
  };
  if (closed == ClosedSet::kIndexed) {
    IndexedState state{nodes_, 2 * generation_, heap_positions_};
    search(state);
  } else {
    HashedState state;
    search(state);
  }
  if (penalty != nullptr && result.status == PlanStatus::kFound) {
    // g is the cost; the length is the path's own.
    result.length = 0.0;
    for (std::size_t k = 1; k < result.cells.size(); ++k) {
      const bool diagonal =
          result.cells[k].x != result.cells[k - 1].x && result.cells[k].y != result.cells[k - 1].y;
      result.length += diagonal ? std::numbers::sqrt2 : 1.0;
    }
  }
  return result;
}

void GridSearch::set_penalty(Cell cell, float penalty) {
  if (penalty_.empty()) {
    if (penalty == 0.0F) return;
    penalty_.assign(blocked_.size(), 0.0F);
  }
  penalty_[padded(cell)] = penalty;
}

PlanResult GridSearch::astar(Cell start, Cell goal, Connectivity connectivity, ClosedSet closed,
                             HeapUpdate update) {
  return heap_search(start, goal, connectivity, true, closed, update);
}

PlanResult GridSearch::dijkstra(Cell start, Cell goal, Connectivity connectivity) {
  return heap_search(start, goal, connectivity, false, ClosedSet::kIndexed,
                     HeapUpdate::kDecreaseKey);
}

PlanResult GridSearch::astar_list(Cell start, Cell goal, Connectivity connectivity) {
  PlanResult result;
  if (!check_endpoints(start, goal, result)) return result;
  begin_query();
  IndexedState state{nodes_, 2 * generation_, heap_positions_};
  // The open set of the paper's baseline: an unordered linked list, scanned for the best node.
  std::list<std::uint32_t> open;
  const std::uint32_t start_cell = padded(start);
  const std::uint32_t goal_cell = padded(goal);
  auto f_of = [&](std::uint32_t c) {
    return state.g_of(c) + heuristic(unpadded(c), goal, connectivity);
  };
  state.set(start_cell, 0.0, start_cell);
  open.push_back(start_cell);
  result.stats.pushed = 1;
  const Moves moves = moves_for(connectivity, padded_width_);
  struct Key {
    double f;
    double g;
    std::uint32_t cell;
  };
  while (!open.empty()) {
    auto best = open.begin();
    Key best_key{f_of(*best), state.g_of(*best), *best};
    for (auto it = std::next(open.begin()); it != open.end(); ++it) {
      const Key key{f_of(*it), state.g_of(*it), *it};
      if (after(best_key, key)) {
        best = it;
        best_key = key;
      }
    }
    const std::uint32_t current = *best;
    open.erase(best);
    state.close(current);
    ++result.stats.expanded;
    if (current == goal_cell) {
      result.status = PlanStatus::kFound;
      result.length = state.g_of(current);
      result.cells = cells_of(parent_chain(state, start_cell, goal_cell));
      break;
    }
    for (const Move& move : moves) {
      const auto n = static_cast<std::uint32_t>(static_cast<int>(current) + move.offset);
      if (blocked_[n] != 0) continue;
      if (move.dx != 0 && move.dy != 0 &&
          (blocked_[current + static_cast<std::uint32_t>(move.dx)] != 0 ||
           blocked_[static_cast<std::uint32_t>(static_cast<int>(current) +
                                               move.dy * padded_width_)] != 0)) {
        continue;
      }
      if (state.is_closed(n)) continue;
      const double g = state.g_of(current) + move.cost;
      if (!state.known(n)) {
        state.set(n, g, current);
        open.push_back(n);
        ++result.stats.pushed;
      } else if (g < state.g_of(n)) {
        state.set(n, g, current);  // decrease-key: the list entry reads g on every scan
      }
    }
    result.stats.peak_open = std::max(result.stats.peak_open, open.size());
  }
  if (result.status != PlanStatus::kFound) {
    result.status = PlanStatus::kNoPath;
    result.reason = "the goal is not reachable from the start";
  }
  result.stats.memory_bytes =
      state.memory_bytes() + result.stats.peak_open * (sizeof(std::uint32_t) + 2 * sizeof(void*));
  return result;
}

// Jump rules for 8-connected grids without corner cutting. A diagonal move has no forced
// neighbours (it cannot pass an obstacle corner), so it only spawns its two straight components.
// A straight move stops where an obstacle beside and behind it ends: the cell beside it can then
// be reached optimally only through here. `step` is the move's index offset (+-1 or +-width); the
// scan runs on the bit lines of that direction (see scan()).
std::uint32_t GridSearch::jump_straight(std::uint32_t from, int step, std::uint32_t goal) const {
  const int pw = padded_width_;
  const int ph = padded_height_;
  const int x = static_cast<int>(from) % pw;
  const int y = static_cast<int>(from) / pw;
  const int goal_x = static_cast<int>(goal) % pw;
  const int goal_y = static_cast<int>(goal) / pw;
  if (step == 1) {
    const int at = scan(rows_, y, x, goal_y == y ? goal_x : -1);
    return at < 0 ? kNone : static_cast<std::uint32_t>(y * pw + at);
  }
  if (step == -1) {
    const int at = scan(rows_reversed_, y, pw - 1 - x, goal_y == y ? pw - 1 - goal_x : -1);
    return at < 0 ? kNone : static_cast<std::uint32_t>(y * pw + (pw - 1 - at));
  }
  if (step > 0) {
    const int at = scan(columns_, x, y, goal_x == x ? goal_y : -1);
    return at < 0 ? kNone : static_cast<std::uint32_t>(at * pw + x);
  }
  const int at = scan(columns_reversed_, x, ph - 1 - y, goal_x == x ? ph - 1 - goal_y : -1);
  return at < 0 ? kNone : static_cast<std::uint32_t>((ph - 1 - at) * pw + x);
}

std::uint32_t GridSearch::jump_diagonal(std::uint32_t from, int dx, int dy,
                                        std::uint32_t goal) const {
  const int vertical = dy * padded_width_;
  const int step = dx + vertical;
  std::uint32_t p = from;
  while (true) {
    const int q = static_cast<int>(p);
    if (blocked_[static_cast<std::uint32_t>(q + step)] != 0 ||
        blocked_[static_cast<std::uint32_t>(q + dx)] != 0 ||
        blocked_[static_cast<std::uint32_t>(q + vertical)] != 0) {
      return kNone;
    }
    p = static_cast<std::uint32_t>(q + step);
    if (p == goal) return p;
    if (jump_straight(p, dx, goal) != kNone || jump_straight(p, vertical, goal) != kNone) {
      return p;
    }
  }
}

/// Jumps found online, by scanning bit rows (block-based JPS).
class GridSearch::ScanJumps final {
 public:
  explicit ScanJumps(const GridSearch& search) : search_(search) {}
  std::uint32_t straight(std::uint32_t from, int step, std::uint32_t goal) const {
    return search_.jump_straight(from, step, goal);
  }
  std::uint32_t diagonal(std::uint32_t from, int dx, int dy, std::uint32_t goal) const {
    return search_.jump_diagonal(from, dx, dy, goal);
  }

 private:
  const GridSearch& search_;
};

/// Jumps read from the table; only the goal, which the table cannot know, is found here.
class GridSearch::TableJumps final {
 public:
  explicit TableJumps(const GridSearch& search)
      : table_(search.jump_table_), padded_width_(search.padded_width_) {}

  std::uint32_t straight(std::uint32_t from, int step, std::uint32_t goal) const {
    const std::size_t k = step == 1 ? 0 : step == -1 ? 1 : step > 0 ? 2 : 3;
    const std::int32_t steps = table_[from].steps[k];
    // The goal stops the jump if it lies ahead on this line no further than the stop.
    const std::int32_t to_goal = steps_to(from, goal, step);
    if (to_goal > 0 && to_goal <= std::abs(steps)) return goal;
    return steps > 0 ? advance(from, step, steps) : kNone;
  }

  std::uint32_t diagonal(std::uint32_t from, int dx, int dy, std::uint32_t goal) const {
    const int step = dx + dy * padded_width_;
    const std::size_t k = dy > 0 ? (dx > 0 ? 4 : 5) : (dx > 0 ? 6 : 7);
    const std::int32_t steps = table_[from].steps[k];
    const std::int32_t reach = std::abs(steps);
    std::int32_t stop = steps > 0 ? steps : std::numeric_limits<std::int32_t>::max();
    // The diagonal also stops where a straight jump from it reaches the goal: on the goal's row
    // (then along x) or on its column (then along y).
    const int pw = padded_width_;
    const int to_goal_x = (static_cast<int>(goal % static_cast<std::uint32_t>(pw)) -
                           static_cast<int>(from % static_cast<std::uint32_t>(pw))) *
                          dx;
    const int to_goal_y = (static_cast<int>(goal / static_cast<std::uint32_t>(pw)) -
                           static_cast<int>(from / static_cast<std::uint32_t>(pw))) *
                          dy;
    auto consider = [&](int at, int remaining, int straight_step) {
      if (at < 1 || at > reach || at >= stop || remaining < 0) return;
      const std::uint32_t cell = advance(from, step, at);
      if (remaining == 0 || straight(cell, straight_step, goal) == goal) stop = at;
    };
    consider(to_goal_y, to_goal_x - to_goal_y, dx);
    consider(to_goal_x, to_goal_y - to_goal_x, dy * pw);
    return stop <= reach ? advance(from, step, stop) : kNone;
  }

 private:
  /// Steps from `from` to `goal` along `step`, or 0 when the goal is not on that ray.
  std::int32_t steps_to(std::uint32_t from, std::uint32_t goal, int step) const {
    const auto pw = static_cast<std::uint32_t>(padded_width_);
    if (step == 1 || step == -1) {
      if (goal / pw != from / pw) return 0;
      return std::max(0, (static_cast<int>(goal) - static_cast<int>(from)) * step);
    }
    if (goal % pw != from % pw) return 0;
    return std::max(0, (static_cast<int>(goal) - static_cast<int>(from)) / step);
  }
  static std::uint32_t advance(std::uint32_t from, int step, std::int32_t steps) {
    return static_cast<std::uint32_t>(static_cast<int>(from) + step * steps);
  }

  const std::vector<JumpDistances>& table_;
  int padded_width_;
};

template <class Jumps>
PlanResult GridSearch::jps_search(Cell start, Cell goal, const Jumps& jumps) {
  PlanResult result;
  if (!check_endpoints(start, goal, result)) return result;
  begin_query();
  IndexedState state{nodes_, 2 * generation_, heap_positions_};
  OpenSet<LazyDeletionHeap<OpenEntry>> open(LazyDeletionHeap<OpenEntry>(heap_, state), same_f_,
                                            result.stats);
  const std::uint32_t start_cell = padded(start);
  const std::uint32_t goal_cell = padded(goal);
  const int pw = padded_width_;
  auto free_at = [&](std::uint32_t p, int offset) {
    return blocked_[static_cast<std::uint32_t>(static_cast<int>(p) + offset)] == 0;
  };
  state.set(start_cell, 0.0, start_cell);
  open.add(0.0, heuristic(start, goal, Connectivity::kEight), start_cell, false);
  struct Direction {
    int dx;
    int dy;
  };
  Direction directions[8];
  for (std::uint32_t cell; (cell = open.take(state)) != kNone;) {
    const double cell_g = state.g_of(cell);
    if (cell == goal_cell) {
      result.status = PlanStatus::kFound;
      result.length = cell_g;
      break;
    }
    const Cell c = unpadded(cell);
    int count = 0;
    if (cell == start_cell) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx != 0 || dy != 0) directions[count++] = {dx, dy};
        }
      }
    } else {
      const Cell p = unpadded(state.parent_of(cell));
      const int dx = sign(c.x - p.x);
      const int dy = sign(c.y - p.y);
      if (dx != 0 && dy != 0) {
        directions[count++] = {dx, 0};
        directions[count++] = {0, dy};
        directions[count++] = {dx, dy};
      } else if (dx != 0) {
        directions[count++] = {dx, 0};
        for (int side : {1, -1}) {
          if (!free_at(cell, side * pw - dx) && free_at(cell, side * pw)) {
            directions[count++] = {0, side};
            directions[count++] = {dx, side};
          }
        }
      } else {
        directions[count++] = {0, dy};
        for (int side : {1, -1}) {
          if (!free_at(cell, side - dy * pw) && free_at(cell, side)) {
            directions[count++] = {side, 0};
            directions[count++] = {side, dy};
          }
        }
      }
    }
    for (int k = 0; k < count; ++k) {
      const auto [dx, dy] = directions[k];
      const std::uint32_t jump = dx != 0 && dy != 0 ? jumps.diagonal(cell, dx, dy, goal_cell)
                                 : dx != 0          ? jumps.straight(cell, dx, goal_cell)
                                                    : jumps.straight(cell, dy * pw, goal_cell);
      if (jump == kNone || state.is_closed(jump)) continue;
      const Cell j = unpadded(jump);
      // The jump is a straight or a pure diagonal line, so its octile distance is its length.
      const double g = cell_g + octile(j.x - c.x, j.y - c.y);
      const bool was_open = state.known(jump);
      if (!was_open || g < state.g_of(jump)) {
        state.set(jump, g, cell);
        open.add(g, octile(j.x - goal.x, j.y - goal.y), jump, was_open);
      }
    }
  }
  if (result.status != PlanStatus::kFound) {
    result.status = PlanStatus::kNoPath;
    result.reason = "the goal is not reachable from the start";
  } else {
    // Jump points back to the start, then every cell along each straight or diagonal segment.
    const std::vector<Cell> jumps = cells_of(parent_chain(state, start_cell, goal_cell));
    result.cells.push_back(jumps.front());
    for (std::size_t k = 1; k < jumps.size(); ++k) {
      Cell c = jumps[k - 1];
      const int dx = sign(jumps[k].x - c.x);
      const int dy = sign(jumps[k].y - c.y);
      while (!(c == jumps[k])) {
        c = {c.x + dx, c.y + dy};
        result.cells.push_back(c);
      }
    }
  }
  result.stats.memory_bytes = state.memory_bytes() + open.memory_bytes();
  return result;
}

PlanResult GridSearch::jump_point_search(Cell start, Cell goal) {
  return jps_search(start, goal, ScanJumps(*this));
}

PlanResult GridSearch::jump_point_search_plus(Cell start, Cell goal) {
  if (std::max(grid_.width(), grid_.height()) > kMaxTableSide) {
    return jump_point_search(start, goal);
  }
  // Built on first use, so that searches that never use it neither pay for it nor hold it.
  if (jump_table_.empty()) build_jump_table();
  return jps_search(start, goal, TableJumps(*this));
}

double validate_path(const Grid& grid, const std::vector<Cell>& cells, Cell start, Cell goal,
                     Connectivity connectivity, std::string& why) {
  why.clear();
  auto at = [](std::size_t k, Cell c) { return fmt::format("step {} at ({}, {})", k, c.x, c.y); };
  if (cells.empty()) {
    why = "empty path";
    return 0.0;
  }
  if (!(cells.front() == start) || !(cells.back() == goal)) {
    why = "path does not run from start to goal";
    return 0.0;
  }
  double length = 0.0;
  for (std::size_t k = 0; k < cells.size(); ++k) {
    if (grid.blocked(cells[k])) {
      why = at(k, cells[k]) + ": blocked cell";
      return 0.0;
    }
    if (k == 0) continue;
    const int dx = cells[k].x - cells[k - 1].x;
    const int dy = cells[k].y - cells[k - 1].y;
    if (std::abs(dx) > 1 || std::abs(dy) > 1 || (dx == 0 && dy == 0)) {
      why = at(k, cells[k]) + ": not a single-cell move";
      return 0.0;
    }
    if (dx != 0 && dy != 0) {
      if (connectivity == Connectivity::kFour) {
        why = at(k, cells[k]) + ": diagonal move in a 4-connected path";
        return 0.0;
      }
      if (!diagonal_ok(grid, cells[k - 1], dx, dy)) {
        why = at(k, cells[k]) + ": diagonal move cuts a corner";
        return 0.0;
      }
      length += kSqrt2;
    } else {
      length += 1.0;
    }
  }
  return length;
}

namespace {
[[noreturn]] void fail(const std::filesystem::path& file, int line, const std::string& cause) {
  throw std::runtime_error(fmt::format("{}:{}: {}", file.string(), line, cause));
}
}  // namespace

Grid load_movingai_map(const std::filesystem::path& file) {
  std::error_code status_error;
  if (std::filesystem::exists(file, status_error) &&
      !std::filesystem::is_regular_file(file, status_error))
    fail(file, 0, "not a regular file (a directory, a FIFO or a device?)");
  std::ifstream in(file);
  if (!in) fail(file, 0, "cannot open map file");
  std::string line;
  int line_number = 0;
  int width = -1;
  int height = -1;
  bool map_line = false;
  while (std::getline(in, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key == "map") {
      map_line = true;
      break;
    }
    if (key == "type") continue;
    int value = 0;
    if (!(words >> value) || value <= 0) {
      fail(file, line_number, fmt::format("expected '{} N' with N > 0", key));
    }
    if (key == "height") {
      height = value;
    } else if (key == "width") {
      width = value;
    } else {
      fail(file, line_number, fmt::format("unknown header line '{}'", line));
    }
  }
  if (width < 0 || height < 0) fail(file, line_number, "missing 'width' or 'height' before 'map'");
  if (!map_line) fail(file, line_number, "the header ends without a 'map' line");
  // Each cell is a byte of the file: a header that promises millions more cells than the rest
  // of the file holds is refused before the grid is allocated (found by fuzz_movingai: 64000 x
  // 64000). A small grid is cheap, and its rows give the more precise "map ends after" error.
  const auto here = static_cast<std::streamoff>(in.tellg());
  std::error_code size_error;
  const auto size = std::filesystem::file_size(file, size_error);
  const std::uint64_t cells = std::uint64_t(width) * std::uint64_t(height);
  if (!size_error && here >= 0 && cells > (1U << 20) &&
      cells > size - static_cast<std::uint64_t>(here)) {
    fail(file, line_number,
         fmt::format("the header promises {} x {} cells, but only {} bytes follow", width, height,
                     size - static_cast<std::uint64_t>(here)));
  }
  Grid grid(width, height);
  for (int y = 0; y < height; ++y) {
    if (!std::getline(in, line))
      fail(file, line_number + 1, fmt::format("map ends after {} of {} rows", y, height));
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (static_cast<int>(line.size()) != width) {
      fail(file, line_number, fmt::format("row has {} cells, expected {}", line.size(), width));
    }
    for (int x = 0; x < width; ++x) {
      switch (line[static_cast<std::size_t>(x)]) {
        case '.':
        case 'G':
        case 'S':
          break;
        case '@':
        case 'O':
        case 'T':
        case 'W':
          grid.set_blocked({x, y}, true);
          break;
        default:
          fail(file, line_number,
               fmt::format("unknown terrain '{}' in column {}", line[static_cast<std::size_t>(x)],
                           x + 1));
      }
    }
  }
  return grid;
}

std::vector<Scenario> load_movingai_scenarios(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) fail(file, 0, "cannot open scenario file");
  std::string line;
  int line_number = 0;
  std::vector<Scenario> scenarios;
  while (std::getline(in, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line_number == 1) {
      if (!line.starts_with("version 1")) {
        fail(file, 1, fmt::format("expected 'version 1', got '{}'", line));
      }
      continue;
    }
    if (line.empty()) continue;
    std::istringstream fields(line);
    Scenario s;
    if (!(fields >> s.bucket >> s.map >> s.width >> s.height >> s.start.x >> s.start.y >>
          s.goal.x >> s.goal.y >> s.optimal_length)) {
      fail(file, line_number,
           "expected 9 fields: bucket map width height start_x start_y goal_x goal_y "
           "optimal_length");
    }
    scenarios.push_back(std::move(s));
  }
  return scenarios;
}

}  // namespace omniflow::planning
