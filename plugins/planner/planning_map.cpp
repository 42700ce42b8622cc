#include "planning_map.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

namespace omniflow::planning {

PlanningMap::Disc PlanningMap::make_disc(double radius) {
  Disc disc;
  radius = std::max(radius, 0.0);
  disc.reach = static_cast<int>(std::floor(radius));
  for (int dy = -disc.reach; dy <= disc.reach; ++dy) {
    // The same test as inflate(), so that both agree on every cell of the rim.
    int half = disc.reach;
    while (half > 0 && !(half * half + dy * dy <= radius * radius))
      --half;
    disc.half_row.push_back(half);
    disc.cells += static_cast<std::size_t>(2 * half + 1);
  }
  return disc;
}

PlanningMap::PlanningMap(int width, int height, const PlanningRules& rules)
    : rules_(rules),
      near_layer_(!rules.unknown_is_blocked && rules.unknown_near_blocked_cells > 0.0),
      clearance_layer_(rules.clearance_cells > 0.0 && rules.clearance_penalty > 0.0F),
      near_disc_(make_disc(rules.unknown_near_blocked_cells)),
      inflation_disc_(make_disc(rules.inflation_cells)),
      clearance_disc_(make_disc(rules.clearance_cells)),
      // The starting values are those for which every layer is empty, so nothing is counted
      // here: all unknown where unknown cells are free (a map being built then changes only
      // what has been seen), all free otherwise.
      values_(static_cast<std::size_t>(width) * static_cast<std::size_t>(height),
              rules.unknown_is_blocked ? 0 : kUnknown),
      near_counts_(near_layer_ ? values_.size() : 0, 0),
      inflation_counts_(values_.size(), 0),
      clearance_counts_(clearance_layer_ ? values_.size() : 0, 0),
      band_(clearance_layer_ ? values_.size() : 0, 0),
      mapped_(width, height),
      searched_(width, height),
      search_(std::make_unique<GridSearch>(searched_)),
      marks_(values_.size(), 0),
      row_changes_((static_cast<std::size_t>(width) + 1) * static_cast<std::size_t>(height), 0),
      row_spans_(static_cast<std::size_t>(height), {width + 1, -1}) {}

bool PlanningMap::mark(std::size_t cell) {
  if (marks_[cell] == stamp_) return false;
  marks_[cell] = stamp_;
  return true;
}

bool PlanningMap::mapped_value(std::size_t cell) const {
  const std::uint8_t value = values_[cell];
  if (value_blocked(value)) return true;
  return near_layer_ && value == kUnknown &&
         near_counts_[cell] >= rules_.unknown_near_blocked_min_cells;
}

void PlanningMap::add_discs(const Disc& disc, std::vector<std::uint32_t>& counts,
                            std::span<const std::uint32_t> cells, std::span<const int> deltas,
                            std::uint32_t threshold, std::vector<std::uint32_t>& crossed) {
  const int w = width();
  const int h = height();
  const auto stride = static_cast<std::size_t>(w) + 1;
  // Each disc as its rows' start and end, +delta at the first cell, -delta after the last.
  dirty_rows_.clear();
  for (std::size_t k = 0; k < cells.size(); ++k) {
    const int x = static_cast<int>(cells[k] % static_cast<std::uint32_t>(w));
    const int y = static_cast<int>(cells[k] / static_cast<std::uint32_t>(w));
    for (int dy = -disc.reach; dy <= disc.reach; ++dy) {
      const int row = y + dy;
      if (row < 0 || row >= h) continue;
      const int half = disc.half_row[static_cast<std::size_t>(dy + disc.reach)];
      const int first = std::max(0, x - half);
      const int end = std::min(w - 1, x + half) + 1;
      std::int32_t* changes = row_changes_.data() + static_cast<std::size_t>(row) * stride;
      changes[first] += deltas[k];
      changes[end] -= deltas[k];
      RowSpan& span = row_spans_[static_cast<std::size_t>(row)];
      if (span.first > span.end) dirty_rows_.push_back(row);
      span.first = std::min(span.first, first);
      span.end = std::max(span.end, end);
    }
  }
  // Then one running sum along each row touched: every count changes once, by its net change,
  // and a cell whose discs came and went in the same update is not reported.
  for (const int row : dirty_rows_) {
    RowSpan& span = row_spans_[static_cast<std::size_t>(row)];
    std::int32_t* changes = row_changes_.data() + static_cast<std::size_t>(row) * stride;
    const std::size_t base = static_cast<std::size_t>(row) * static_cast<std::size_t>(w);
    std::int32_t running = 0;
    for (int x = span.first; x < span.end; ++x) {
      running += changes[x];
      changes[x] = 0;
      if (running == 0) continue;
      const std::size_t at = base + static_cast<std::size_t>(x);
      const std::uint32_t before = counts[at];
      const std::uint32_t after = before + static_cast<std::uint32_t>(running);
      counts[at] = after;
      if ((before >= threshold) != (after >= threshold) && mark(at))
        crossed.push_back(static_cast<std::uint32_t>(at));
    }
    changes[span.end] = 0;
    span = {w + 1, -1};
  }
}

template <class Source>
void PlanningMap::recount(const Disc& disc, std::vector<std::uint32_t>& counts, Source&& source) {
  const int w = width();
  const int h = height();
  const auto stride = static_cast<std::size_t>(w) + 1;
  prefix_.resize(stride * static_cast<std::size_t>(h));
  for (int y = 0; y < h; ++y) {
    std::uint32_t* line = prefix_.data() + static_cast<std::size_t>(y) * stride;
    line[0] = 0;
    for (int x = 0; x < w; ++x) {
      line[x + 1] = line[x] + (source(static_cast<std::size_t>(y) * static_cast<std::size_t>(w) +
                                      static_cast<std::size_t>(x))
                                   ? 1U
                                   : 0U);
    }
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      std::uint32_t sum = 0;
      for (int dy = -disc.reach; dy <= disc.reach; ++dy) {
        const int row = y + dy;
        if (row < 0 || row >= h) continue;
        const int half = disc.half_row[static_cast<std::size_t>(dy + disc.reach)];
        const std::uint32_t* line = prefix_.data() + static_cast<std::size_t>(row) * stride;
        sum += line[std::min(w - 1, x + half) + 1] - line[std::max(0, x - half)];
      }
      counts[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) +
             static_cast<std::size_t>(x)] = sum;
    }
  }
}

std::size_t PlanningMap::update(std::span<const std::uint8_t> values) {
  const std::size_t cells = values_.size();
  if (values.size() != cells) {
    throw std::invalid_argument(fmt::format("planning map of {}x{} cells given {} values", width(),
                                            height(), values.size()));
  }
  changed_values_.clear();
  // Eight cells at a time: most of a map being built is the same as last time.
  std::size_t i = 0;
  for (; i + 8 <= cells; i += 8) {
    std::uint64_t now = 0, before = 0;
    std::memcpy(&now, values.data() + i, 8);
    std::memcpy(&before, values_.data() + i, 8);
    if (now == before) continue;
    for (std::size_t k = i; k < i + 8; ++k) {
      if (values[k] != values_[k]) changed_values_.push_back(static_cast<std::uint32_t>(k));
    }
  }
  for (; i < cells; ++i) {
    if (values[i] != values_[i]) changed_values_.push_back(static_cast<std::uint32_t>(i));
  }
  if (changed_values_.empty()) return 0;
  auto next_stamp = [&] {
    if (++stamp_ == 0) {  // wrapped: clear once, so that no old mark looks current
      std::fill(marks_.begin(), marks_.end(), 0);
      stamp_ = 1;
    }
  };
  auto recount_is_cheaper = [&](std::size_t changes, const Disc& disc) {
    return changes * disc.cells > cells * static_cast<std::size_t>(2 * disc.reach + 1);
  };

  // A layer counted anew may have changed any cell; otherwise only its candidates.
  bool every_cell = false;
  auto for_each_candidate = [&](auto&& visit) {
    if (every_cell) {
      for (std::size_t i = 0; i < cells; ++i)
        visit(i);
    } else {
      for (const std::uint32_t i : candidates_)
        visit(i);
    }
  };

  // Layer 1: the counts of blocked values near each cell, and which cells may change mapped().
  next_stamp();
  candidates_.clear();
  if (near_layer_) {
    std::size_t changes = 0;
    for (const std::uint32_t i : changed_values_)
      changes += value_blocked(values_[i]) != value_blocked(values[i]) ? 1 : 0;
    if (recount_is_cheaper(changes, near_disc_)) {
      std::copy(values.begin(), values.end(), values_.begin());
      recount(near_disc_, near_counts_, [&](std::size_t i) { return value_blocked(values_[i]); });
      every_cell = true;
    } else {
      flip_cells_.clear();
      flip_deltas_.clear();
      for (const std::uint32_t i : changed_values_) {
        const bool before = value_blocked(values_[i]);
        const bool after = value_blocked(values[i]);
        if (before == after) continue;
        flip_cells_.push_back(i);
        flip_deltas_.push_back(after ? 1 : -1);
      }
      add_discs(near_disc_, near_counts_, flip_cells_, flip_deltas_,
                rules_.unknown_near_blocked_min_cells, candidates_);
    }
  }
  for (const std::uint32_t i : changed_values_) {
    values_[i] = values[i];
    if (mark(i)) candidates_.push_back(i);
  }
  mapped_flips_.clear();
  auto remap = [&](std::size_t i) {
    const bool blocked = mapped_value(i);
    const Cell c = mapped_.cell(i);
    if (blocked == mapped_.blocked(c)) return;
    mapped_.set_blocked(c, blocked);
    mapped_flips_.push_back(static_cast<std::uint32_t>(i));
  };
  for_each_candidate(remap);

  // Layers 2 and 3 count the mapped cells within a disc of each cell, anew or from the mapped
  // cells that flipped; true when counted anew (then any cell may have changed).
  auto count_mapped = [&](const Disc& disc, std::vector<std::uint32_t>& counts) {
    next_stamp();
    candidates_.clear();
    if (recount_is_cheaper(mapped_flips_.size(), disc)) {
      recount(disc, counts, [&](std::size_t i) { return mapped_.blocked(mapped_.cell(i)); });
      return true;
    }
    flip_deltas_.clear();
    for (const std::uint32_t i : mapped_flips_)
      flip_deltas_.push_back(mapped_.blocked(mapped_.cell(i)) ? 1 : -1);
    add_discs(disc, counts, mapped_flips_, flip_deltas_, 1, candidates_);
    return false;
  };

  // Layer 2: inflation by the robot's radius.
  every_cell = count_mapped(inflation_disc_, inflation_counts_);
  searched_changes_.clear();
  auto research = [&](std::size_t i) {
    const bool blocked = inflation_counts_[i] > 0;
    const Cell c = searched_.cell(i);
    if (blocked == searched_.blocked(c)) return;
    searched_.set_blocked(c, blocked);
    searched_changes_.push_back(c);
  };
  for_each_candidate(research);

  // The search: updated in place, or built anew when most of the grid changed (a first map),
  // where a new build is the cheaper of the two. Either answers every query the same way.
  const bool rebuilt = searched_changes_.size() > cells / 4;
  if (rebuilt) {
    search_ = std::make_unique<GridSearch>(searched_);
  } else if (!searched_changes_.empty()) {
    search_->update(searched_changes_);
  }

  // Layer 3: the clearance band, the search's penalties. A new search starts with none, so
  // then every cell of the band is set again.
  std::size_t band_changes = 0;
  if (clearance_layer_) {
    every_cell = count_mapped(clearance_disc_, clearance_counts_) || rebuilt;
    for_each_candidate([&](std::size_t i) {
      const std::uint8_t near = clearance_counts_[i] > 0 ? 1 : 0;
      if (near != band_[i]) {
        band_[i] = near;
        search_->set_penalty(searched_.cell(i), near != 0 ? rules_.clearance_penalty : 0.0F);
        ++band_changes;
      } else if (rebuilt && near != 0) {
        search_->set_penalty(searched_.cell(i), rules_.clearance_penalty);
      }
    });
  }
  return searched_changes_.size() + band_changes;
}

}  // namespace omniflow::planning
