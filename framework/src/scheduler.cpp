// Implements docs/scheduler.md. Section numbers in comments refer to that document.
#include "omniflow/scheduler.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>

#include <fmt/format.h>

namespace omniflow {

namespace {
std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

enum JobState : std::uint32_t { kIdle = 0, kRunning = 1, kDone = 2 };

/// Busy-waits up to `budget_ns` for `ready()`. In simulated mode a hand-off between threads is
/// usually a few microseconds away, and sleeping on a futex then costs more than the wait.
template <class Ready>
bool spin_until(Ready&& ready, std::int64_t budget_ns) {
  if (ready()) return true;  // the common case, before paying for a clock read
  const std::int64_t give_up = monotonic_ns() + budget_ns;
  while (true) {
    for (int i = 0; i < 64; ++i) {
      if (ready()) return true;
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    }
    if (monotonic_ns() > give_up) return false;
  }
}

constexpr std::int64_t kSimulatedSpinNs = 50'000;

/// Runs one lifecycle call of a node; an exception becomes an error Status, so no plugin can
/// take the framework down by throwing.
template <class Call>
Status guarded(Call&& call) noexcept {
  try {
    return call();
  } catch (const std::exception& e) {
    return Status::error(fmt::format("threw: {}", e.what()));
  } catch (...) {
    return Status::error("threw a non-standard exception");
  }
}
}  // namespace

std::string_view to_string(StopReason reason) {
  switch (reason) {
    case StopReason::kCompleted:
      return "completed";
    case StopReason::kStopRequested:
      return "stop requested";
    case StopReason::kNodeFailure:
      return "node failure";
    case StopReason::kDeadlineMiss:
      return "deadline miss";
    case StopReason::kFinished:
      return "finished";
  }
  return "?";
}

StreamDigest::StreamDigest(const ResolvedGraph& graph)
    : digests_(graph.channels.size(), 0), counts_(graph.channels.size(), 0) {
  for (const auto& channel : graph.channels)
    types_.push_back(channel.type);
}

void StreamDigest::on_publish(int channel, std::int64_t time_ns, const void* message) {
  const auto c = static_cast<std::size_t>(channel);
  const std::uint64_t parts[3] = {digests_[c], static_cast<std::uint64_t>(time_ns),
                                  types_[c]->hash(message)};
  digests_[c] = XXH3_64bits(parts, sizeof(parts));
  ++counts_[c];
}

std::uint64_t StreamDigest::combined() const {
  return XXH3_64bits(digests_.data(), digests_.size() * sizeof(std::uint64_t));
}

/// Per-node state. Everything but the job handshake and the statistics is touched only by the
/// scheduler thread.
struct Scheduler::NodeRuntime {
  const ResolvedNode* spec = nullptr;
  int index = 0;
  std::unique_ptr<Node, void (*)(Node*)> node{nullptr, nullptr};
  std::vector<InputBinding> inputs;
  std::vector<OutputBinding> outputs;
  std::vector<int> held_slot;     ///< Per input: slot held for the current job, or -1.
  std::vector<int> pending_slot;  ///< Per output: slot the current job writes, or -1.
  bool trigger_pending = false;
  bool outstanding = false;  ///< A released job has not been finished yet.
  bool miss_counted = false;
  std::int64_t commit_tick = 0;
  std::uint64_t release_count = 0;
  TickContext tick{};
  /// Atomic: the DDS publisher's health thread reads it while the run goes on.
  std::atomic<NodeState> state{NodeState::kUnconfigured};
  bool started = false;
  std::string failure;
  int worker = -1;
  // Job handshake with a worker thread.
  std::atomic<std::uint32_t> job_state{kIdle};
  bool job_failed = false;
  bool job_finished = false;  ///< The job returned Status::finished(); job_error holds why.
  std::string job_error;
  std::int64_t job_end_ns = 0;
  /// Realtime: the CLOCK_MONOTONIC time by which the outstanding job must have returned.
  std::int64_t deadline_wall_ns = 0;
  NodeStatistics stats;
};

/// One output's slots. A slot is free when it is neither the latest nor the previous visible
/// message, nor being written, nor held by a reader's job (section 4).
struct Scheduler::ChannelRuntime {
  const ResolvedChannel* spec = nullptr;
  int index = 0;
  std::unique_ptr<ChannelStorage> storage;
  std::vector<std::uint32_t> holds;
  int latest = -1;
  int previous = -1;
  std::int64_t latest_tick = -1;
  std::uint64_t sequence = 0;
  std::uint64_t previous_sequence = 0;
  std::vector<int> triggered_nodes;
};

/// Sleeping and waking between two threads without a system call unless one side really
/// sleeps: the sleeper announces itself, re-checks its condition, then waits on a ticket; the
/// waker publishes its change, then looks for a sleeper. Both sides use sequentially consistent
/// operations, so at least one of them sees the other (the Dekker pattern).
class WakeUp final {
 public:
  template <class Ready>
  void sleep_until(Ready&& ready) {
    while (!ready()) {
      const std::uint32_t ticket = ticket_.load(std::memory_order_acquire);
      sleeping_.store(true, std::memory_order_seq_cst);
      if (ready()) {
        sleeping_.store(false, std::memory_order_relaxed);
        return;
      }
      ticket_.wait(ticket, std::memory_order_acquire);
      sleeping_.store(false, std::memory_order_relaxed);
    }
  }
  /// Call after publishing the change the sleeper waits for. Never blocks.
  void wake() {
    if (sleeping_.load(std::memory_order_seq_cst)) {
      ticket_.fetch_add(1, std::memory_order_release);
      ticket_.notify_one();
    }
  }

 private:
  std::atomic<std::uint32_t> ticket_{0};
  std::atomic<bool> sleeping_{false};
};

/// A worker thread running slow (non-synchronous) nodes' jobs. The scheduler thread is the only
/// producer of its queue, so a single-producer ring suffices and posting never blocks.
class Scheduler::Worker {
 public:
  Worker(Scheduler& scheduler, std::size_t capacity, int priority, const cpu_set_t* cpus, bool spin)
      : scheduler_(scheduler),
        ring_(std::bit_ceil(std::max<std::size_t>(capacity, 2))),
        spin_(spin) {
    thread_ = std::thread([this, priority, cpus] {
      if (cpus != nullptr) pthread_setaffinity_np(pthread_self(), sizeof(cpu_set_t), cpus);
      if (priority > 0) {
        sched_param param{};
        param.sched_priority = priority;
        pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
      }
      loop();
    });
  }
  ~Worker() {
    quit_.store(true, std::memory_order_seq_cst);
    wake_.wake();
    thread_.join();
  }
  void post(int node) {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    ring_[head & (ring_.size() - 1)] = node;
    head_.store(head + 1, std::memory_order_seq_cst);
    wake_.wake();
  }

 private:
  bool has_work() const {
    return head_.load(std::memory_order_seq_cst) != tail_.load(std::memory_order_relaxed) ||
           quit_.load(std::memory_order_seq_cst);
  }
  void loop() {
    while (true) {
      // Realtime workers sleep at once: a spinning worker would steal the CPU it shares.
      if (!spin_ || !spin_until([this] { return has_work(); }, kSimulatedSpinNs)) {
        wake_.sleep_until([this] { return has_work(); });
      }
      if (head_.load(std::memory_order_acquire) == tail_.load(std::memory_order_relaxed)) {
        return;  // quit, and nothing left to run
      }
      const std::size_t tail = tail_.load(std::memory_order_relaxed);
      const int node = ring_[tail & (ring_.size() - 1)];
      tail_.store(tail + 1, std::memory_order_release);
      NodeRuntime& runtime = *scheduler_.nodes_[static_cast<std::size_t>(node)];
      scheduler_.execute(runtime);
      runtime.job_state.store(kDone, std::memory_order_seq_cst);
      scheduler_.job_done_->wake();
    }
  }

  Scheduler& scheduler_;
  std::vector<int> ring_;
  std::atomic<std::size_t> head_{0};
  std::atomic<std::size_t> tail_{0};
  WakeUp wake_;
  std::atomic<bool> quit_{false};
  bool spin_;
  std::thread thread_;
};

/// configure()'s view of the framework for one node.
class Scheduler::Context final : public ConfigureContext {
 public:
  Context(Scheduler& scheduler, NodeRuntime& node) : scheduler_(scheduler), node_(node) {}
  const Parameters& params() const override { return node_.spec->params; }
  std::string_view node_name() const override { return node_.spec->name; }
  std::uint64_t seed() const override { return node_.spec->seed; }
  std::int64_t period_ns() const override {
    return node_.spec->period_ticks * scheduler_.graph_.base_period_ns;
  }
  std::int64_t deadline_ns() const override {
    return node_.spec->deadline_ticks * scheduler_.graph_.base_period_ns;
  }
  GraphDdsSettings dds() const override {
    const DdsSpec& dds = scheduler_.graph_.spec.dds;
    const SchedulerSettings& settings = scheduler_.graph_.spec.scheduler;
    return {dds.enabled, dds.domain_id, dds.robot_namespace, dds.config.native(),
            settings.mode == SchedulerMode::kRealtime ? settings.control_cpu : -1};
  }

 protected:
  const InputBinding* bind_input(std::string_view port, std::string_view type) override {
    const auto& inputs = node_.spec->inputs;
    for (std::size_t k = 0; k < inputs.size(); ++k) {
      if (port == inputs[k].declaration->name) {
        check_type(port, inputs[k].declaration->type_name, type);
        return &node_.inputs[k];
      }
    }
    throw std::invalid_argument(
        fmt::format("binds input '{}', which the plugin does not declare", port));
  }
  OutputBinding* bind_output(std::string_view port, std::string_view type) override {
    const auto& outputs = node_.spec->output_declarations;
    for (std::size_t k = 0; k < outputs.size(); ++k) {
      if (port == outputs[k]->name) {
        check_type(port, outputs[k]->type_name, type);
        return &node_.outputs[k];
      }
    }
    throw std::invalid_argument(
        fmt::format("binds output '{}', which the plugin does not declare", port));
  }

 private:
  static void check_type(std::string_view port, std::string_view declared, std::string_view used) {
    if (declared != used) {
      throw std::invalid_argument(
          fmt::format("binds port '{}' as {}, but declares it as {}", port, used, declared));
    }
  }
  Scheduler& scheduler_;
  NodeRuntime& node_;
};

Scheduler::Scheduler(ResolvedGraph graph)
    : graph_(std::move(graph)), job_done_(std::make_unique<WakeUp>()) {
  realtime_ = graph_.spec.scheduler.mode == SchedulerMode::kRealtime;
}

Scheduler::~Scheduler() {
  if (started_) (void)stop();
  workers_.clear();
}

const NodeStatistics& Scheduler::statistics(int node) const {
  return nodes_[static_cast<std::size_t>(node)]->stats;
}
NodeState Scheduler::node_state(int node) const {
  return nodes_[static_cast<std::size_t>(node)]->state;
}
const std::string& Scheduler::node_failure(int node) const {
  return nodes_[static_cast<std::size_t>(node)]->failure;
}
std::int64_t Scheduler::now_ns() const {
  return next_tick_ * graph_.base_period_ns;
}

std::uint64_t Scheduler::total_deadline_misses() const {
  std::uint64_t total = 0;
  for (const auto& node : nodes_)
    total += node->stats.deadline_misses.load(std::memory_order_relaxed);
  return total;
}

Status Scheduler::configure() {
  // Section 4: a channel needs one slot per reader, plus latest, previous and the one in writing.
  for (std::size_t c = 0; c < graph_.channels.size(); ++c) {
    auto channel = std::make_unique<ChannelRuntime>();
    channel->spec = &graph_.channels[c];
    channel->index = static_cast<int>(c);
    const std::size_t slots = channel->spec->readers.size() + 3;
    channel->storage = channel->spec->type->make_storage(slots);
    channel->holds.assign(slots, 0);
    for (const auto& reader : channel->spec->readers) {
      if (graph_.nodes[static_cast<std::size_t>(reader.node)].trigger_input == reader.input) {
        channel->triggered_nodes.push_back(reader.node);
      }
    }
    channels_.push_back(std::move(channel));
  }
  for (std::size_t i = 0; i < graph_.nodes.size(); ++i) {
    auto runtime = std::make_unique<NodeRuntime>();
    const ResolvedNode& spec = graph_.nodes[i];
    runtime->spec = &spec;
    runtime->index = static_cast<int>(i);
    runtime->inputs.resize(spec.inputs.size());
    runtime->outputs.resize(spec.outputs.size());
    runtime->held_slot.assign(spec.inputs.size(), -1);
    runtime->pending_slot.assign(spec.outputs.size(), -1);
    runtime->failure.reserve(256);
    runtime->job_error.reserve(256);
    nodes_.push_back(std::move(runtime));
  }
  nodes_ready_.store(true, std::memory_order_release);
  for (auto& runtime : nodes_) {
    const ResolvedNode& spec = *runtime->spec;
    Node* raw = spec.descriptor->create();
    if (raw == nullptr) {
      return Status::error(
          fmt::format("node '{}': plugin {} could not create a node", spec.name, spec.plugin_name));
    }
    runtime->node = std::unique_ptr<Node, void (*)(Node*)>(raw, spec.descriptor->destroy);
    Context context(*this, *runtime);
    const Status status = guarded([&] { return runtime->node->configure(context); });
    if (!status.is_ok()) {
      runtime->state = NodeState::kFailed;
      return Status::error(fmt::format("node '{}' ({}): configure failed: {}", spec.name,
                                       spec.plugin_name, status.message()));
    }
    runtime->state = NodeState::kConfigured;
  }
  configured_ = true;
  return Status::ok();
}

Status Scheduler::start() {
  if (!configured_) return Status::error("start() before a successful configure()");
  if (realtime_) enter_realtime();
  // Section 5: a node with a group gets that group's worker; the others are spread over the
  // workers in execution order. One thread means everything runs on the scheduler thread.
  const int worker_count = graph_.spec.scheduler.threads - 1;
  if (worker_count > 0) {
    const int priority =
        realtime_ && warnings_.empty() ? std::max(1, graph_.spec.scheduler.priority - 10) : 0;
    const cpu_set_t* worker_cpus = realtime_ && pinned_ ? &worker_cpus_ : nullptr;
    for (int w = 0; w < worker_count; ++w) {
      workers_.push_back(
          std::make_unique<Worker>(*this, nodes_.size(), priority, worker_cpus, !realtime_));
    }
    std::vector<std::string> groups;
    int next_worker = 0;
    for (auto& runtime : nodes_) {
      if (runtime->spec->is_synchronous()) continue;
      const std::string& group = runtime->spec->group;
      if (!group.empty()) {
        auto it = std::find(groups.begin(), groups.end(), group);
        if (it == groups.end()) {
          groups.push_back(group);
          it = groups.end() - 1;
        }
        runtime->worker = static_cast<int>(it - groups.begin()) % worker_count;
      } else {
        runtime->worker = next_worker++ % worker_count;
      }
    }
  }
  for (auto& runtime : nodes_) {
    const Status status = guarded([&] { return runtime->node->start(); });
    if (!status.is_ok()) {
      runtime->state = NodeState::kFailed;
      runtime->failure = status.message();
      started_ = true;
      (void)stop();
      return Status::error(fmt::format("node '{}' ({}): start failed: {}", runtime->spec->name,
                                       runtime->spec->plugin_name, status.message()));
    }
    runtime->started = true;
    runtime->state = NodeState::kRunning;
  }
  started_ = true;
  return Status::ok();
}

void Scheduler::enter_realtime() {
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    warnings_.push_back(
        fmt::format("mlockall failed ({}): page faults may add latency", std::strerror(errno)));
  }
  // Keep the CPUs out of deep idle states while we run (the PM QoS request lasts as long as the
  // file stays open). Waking from a deep C-state, or from a halted vCPU, costs tens of us.
  cpu_latency_fd_ = open("/dev/cpu_dma_latency", O_WRONLY | O_CLOEXEC);
  const std::int32_t zero_us = 0;
  if (cpu_latency_fd_ < 0 || write(cpu_latency_fd_, &zero_us, sizeof zero_us) != sizeof zero_us) {
    warnings_.push_back(
        fmt::format("cannot request 0 us CPU wake-up latency via "
                    "/dev/cpu_dma_latency ({}): idle states may add latency",
                    std::strerror(errno)));
  }
  // Touch the stack now, so the control loop never page-faults on it.
  volatile char stack[256 * 1024];
  for (std::size_t i = 0; i < sizeof stack; i += 4096)
    stack[i] = 0;
  // Pinning keeps the loop's timer, caches and wake-ups on one CPU (no migrations), and keeps
  // the workers off it.
  if (const int cpu = graph_.spec.scheduler.control_cpu; cpu >= 0) {
    cpu_set_t allowed;
    CPU_ZERO(&allowed);
    sched_getaffinity(0, sizeof allowed, &allowed);
    cpu_set_t control;
    CPU_ZERO(&control);
    CPU_SET(cpu, &control);
    if (!CPU_ISSET(cpu, &allowed) ||
        pthread_setaffinity_np(pthread_self(), sizeof control, &control) != 0) {
      warnings_.push_back(fmt::format("cannot pin the control loop to CPU {} (allowed: {} CPUs)",
                                      cpu, CPU_COUNT(&allowed)));
    } else {
      pinned_ = true;
      worker_cpus_ = allowed;
      if (CPU_COUNT(&allowed) > 1) CPU_CLR(cpu, &worker_cpus_);
    }
  }
  sched_param param{};
  param.sched_priority = graph_.spec.scheduler.priority;
  if (const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param); rc != 0) {
    warnings_.push_back(
        fmt::format("SCHED_FIFO priority {} refused ({}): the control loop runs "
                    "with normal priority and will see more jitter (run as root "
                    "or grant CAP_SYS_NICE / rtprio in limits.conf)",
                    param.sched_priority, std::strerror(rc)));
  }
}

void Scheduler::request_stop(StopReason reason) {
  if (!stop_reason_) stop_reason_ = reason;
}

void Scheduler::execute(NodeRuntime& node) {
  const std::int64_t begin = monotonic_ns();
  // Success returns without touching job_error, so a healthy tick allocates nothing.
  if (Status status = guarded([&] { return node.node->tick(node.tick); }); !status.is_ok()) {
    node.job_failed = true;
    node.job_error = status.message();
  } else if (status.is_finished()) {
    node.job_finished = true;
    node.job_error = status.message();
  }
  node.job_end_ns = monotonic_ns();
  node.stats.execution.record(node.job_end_ns - begin);
  node.stats.ticks.fetch_add(1, std::memory_order_relaxed);
}

void Scheduler::wait_for_job(NodeRuntime& node) {
  auto done = [&] { return node.job_state.load(std::memory_order_seq_cst) == kDone; };
  if (!spin_until(done, kSimulatedSpinNs)) job_done_->sleep_until(done);
}

void Scheduler::commit(ChannelRuntime& channel, int slot, std::int64_t tick) {
  if (channel.latest_tick < tick) {
    channel.previous = channel.latest;
    channel.previous_sequence = channel.sequence;
  }
  channel.latest = slot;
  channel.latest_tick = tick;
  ++channel.sequence;
  for (int reader : channel.triggered_nodes) {
    NodeRuntime& node = *nodes_[static_cast<std::size_t>(reader)];
    if (node.trigger_pending) node.stats.skipped_releases.fetch_add(1, std::memory_order_relaxed);
    node.trigger_pending = true;
  }
  if (observer_ != nullptr) {
    observer_->on_publish(channel.index, tick * graph_.base_period_ns,
                          channel.storage->slot(static_cast<std::size_t>(slot)));
  }
}

void Scheduler::reannounce(ChannelRuntime& channel, std::int64_t tick) {
  if (channel.latest >= 0) commit(channel, channel.latest, tick);
}

void Scheduler::fail_node(NodeRuntime& node, std::string reason) {
  node.state = NodeState::kFailed;
  node.failure = std::move(reason);
  if (node.started) {
    node.started = false;
    // The node already failed; its stop() failing too changes nothing we can act on.
    (void)guarded([&] { return node.node->stop(); });
  }
  if (node.spec->on_failure == FailurePolicy::kStopGraph) request_stop(StopReason::kNodeFailure);
}

void Scheduler::finish_job(NodeRuntime& node, std::int64_t tick, bool late) {
  if (node.job_failed) {
    node.job_failed = false;
    fail_node(node, node.job_error);
  } else if (!late) {
    for (std::size_t o = 0; o < node.outputs.size(); ++o) {
      if (node.outputs[o].published) {
        commit(*channels_[static_cast<std::size_t>(node.spec->outputs[o])], node.pending_slot[o],
               tick);
      }
    }
  }
  if (node.job_finished) {
    // Section 7: a finished node ends the run once its outputs are committed.
    node.job_finished = false;
    if (!stop_reason_) finished_by_ = fmt::format("node '{}': {}", node.spec->name, node.job_error);
    request_stop(StopReason::kFinished);
  }
  for (std::size_t k = 0; k < node.held_slot.size(); ++k) {
    if (node.held_slot[k] >= 0) {
      --channels_[static_cast<std::size_t>(node.spec->inputs[k].channel)]
            ->holds[static_cast<std::size_t>(node.held_slot[k])];
      node.held_slot[k] = -1;
    }
  }
  node.outstanding = false;
  node.job_state.store(kIdle, std::memory_order_relaxed);
}

void Scheduler::release(NodeRuntime& node, std::int64_t tick, std::int64_t instant_deadline_ns) {
  const ResolvedNode& spec = *node.spec;
  // Section 3: inputs are sampled now; a delayed input ignores what became visible this instant.
  for (std::size_t k = 0; k < spec.inputs.size(); ++k) {
    InputBinding& binding = node.inputs[k];
    const int c = spec.inputs[k].channel;
    if (c < 0) continue;
    ChannelRuntime& channel = *channels_[static_cast<std::size_t>(c)];
    const bool use_previous = spec.inputs[k].delayed && channel.latest_tick == tick;
    const int slot = use_previous ? channel.previous : channel.latest;
    const std::uint64_t sequence = use_previous ? channel.previous_sequence : channel.sequence;
    binding.message = slot >= 0 ? channel.storage->slot(static_cast<std::size_t>(slot)) : nullptr;
    binding.sequence = sequence;
    binding.fresh = sequence != binding.last_seen_sequence;
    binding.last_seen_sequence = sequence;
    if (slot >= 0) {
      ++channel.holds[static_cast<std::size_t>(slot)];
      node.held_slot[k] = slot;
    }
  }
  // Section 4: each output writes into a slot nobody can see or hold.
  for (std::size_t o = 0; o < spec.outputs.size(); ++o) {
    ChannelRuntime& channel = *channels_[static_cast<std::size_t>(spec.outputs[o])];
    int& slot = node.pending_slot[o];
    auto busy = [&](int s) {
      return s < 0 || s == channel.latest || s == channel.previous ||
             channel.holds[static_cast<std::size_t>(s)] > 0;
    };
    if (busy(slot)) {
      for (int s = 0; s < static_cast<int>(channel.holds.size()); ++s) {
        if (!busy(s)) {
          slot = s;
          break;
        }
      }
    }
    node.outputs[o].pending = channel.storage->slot(static_cast<std::size_t>(slot));
    node.outputs[o].published = false;
  }
  node.tick = {tick * graph_.base_period_ns, spec.period_ticks * graph_.base_period_ns,
               spec.deadline_ticks * graph_.base_period_ns, node.release_count++};
  node.outstanding = true;
  node.miss_counted = false;
  node.commit_tick = tick + spec.deadline_ticks;
  node.deadline_wall_ns = realtime_origin_ns_.load(std::memory_order_relaxed) +
                          node.commit_tick * graph_.base_period_ns;
  if (spec.is_synchronous() || node.worker < 0) {
    execute(node);
    node.job_state.store(kDone, std::memory_order_relaxed);
    if (spec.is_synchronous()) {
      // Section 6: a synchronous job that ran past its instant missed its deadline, and its
      // node's policy decides what readers see, as for any other node: `skip` and `stop`
      // discard the late result, `hold` announces the previous message again.
      const bool overran = realtime_ && node.job_end_ns > instant_deadline_ns;
      if (overran) {
        node.stats.deadline_misses.fetch_add(1, std::memory_order_relaxed);
        if (spec.on_miss == MissPolicy::kHold) {
          for (int c : spec.outputs)
            reannounce(*channels_[static_cast<std::size_t>(c)], tick);
        } else if (spec.on_miss == MissPolicy::kStop) {
          request_stop(StopReason::kDeadlineMiss);
        }
      }
      finish_job(node, tick, overran);
    }
  } else {
    node.job_state.store(kRunning, std::memory_order_relaxed);
    workers_[static_cast<std::size_t>(node.worker)]->post(node.index);
  }
}

void Scheduler::run_instant(std::int64_t tick, std::int64_t instant_deadline_ns) {
  // Section 3, step 1: jobs whose deadline is now publish, in execution order.
  for (auto& owned : nodes_) {
    NodeRuntime& node = *owned;
    if (!node.outstanding || node.commit_tick > tick) continue;
    if (!realtime_) wait_for_job(node);
    const bool done = node.job_state.load(std::memory_order_acquire) == kDone;
    // A job is judged by when it returned, not by when this thread got round to looking: a
    // scheduler thread that was itself preempted must not turn an overrun into a success.
    const bool overran = realtime_ && (!done || node.job_end_ns > node.deadline_wall_ns);
    if (!overran) {
      finish_job(node, tick, node.commit_tick < tick);
      continue;
    }
    // Realtime and not finished in time: a deadline miss (section 6), counted once per job.
    if (!node.miss_counted) {
      node.miss_counted = true;
      node.stats.deadline_misses.fetch_add(1, std::memory_order_relaxed);
      if (node.spec->on_miss == MissPolicy::kHold) {
        for (int c : node.spec->outputs)
          reannounce(*channels_[static_cast<std::size_t>(c)], tick);
      } else if (node.spec->on_miss == MissPolicy::kStop) {
        request_stop(StopReason::kDeadlineMiss);
      }
    }
    if (done) finish_job(node, tick, true);
  }
  // Step 2: nodes released now run in execution order.
  for (auto& owned : nodes_) {
    NodeRuntime& node = *owned;
    if (node.state != NodeState::kRunning) continue;
    const ResolvedNode& spec = *node.spec;
    const bool due = spec.period_ticks > 0 ? tick % spec.period_ticks == 0 : node.trigger_pending;
    if (!due) continue;
    if (node.outstanding) {
      // Only possible when a job overran (realtime); a trigger stays latched until the node is
      // free.
      if (spec.period_ticks > 0)
        node.stats.skipped_releases.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    node.trigger_pending = false;
    release(node, tick, instant_deadline_ns);
  }
  instants_.fetch_add(1, std::memory_order_relaxed);
}

bool Scheduler::step() {
  if (!started_ || stop_reason_) return false;
  if (graph_.duration_ticks > 0 && next_tick_ >= graph_.duration_ticks) {
    request_stop(StopReason::kCompleted);
    return false;
  }
  run_instant(next_tick_, 0);
  ++next_tick_;
  return !stop_reason_;
}

StopReason Scheduler::run(const std::atomic<bool>* stop_request) {
  auto stop_requested = [&] {
    return stop_request != nullptr && stop_request->load(std::memory_order_relaxed);
  };
  if (!realtime_) {
    while (!stop_requested() && step()) {
    }
  } else {
    // Section 6: absolute sleeps on CLOCK_MONOTONIC, so lateness never accumulates.
    const std::int64_t period = graph_.base_period_ns;
    const std::int64_t origin = monotonic_ns() + period;
    realtime_origin_ns_.store(origin - next_tick_ * period, std::memory_order_release);
    const std::int64_t tick_zero_ns = origin - next_tick_ * period;
    while (!stop_requested() && !stop_reason_) {
      if (graph_.duration_ticks > 0 && next_tick_ >= graph_.duration_ticks) {
        request_stop(StopReason::kCompleted);
        break;
      }
      const std::int64_t target = tick_zero_ns + next_tick_ * period;
      if (monotonic_ns() < target) {
        timespec wake{static_cast<time_t>(target / 1'000'000'000),
                      static_cast<long>(target % 1'000'000'000)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake, nullptr) == EINTR) {
        }
        wakeup_latency_.record(monotonic_ns() - target);
      } else {
        // Behind schedule after an overrun or a stall: run the instant now to catch up, so
        // logical time keeps counting base periods. It did not sleep, so it is no wake-up sample.
        late_instants_.fetch_add(1, std::memory_order_relaxed);
      }
      const std::int64_t begin = monotonic_ns();
      run_instant(next_tick_, target + period);
      instant_duration_.record(monotonic_ns() - begin);
      ++next_tick_;
    }
    sched_param normal{};
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &normal);
    if (pinned_) {
      cpu_set_t all;
      CPU_ZERO(&all);
      for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu)
        CPU_SET(cpu, &all);
      pthread_setaffinity_np(pthread_self(), sizeof all, &all);
    }
  }
  if (!stop_reason_) request_stop(StopReason::kStopRequested);
  return *stop_reason_;
}

Status Scheduler::stop() {
  if (!started_) return Status::ok();
  started_ = false;
  // A job still running (an overrun, or a failure stop) must return before its node's stop().
  for (auto& node : nodes_) {
    if (node->outstanding && node->job_state.load(std::memory_order_acquire) == kRunning) {
      wait_for_job(*node);
    }
    if (node->outstanding) {
      if (node->job_failed) {
        node->job_failed = false;
        fail_node(*node, node->job_error);
      }
      node->outstanding = false;
    }
  }
  std::string errors;
  for (auto it = nodes_.rbegin(); it != nodes_.rend(); ++it) {
    NodeRuntime& node = **it;
    if (!node.started) continue;
    node.started = false;
    const Status status = guarded([&] { return node.node->stop(); });
    if (node.state == NodeState::kRunning) node.state = NodeState::kStopped;
    if (!status.is_ok()) {
      errors += fmt::format("{}node '{}': stop failed: {}", errors.empty() ? "" : "; ",
                            node.spec->name, status.message());
    }
  }
  workers_.clear();
  if (cpu_latency_fd_ >= 0) {
    close(cpu_latency_fd_);
    cpu_latency_fd_ = -1;
  }
  return errors.empty() ? Status::ok() : Status::error(errors);
}

}  // namespace omniflow
