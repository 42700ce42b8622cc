#include "omniflow/replay.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>

#include <fmt/format.h>

#include "omniflow/message_types.hpp"

namespace omniflow {
namespace {

/// A recorded stream of one output port, decoded on the fly.
struct Feed {
  std::string port;
  std::string channel;  ///< "node.port", for messages.
  const MessageTypeInfo* type = nullptr;
  std::vector<const mcap::Message*> messages;  ///< In time order.
};

/// Feeds by node name, handed from Replay to the player nodes it makes the scheduler create
/// (the scheduler creates nodes through a descriptor with no arguments).
std::mutex g_feeds_mutex;
std::map<std::string, std::vector<Feed>>* g_feeds = nullptr;

/// Plays recorded outputs back: at each instant it publishes the messages recorded at that
/// logical time, decoded straight into the output slots.
class Player final : public Node {
 public:
  Status configure(ConfigureContext& context) override {
    {
      std::lock_guard lock(g_feeds_mutex);
      if (g_feeds == nullptr) return Status::error("replay player created outside a replay");
      feeds_ = std::move((*g_feeds)[std::string(context.node_name())]);
    }
    for (Feed& feed : feeds_)
      outputs_.push_back(context.output_binding(feed.port, feed.type->name));
    next_.assign(feeds_.size(), 0);
    return Status::ok();
  }
  Status tick(const TickContext& context) override {
    for (std::size_t f = 0; f < feeds_.size(); ++f) {
      const Feed& feed = feeds_[f];
      std::size_t& next = next_[f];
      if (next >= feed.messages.size()) continue;
      const mcap::Message& m = *feed.messages[next];
      if (static_cast<std::int64_t>(m.log_time_ns) > context.time_ns) continue;
      if (static_cast<std::int64_t>(m.log_time_ns) < context.time_ns) {
        return Status::error(
            fmt::format("recorded message at {} ns on '{}' falls between "
                        "instants: the log is from another base rate",
                        m.log_time_ns, feed.port));
      }
      try {
        feed.type->deserialize(m.data, outputs_[f]->pending);
      } catch (const std::runtime_error& e) {
        // The log's own damage, named as `log export` names it: channel, message, cause.
        return Status::error(
            fmt::format("recorded message {} of '{}' (at {:.6f} s) does not "
                        "decode: {}",
                        next, feed.channel, static_cast<double>(m.log_time_ns) * 1e-9, e.what()));
      }
      outputs_[f]->published = true;
      ++next;
    }
    return Status::ok();
  }

 private:
  std::vector<Feed> feeds_;
  std::vector<OutputBinding*> outputs_;
  std::vector<std::size_t> next_;
};

const PluginDescriptor kPlayerDescriptor{kPluginAbiVersion,
                                         sizeof(PluginDescriptor),
                                         "omniflow.replay",
                                         "1.0.0",
                                         "Plays recorded outputs back",
                                         nullptr,
                                         0,
                                         nullptr,
                                         0,
                                         []() -> Node* { return new Player(); },
                                         [](Node* node) { delete node; }};

std::string schema_hash(const MessageTypeInfo& type) {
  const std::string idl = type.idl_schema();
  return fmt::format("{:016x}", XXH3_64bits(idl.data(), idl.size()));
}

/// Names the first leaf that differs, with both values and their difference.
std::string describe_difference(const MessageTypeInfo& type, const std::vector<std::uint8_t>& a,
                                const std::vector<std::uint8_t>& b) {
  auto left = type.make_storage(1);
  auto right = type.make_storage(1);
  try {
    type.deserialize(a, left->slot(0));
    type.deserialize(b, right->slot(0));
  } catch (const std::runtime_error& e) {
    return fmt::format("does not decode: {}", e.what());
  }
  const auto recorded = type.flatten(left->slot(0), true);
  const auto replayed = type.flatten(right->slot(0), true);
  for (std::size_t k = 0; k < std::min(recorded.size(), replayed.size()); ++k) {
    const double r = recorded[k].value, p = replayed[k].value;
    if (recorded[k].path != replayed[k].path) {
      return fmt::format("structure differs at field {}", recorded[k].path);
    }
    if (std::memcmp(&r, &p, sizeof r) == 0) continue;
    std::int64_t ulps = 0;
    if (std::isfinite(r) && std::isfinite(p)) {
      std::int64_t ir = 0, ip = 0;
      std::memcpy(&ir, &r, 8);
      std::memcpy(&ip, &p, 8);
      ulps = std::abs((ir < 0 ? INT64_MIN - ir : ir) - (ip < 0 ? INT64_MIN - ip : ip));
    }
    // ULPs tell a rounding difference from a real one; for counts and codes (every field is
    // flattened to a double) or a large change, the count of doubles between means nothing.
    const bool rounding_sized = ulps > 0 && ulps <= (std::int64_t{1} << 32);
    if (!rounding_sized) {
      return fmt::format("field {}: recorded {:.17g}, replayed {:.17g} (difference {:.3g})",
                         recorded[k].path, r, p, p - r);
    }
    return fmt::format("field {}: recorded {:.17g}, replayed {:.17g} (difference {:.3g}, {} ulp)",
                       recorded[k].path, r, p, p - r, ulps);
  }
  return recorded.size() != replayed.size() ? "sequence lengths differ" : "bytes differ";
}

}  // namespace

bool ReplayResult::identical() const {
  for (const auto& c : channels) {
    if (c.verified && (c.differing > 0 || c.recorded != c.replayed)) return false;
  }
  return true;
}

std::optional<Divergence> ReplayResult::first_divergence() const {
  std::optional<Divergence> first;
  for (const auto& c : channels) {
    if (c.first && (!first || c.first->time_ns < first->time_ns)) first = c.first;
  }
  return first;
}

/// Compares every recomputed message with the recorded one, in order, per channel.
class Replay::Verifier final : public MessageObserver {
 public:
  Verifier(const ResolvedGraph& graph, const mcap::Contents& log, bool verify)
      : graph_(&graph),
        verify_(verify),
        verdicts_(graph.channels.size()),
        recorded_(graph.channels.size()),
        next_(graph.channels.size(), 0) {
    std::map<std::string, std::uint16_t> by_topic;
    for (const auto& [id, channel] : log.channels)
      by_topic[channel.topic] = id;
    std::map<std::uint16_t, std::size_t> channel_of;
    for (std::size_t c = 0; c < graph.channels.size(); ++c) {
      verdicts_[c].channel = graph.channel_name(static_cast<int>(c));
      const auto it = by_topic.find(verdicts_[c].channel);
      if (it != by_topic.end()) channel_of[it->second] = c;
    }
    for (const auto& m : log.messages) {
      const auto it = channel_of.find(m.channel_id);
      if (it != channel_of.end()) recorded_[it->second].push_back(&m);
    }
  }

  /// The graph moves into the scheduler; the verifier follows it there.
  void attach(const ResolvedGraph& graph) { graph_ = &graph; }

  void mark(std::size_t channel, bool verified, std::string note) {
    verdicts_[channel].verified = verified && verify_;
    verdicts_[channel].note = std::move(note);
  }

  void on_publish(int channel, std::int64_t time_ns, const void* message) override {
    ChannelVerdict& verdict = verdicts_[static_cast<std::size_t>(channel)];
    ++verdict.replayed;
    if (!verdict.verified) return;
    const auto& recorded = recorded_[static_cast<std::size_t>(channel)];
    std::size_t& next = next_[static_cast<std::size_t>(channel)];
    if (next >= recorded.size()) {
      ++verdict.differing;
      if (!verdict.first) {
        verdict.first = Divergence{verdict.channel, time_ns, next,
                                   "an extra message: the recording has no more on this channel"};
      }
      ++next;
      return;
    }
    const mcap::Message& m = *recorded[next];
    const MessageTypeInfo& type = *graph_->channels[static_cast<std::size_t>(channel)].type;
    bytes_.resize(type.serialized_size(message));
    type.serialize(message, bytes_.data());
    const bool same_time = static_cast<std::int64_t>(m.log_time_ns) == time_ns;
    if (!same_time || bytes_ != m.data) {
      ++verdict.differing;
      if (!verdict.first) {
        verdict.first =
            Divergence{verdict.channel, time_ns, next,
                       same_time ? describe_difference(type, m.data, bytes_)
                                 : fmt::format("published at {:.6f} s, recorded at {:.6f} s",
                                               static_cast<double>(time_ns) * 1e-9,
                                               static_cast<double>(m.log_time_ns) * 1e-9)};
      }
    }
    ++next;
  }

  std::vector<ChannelVerdict> finish(std::int64_t end_ns) {
    for (std::size_t c = 0; c < verdicts_.size(); ++c) {
      ChannelVerdict& v = verdicts_[c];
      for (const mcap::Message* m : recorded_[c])
        v.recorded += static_cast<std::int64_t>(m->log_time_ns) <= end_ns ? 1 : 0;
      if (v.verified && v.replayed < v.recorded && !v.first) {
        const auto& missing = *recorded_[c][v.replayed];
        v.first = Divergence{v.channel, static_cast<std::int64_t>(missing.log_time_ns), v.replayed,
                             "a recorded message was not produced again"};
      }
    }
    return verdicts_;
  }

  bool recorded(std::size_t channel) const { return !recorded_[channel].empty(); }
  const std::vector<const mcap::Message*>& messages(std::size_t channel) const {
    return recorded_[channel];
  }

 private:
  const ResolvedGraph* graph_;
  bool verify_;
  std::vector<ChannelVerdict> verdicts_;
  std::vector<std::vector<const mcap::Message*>> recorded_;
  std::vector<std::size_t> next_;
  std::vector<std::uint8_t> bytes_;
};

Replay::Replay(ResolvedGraph graph, std::shared_ptr<const mcap::Contents> log, bool verify)
    : log_(std::move(log)) {
  // Which channels the log has, and with which schema.
  std::map<std::string, const mcap::Channel*> by_topic;
  for (const auto& [id, channel] : log_->channels)
    by_topic[channel.topic] = &channel;
  for (std::size_t c = 0; c < graph.channels.size(); ++c) {
    const auto it = by_topic.find(graph.channel_name(static_cast<int>(c)));
    if (it == by_topic.end()) continue;
    const auto hash = it->second->metadata.find("omniflow.schema_hash");
    if (hash == it->second->metadata.end() ||
        hash->second != schema_hash(*graph.channels[c].type)) {
      throw std::runtime_error(fmt::format(
          "channel '{}' was recorded with another schema of {} than this build's: the log "
          "predates a change to the message type; re-record it",
          it->first, graph.channels[c].type->name));
    }
  }
  auto verifier = std::make_unique<Verifier>(graph, *log_, verify);
  std::map<std::string, std::vector<Feed>> feeds;
  for (auto& node : graph.nodes) {
    bool connected = false;
    for (const auto& input : node.inputs)
      connected |= input.channel >= 0;
    if (!node.source && connected) continue;
    sources_.push_back(node.name);
    std::vector<Feed>& node_feeds = feeds[node.name];
    for (std::size_t k = 0; k < node.outputs.size(); ++k) {
      const auto channel = static_cast<std::size_t>(node.outputs[k]);
      const std::string name = graph.channel_name(static_cast<int>(channel));
      if (!verifier->recorded(channel) && by_topic.count(name) == 0) {
        throw std::runtime_error(fmt::format(
            "node '{}' is a source, but the log has no recording of its output '{}': record "
            "every channel, or at least the sources' outputs",
            node.name, name));
      }
      node_feeds.push_back({node.output_declarations[k]->name, name, graph.channels[channel].type,
                            verifier->messages(channel)});
      verifier->mark(channel, false, "source: played from the log");
    }
    // The node becomes a player: it runs at every instant, as a synchronous node, and reads
    // nothing, so its recorded outputs appear at their recorded instants.
    node.descriptor = &kPlayerDescriptor;
    node.plugin_name = "omniflow.replay";
    node.params = Parameters();
    node.period_ticks = 1;
    node.deadline_ticks = 0;
    node.trigger_input = -1;
  }
  for (std::size_t c = 0; c < graph.channels.size(); ++c) {
    const int producer = graph.channels[c].producer;
    const bool from_source =
        std::find(sources_.begin(), sources_.end(),
                  graph.nodes[static_cast<std::size_t>(producer)].name) != sources_.end();
    if (from_source) continue;
    if (verifier->recorded(c) || by_topic.count(graph.channel_name(static_cast<int>(c))) > 0) {
      verifier->mark(c, true, "");
    } else {
      verifier->mark(c, false, "not in the log: not compared");
    }
  }
  // The run ends with the log: after its last recorded instant, or, when data was lost,
  // before the first instant that may have a gap (a partial replay of what is whole).
  std::uint64_t last = 0;
  for (const auto& m : log_->messages)
    last = std::max(last, m.log_time_ns);
  std::int64_t end_ticks = static_cast<std::int64_t>(last) / graph.base_period_ns + 1;
  if (log_->whole_until_ns != UINT64_MAX) {
    end_ticks =
        std::min(end_ticks, static_cast<std::int64_t>(log_->whole_until_ns) / graph.base_period_ns);
  }
  if (end_ticks <= 0) throw std::runtime_error("the log holds no whole instant to replay");
  if (graph.duration_ticks == 0 || graph.duration_ticks > end_ticks)
    graph.duration_ticks = end_ticks;
  graph.spec.scheduler.mode = SchedulerMode::kSimulated;
  {
    std::lock_guard lock(g_feeds_mutex);
    static std::map<std::string, std::vector<Feed>> storage;
    storage = std::move(feeds);
    g_feeds = &storage;
  }
  scheduler_ = std::make_unique<Scheduler>(std::move(graph));
  verifier_ = std::move(verifier);
  verifier_->attach(scheduler_->graph());
  scheduler_->set_observer(verifier_.get());
}

Replay::~Replay() {
  std::lock_guard lock(g_feeds_mutex);
  g_feeds = nullptr;
}

ReplayResult Replay::run(const std::atomic<bool>* stop_request) {
  ReplayResult result;
  result.sources = sources_;
  const auto begin = std::chrono::steady_clock::now();
  if (Status s = scheduler_->configure(); !s.is_ok()) throw std::runtime_error(s.message());
  if (Status s = scheduler_->start(); !s.is_ok()) throw std::runtime_error(s.message());
  result.reason = scheduler_->run(stop_request);
  if (Status s = scheduler_->stop(); !s.is_ok()) throw std::runtime_error(s.message());
  for (std::size_t i = 0; i < scheduler_->graph().nodes.size(); ++i) {
    if (scheduler_->node_state(static_cast<int>(i)) == NodeState::kFailed) {
      result.failures.push_back(fmt::format("node '{}' failed: {}",
                                            scheduler_->graph().nodes[i].name,
                                            scheduler_->node_failure(static_cast<int>(i))));
    }
  }
  result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
  result.logical_ns =
      static_cast<std::int64_t>(scheduler_->instants()) * scheduler_->graph().base_period_ns;
  result.channels = verifier_->finish(result.logical_ns - scheduler_->graph().base_period_ns);
  return result;
}

}  // namespace omniflow
