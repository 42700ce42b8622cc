// Planner benchmark: the paper's Fig. 10 (list A*, heap A*, Dijkstra on warehouse-like grids of
// 168x120, 336x240 and 672x480 cells), then our heap A*, JPS and Dijkstra against Boost.Graph's
// astar_search on the same queries and on the MovingAI warehouse and 512x512 maps.
// Prints a table; asserts nothing, except that every method finds the same lengths.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <queue>
#include <random>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>
#include <boost/graph/adjacency_list.hpp>
#include <boost/graph/astar_search.hpp>

#include "grid_search.hpp"

namespace {

using namespace omniflow::planning;

/// Rows of shelves two cells deep separated by aisles, with cross aisles, walls around, and a few
/// seeded random pallets in the aisles: the layout the paper's robot drives in.
Grid warehouse(int width, int height, std::uint64_t seed) {
  Grid grid(width, height);
  std::mt19937_64 random(seed);
  for (int x = 0; x < width; ++x) {
    grid.set_blocked({x, 0}, true);
    grid.set_blocked({x, height - 1}, true);
  }
  for (int y = 0; y < height; ++y) {
    grid.set_blocked({0, y}, true);
    grid.set_blocked({width - 1, y}, true);
  }
  const int shelf_length = 20;
  const int cross_aisle = 4;
  for (int y = 4; y + 2 < height - 3; y += 5) {  // 2 shelf rows, 3 aisle rows
    for (int x = 4; x < width - 4; x += shelf_length + cross_aisle) {
      for (int dx = 0; dx < shelf_length && x + dx < width - 4; ++dx) {
        grid.set_blocked({x + dx, y}, true);
        grid.set_blocked({x + dx, y + 1}, true);
      }
    }
  }
  std::uniform_int_distribution<int> column(1, width - 2);
  std::uniform_int_distribution<int> row(1, height - 2);
  for (int k = 0; k < width * height / 200; ++k)
    grid.set_blocked({column(random), row(random)}, true);
  return grid;
}

struct Query {
  Cell start;
  Cell goal;
};

std::vector<Query> random_queries(const Grid& grid, int count, std::uint64_t seed) {
  std::mt19937_64 random(seed);
  std::uniform_int_distribution<int> column(0, grid.width() - 1);
  std::uniform_int_distribution<int> row(0, grid.height() - 1);
  GridSearch search(grid);
  std::vector<Query> queries;
  while (static_cast<int>(queries.size()) < count) {
    const Cell a{column(random), row(random)};
    const Cell b{column(random), row(random)};
    if (grid.blocked(a) || grid.blocked(b) || a == b) continue;
    if (search.jump_point_search(a, b).status != PlanStatus::kFound) continue;
    queries.push_back({a, b});
  }
  return queries;
}

/// Algorithm 1 to the letter, for Fig. 10 like for like: a binary-heap open set (an improved
/// node is removed, line 14: here marked and skipped when popped), a hash-table closed set, the
/// Manhattan h the paper names (inadmissible with diagonal steps), the loop ending as soon as
/// End enters the open set (line 5), and "can't find path" whenever an expanded node has no
/// neighbour left to count (lines 9-25). The path is End's chain of fathers at that moment.
struct LiteralResult {
  bool found = false;
  double length = 0.0;
};
LiteralResult literal_algorithm1(const Grid& grid, Cell start, Cell end, bool count_test = true) {
  const auto h = [&](Cell c) {
    return static_cast<double>(std::abs(c.x - end.x) + std::abs(c.y - end.y));
  };
  const auto index = [&](Cell c) { return static_cast<int>(grid.index(c)); };
  std::unordered_map<int, double> g;
  std::unordered_map<int, int> father;
  std::unordered_set<int> open, closed;
  using Entry = std::pair<double, int>;  // f, node
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> heap;
  g[index(start)] = 0.0;
  heap.push({h(start), index(start)});
  open.insert(index(start));
  while (open.count(index(end)) == 0) {
    int i = -1;
    while (!heap.empty()) {  // the min-f node still in open
      const auto [f, node] = heap.top();
      heap.pop();
      if (open.count(node) != 0 && f == g[node] + h({node % grid.width(), node / grid.width()})) {
        i = node;
        break;
      }
    }
    if (i < 0) return {};  // open ran empty: the pseudocode has no line for it
    open.erase(i);
    closed.insert(i);
    const Cell ci{i % grid.width(), i / grid.width()};
    int count = 0;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0) continue;
        const Cell cj{ci.x + dx, ci.y + dy};
        if (grid.blocked(cj)) continue;
        if (dx != 0 && dy != 0 &&
            (grid.blocked({ci.x + dx, ci.y}) || grid.blocked({ci.x, ci.y + dy})))
          continue;
        const int j = index(cj);
        if (closed.count(j) != 0) continue;
        ++count;
        const double cost = g[i] + (dx != 0 && dy != 0 ? std::sqrt(2.0) : 1.0);
        if (open.count(j) != 0 && cost < g[j]) open.erase(j);
        if (open.count(j) == 0 && closed.count(j) == 0) {
          open.insert(j);
          g[j] = cost;
          heap.push({cost + h(cj), j});
          father[j] = i;
        }
      }
    }
    if (count_test && count == 0) return {};  // "can't find path"
  }
  LiteralResult result{true, 0.0};
  for (int node = index(end); node != index(start); node = father[node]) {
    const int previous = father[node];
    const int dx = node % grid.width() - previous % grid.width();
    const int dy = node / grid.width() - previous / grid.width();
    result.length += dx != 0 && dy != 0 ? std::sqrt(2.0) : 1.0;
  }
  return result;
}

/// The same 8-connected, no-corner-cutting grid as a Boost graph, built once per map (untimed).
class BoostGrid final {
 public:
  using Graph =
      boost::adjacency_list<boost::vecS, boost::vecS, boost::directedS, boost::no_property,
                            boost::property<boost::edge_weight_t, double>>;
  using Vertex = boost::graph_traits<Graph>::vertex_descriptor;

  explicit BoostGrid(const Grid& grid) : grid_(grid), graph_(grid.cell_count()) {
    for (int y = 0; y < grid.height(); ++y) {
      for (int x = 0; x < grid.width(); ++x) {
        if (grid.blocked({x, y})) continue;
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            if (dx == 0 && dy == 0) continue;
            const Cell n{x + dx, y + dy};
            if (grid.blocked(n)) continue;
            if (dx != 0 && dy != 0 && (grid.blocked({x + dx, y}) || grid.blocked({x, y + dy})))
              continue;
            boost::add_edge(grid.index({x, y}), grid.index(n),
                            dx != 0 && dy != 0 ? std::sqrt(2.0) : 1.0, graph_);
          }
        }
      }
    }
    predecessors_.resize(grid.cell_count());
    distances_.resize(grid.cell_count());
  }

  double search(Cell start, Cell goal) {
    struct Found {};
    struct Heuristic : boost::astar_heuristic<Graph, double> {
      const Grid* grid;
      Cell goal;
      double operator()(Vertex v) const {
        return heuristic(grid->cell(v), goal, Connectivity::kEight);
      }
    } h;
    h.grid = &grid_;
    h.goal = goal;
    struct Visitor : boost::default_astar_visitor {
      Vertex goal;
      std::size_t* examined;
      void examine_vertex(Vertex v, const Graph&) const {
        ++*examined;
        if (v == goal) throw Found{};
      }
    } visitor;
    visitor.goal = grid_.index(goal);
    visitor.examined = &examined_;
    try {
      boost::astar_search(graph_, grid_.index(start), h,
                          boost::predecessor_map(predecessors_.data())
                              .distance_map(distances_.data())
                              .visitor(visitor));
    } catch (const Found&) {
      return distances_[grid_.index(goal)];
    }
    return -1.0;
  }
  /// Vertices examined (taken from the open set) since construction.
  std::size_t examined() const { return examined_; }

 private:
  std::size_t examined_ = 0;
  const Grid& grid_;
  Graph graph_;
  std::vector<Vertex> predecessors_;
  std::vector<double> distances_;
};

struct Timing {
  double mean_us = 0;
  double mean_memory_kib = 0;
  double mean_expanded = 0;
};

/// Passes over each query set; the fastest pass counts. A shared VM's other tenants only ever
/// add time, so the minimum is the figure that repeats from run to run.
int g_passes = 3;

Timing time_queries(const std::vector<Query>& queries, const std::vector<double>& expected,
                    const std::function<PlanResult(const Query&)>& plan, const char* name) {
  const double n = static_cast<double>(queries.size());
  Timing best{std::numeric_limits<double>::infinity(), 0, 0};
  for (int pass = 0; pass < g_passes; ++pass) {
    double seconds = 0;
    double memory = 0;
    double expanded = 0;
    for (std::size_t k = 0; k < queries.size(); ++k) {
      const auto begin = std::chrono::steady_clock::now();
      const PlanResult result = plan(queries[k]);
      seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
      memory += static_cast<double>(result.stats.memory_bytes);
      expanded += static_cast<double>(result.stats.expanded);
      if (!expected.empty() &&
          std::abs(result.length - expected[k]) > 1e-6 * std::max(1.0, expected[k])) {
        fmt::print(stderr, "MISMATCH: {} query {} length {} expected {}\n", name, k, result.length,
                   expected[k]);
        std::exit(1);
      }
    }
    if (seconds / n * 1e6 < best.mean_us)
      best = {seconds / n * 1e6, memory / n / 1024.0, expanded / n};
  }
  return best;
}

Timing time_boost(BoostGrid& boost_grid, const std::vector<Query>& queries,
                  const std::vector<double>& expected) {
  const double n = static_cast<double>(queries.size());
  double best = std::numeric_limits<double>::infinity();
  for (int pass = 0; pass < g_passes; ++pass) {
    double seconds = 0;
    for (std::size_t k = 0; k < queries.size(); ++k) {
      const auto begin = std::chrono::steady_clock::now();
      const double length = boost_grid.search(queries[k].start, queries[k].goal);
      seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
      if (std::abs(length - expected[k]) > 1e-6 * std::max(1.0, expected[k])) {
        fmt::print(stderr, "MISMATCH: boost query {} length {} expected {}\n", k, length,
                   expected[k]);
        std::exit(1);
      }
    }
    best = std::min(best, seconds / n * 1e6);
  }
  return {best, 0, static_cast<double>(boost_grid.examined()) / n / g_passes};
}

/// One map's speed-ups, for the summary against the goals.
struct Ratios {
  std::string map;
  bool is_512 = false;
  double astar_vs_boost = 0;
  double jps_vs_astar = 0;
  double jps_plus_vs_astar = 0;
};
std::vector<Ratios> g_ratios;

void row(const std::string& map, std::size_t queries, const char* method, const Timing& t,
         double baseline_us) {
  fmt::print("  {:<28} {:>7} {:<26} {:>12.1f} {:>9.2f}x {:>12.0f} {:>10.0f} {:>9.1f}\n", map,
             queries, method, t.mean_us, baseline_us / t.mean_us, t.mean_memory_kib,
             t.mean_expanded, t.mean_us * 1000.0 / std::max(1.0, t.mean_expanded));
}

void compare(const std::string& name, const Grid& grid, const std::vector<Query>& queries,
             bool with_list) {
  GridSearch search(grid);
  std::vector<double> expected;
  for (const auto& q : queries)
    expected.push_back(search.astar(q.start, q.goal, Connectivity::kEight).length);
  auto astar = [&](const Query& q) { return search.astar(q.start, q.goal, Connectivity::kEight); };
  auto hashed = [&](const Query& q) {
    return search.astar(q.start, q.goal, Connectivity::kEight, ClosedSet::kHashed);
  };
  auto lazy = [&](const Query& q) {
    return search.astar(q.start, q.goal, Connectivity::kEight, ClosedSet::kIndexed,
                        HeapUpdate::kLazyDeletion);
  };
  auto dijkstra = [&](const Query& q) {
    return search.dijkstra(q.start, q.goal, Connectivity::kEight);
  };
  auto list = [&](const Query& q) {
    return search.astar_list(q.start, q.goal, Connectivity::kEight);
  };
  auto jps = [&](const Query& q) { return search.jump_point_search(q.start, q.goal); };
  auto jps_plus = [&](const Query& q) { return search.jump_point_search_plus(q.start, q.goal); };
  const Timing heap = time_queries(queries, expected, astar, "heap A*");
  BoostGrid boost_grid(grid);
  const Timing peer = time_boost(boost_grid, queries, expected);
  row(name, queries.size(), "Boost.Graph astar_search", peer, peer.mean_us);
  row(name, queries.size(), "heap A*, indexed closed", heap, peer.mean_us);
  row(name, queries.size(), "heap A*, lazy deletion",
      time_queries(queries, expected, lazy, "lazy deletion"), peer.mean_us);
  row(name, queries.size(), "heap A*, hashed closed",
      time_queries(queries, expected, hashed, "hashed"), peer.mean_us);
  const Timing jps_timing = time_queries(queries, expected, jps, "JPS");
  row(name, queries.size(), "JPS (online scan)", jps_timing, peer.mean_us);
  const auto table_begin = std::chrono::steady_clock::now();
  search.jump_point_search_plus(queries.front().start, queries.front().goal);  // builds the table
  const double table_ms =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - table_begin).count() * 1e3;
  const Timing jps_plus_timing = time_queries(queries, expected, jps_plus, "JPS+");
  row(name, queries.size(), "JPS+ (jump table)", jps_plus_timing, peer.mean_us);
  fmt::print("  {:<28} {:>7} {:<26} table {:.1f} ms to build, {:.0f} KiB per map\n", "", "", "",
             table_ms, static_cast<double>(search.jump_table_bytes()) / 1024.0);
  g_ratios.push_back({name, grid.width() == 512 && grid.height() == 512,
                      peer.mean_us / heap.mean_us, heap.mean_us / jps_timing.mean_us,
                      heap.mean_us / jps_plus_timing.mean_us});
  row(name, queries.size(), "Dijkstra (heap)",
      time_queries(queries, expected, dijkstra, "Dijkstra"), peer.mean_us);
  if (with_list)
    row(name, queries.size(), "list A* (paper baseline)",
        time_queries(queries, expected, list, "list"), peer.mean_us);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"omniflow planner benchmark"};
  std::string data = std::string(OMNIFLOW_SOURCE_DIR) + "/../shared/data/movingai";
  int movingai_queries = 200;
  std::string only;
  app.add_option("--movingai", data, "MovingAI data directory");
  app.add_option("--passes", g_passes, "Passes over each query set; the fastest counts")
      ->check(CLI::PositiveNumber);
  app.add_option("--only", only,
                 "Run only the comparison rows of maps whose name contains this text (skips the "
                 "Fig. 10 table)");
  app.add_option("--movingai-queries", movingai_queries,
                 "Queries per MovingAI map (the longest ones)");
  CLI11_PARSE(app, argc, argv);

  fmt::print(
      "Planner benchmark: 8-connected, no corner cutting, octile heuristic; mean time per query\n");
  const auto selected = [&](const std::string& name) {
    return only.empty() || name.find(only) != std::string::npos;
  };
  if (only.empty()) {
    fmt::print(
        "\nFig. 10 reproduction: warehouse-like grids (seed 7), 50 fixed start/goal pairs each\n");
    fmt::print("  {:<14} {:>14} {:>14} {:>14} {:>12} {:>14}   {:<34} {}\n", "grid", "list A* us",
               "heap A* us", "Dijkstra us", "heap/list", "Dijkstra/list", "Algorithm 1 as printed",
               "without its count == 0 test");
  }
  std::vector<std::pair<std::string, Grid>> fig10;
  for (auto [w, h] : {std::pair{168, 120}, std::pair{336, 240}, std::pair{672, 480}}) {
    Grid grid = warehouse(w, h, 7);
    if (!only.empty()) {
      fig10.emplace_back(fmt::format("warehouse {}x{}", w, h), std::move(grid));
      continue;
    }
    const auto queries = random_queries(grid, 50, 11);
    GridSearch search(grid);
    std::vector<double> expected;
    for (const auto& q : queries)
      expected.push_back(search.jump_point_search(q.start, q.goal).length);
    const Timing list = time_queries(
        queries, expected,
        [&](const Query& q) { return search.astar_list(q.start, q.goal, Connectivity::kEight); },
        "list");
    const Timing heap = time_queries(
        queries, expected,
        [&](const Query& q) { return search.astar(q.start, q.goal, Connectivity::kEight); },
        "heap");
    const Timing dijkstra = time_queries(
        queries, expected,
        [&](const Query& q) { return search.dijkstra(q.start, q.goal, Connectivity::kEight); },
        "dijkstra");
    // Algorithm 1 as printed, and without its count == 0 test (Manhattan's h alone): timed the
    // same way, and scored against the optimal lengths.
    struct Literal {
      double us = std::numeric_limits<double>::infinity();
      int false_no_path = 0, found = 0;
      double excess_sum = 0.0, excess_max = 0.0;
    };
    auto literal = [&](bool count_test) {
      Literal best;
      for (int pass = 0; pass < g_passes; ++pass) {
        Literal l;
        const auto begin = std::chrono::steady_clock::now();
        for (std::size_t k = 0; k < queries.size(); ++k) {
          const LiteralResult r =
              literal_algorithm1(grid, queries[k].start, queries[k].goal, count_test);
          if (!r.found) {
            ++l.false_no_path;  // every query has a path (random_queries checks)
            continue;
          }
          ++l.found;
          const double excess = r.length / expected[k] - 1.0;
          l.excess_sum += excess;
          l.excess_max = std::max(l.excess_max, excess);
        }
        l.us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - begin)
                   .count() /
               static_cast<double>(queries.size());
        if (l.us < best.us) best = l;
      }
      return best;
    };
    const Literal printed = literal(true), manhattan = literal(false);
    auto cell = [&](const Literal& l) {
      return fmt::format("{:.1f} us, {} of {}, {:.1f} % / {:.1f} %", l.us, l.false_no_path,
                         queries.size(), l.found > 0 ? 100.0 * l.excess_sum / l.found : 0.0,
                         100.0 * l.excess_max);
    };
    fmt::print("  {:<14} {:>14.1f} {:>14.1f} {:>14.1f} {:>12.3f} {:>14.2f}   {:<34} {}\n",
               fmt::format("{}x{}", w, h), list.mean_us, heap.mean_us, dijkstra.mean_us,
               heap.mean_us / list.mean_us, dijkstra.mean_us / list.mean_us, cell(printed),
               cell(manhattan));
    fig10.emplace_back(fmt::format("warehouse {}x{}", w, h), std::move(grid));
  }
  if (only.empty())
    fmt::print(
        "  (the paper: heap A* about 1/5 of list A*, Dijkstra about 10x list A*; Algorithm 1:\n"
        "   hashed closed set, Manhattan h, stops when End enters open, count == 0 gives up; each\n"
        "   cell: time per query, false 'no path' of 50, its paths longer than the optimal by\n"
        "   mean / worst over those it found)\n");

  fmt::print(
      "\nAgainst the library peer (speed-up relative to Boost.Graph; memory = search state per "
      "query)\n");
  fmt::print("  {:<28} {:>7} {:<26} {:>12} {:>10} {:>12} {:>10} {:>9}\n", "map", "queries",
             "method", "us/query", "vs Boost", "KiB/query", "expanded", "ns/exp");
  for (std::size_t k = 0; k < fig10.size(); ++k) {
    if (!selected(fig10[k].first)) continue;
    compare(fig10[k].first, fig10[k].second, random_queries(fig10[k].second, 50, 11), false);
  }
  const std::filesystem::path dir(data);
  if (!std::filesystem::is_directory(dir)) {
    fmt::print("\n(MovingAI data not found at {}; those rows skipped)\n", data);
    return 0;
  }
  for (const char* scen :
       {"warehouse-10-20-10-2-1-random-1.scen", "warehouse-20-40-10-2-2-random-1.scen",
        "random512-10-0.map.scen", "8room_000.map.scen", "maze512-1-0.map.scen"}) {
    if (!selected(scen)) continue;
    auto scenarios = load_movingai_scenarios(dir / "scen" / scen);
    const Grid grid =
        load_movingai_map(dir / "maps" / std::filesystem::path(scenarios.front().map).filename());
    // The longest queries: the hardest ones, where the methods differ most.
    std::sort(scenarios.begin(), scenarios.end(), [](const Scenario& a, const Scenario& b) {
      return a.optimal_length > b.optimal_length;
    });
    std::vector<Query> queries;
    for (int k = 0; k < movingai_queries && k < static_cast<int>(scenarios.size()); ++k) {
      queries.push_back({scenarios[static_cast<std::size_t>(k)].start,
                         scenarios[static_cast<std::size_t>(k)].goal});
    }
    compare(std::filesystem::path(scenarios.front().map).stem().string(), grid, queries, false);
  }
  fmt::print("\nAgainst the goals of issue 3 (speed-up, fastest of {} passes)\n", g_passes);
  fmt::print("  {:<28} {:>18} {:>16} {:>17}\n", "map", "heap A* / Boost", "JPS / heap A*",
             "JPS+ / heap A*");
  for (const auto& r : g_ratios) {
    fmt::print("  {:<28} {:>17.2f}x {:>15.2f}x {:>16.2f}x{}\n", r.map, r.astar_vs_boost,
               r.jps_vs_astar, r.jps_plus_vs_astar, r.is_512 ? "   (512x512)" : "");
  }
  fmt::print("  goals: heap A* / Boost >= 3; JPS / heap A* >= 10 on the 512x512 maps\n");
  return 0;
}
