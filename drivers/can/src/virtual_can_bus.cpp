#include <algorithm>

#include "omniflow/drivers/can_bus.hpp"

namespace omniflow::drivers {

VirtualCanBus::VirtualCanBus(VirtualCanNetwork& network, std::string name, std::size_t queue_limit)
    : network_(&network), name_(std::move(name)), queue_limit_(queue_limit) {}

CanResult VirtualCanBus::send(const CanFrame& frame) {
  if (frame.length > 8) {
    return CanResult::failure(name_ + ": a classic CAN frame carries at most 8 bytes, not " +
                              std::to_string(frame.length));
  }
  if (bus_off_) {
    errors_.bus_off = true;
    return CanResult::failure(name_ + ": bus-off, nothing is sent");
  }
  network_->deliver(*this, frame);
  return CanResult::success();
}

std::optional<CanFrame> VirtualCanBus::receive(std::int64_t /*timeout_ns*/) {
  // Nothing arrives while the caller waits: the network advances only when someone sends, so
  // a wait would only return later with the same answer.
  if (received_.empty()) return std::nullopt;
  CanFrame frame = received_.front();
  received_.pop_front();
  return frame;
}

CanResult VirtualCanBus::set_filters(const std::vector<CanFilter>& filters) {
  filters_ = filters;
  return CanResult::success();
}

CanBusErrors VirtualCanBus::take_errors() {
  CanBusErrors errors = errors_;
  errors_ = {};
  if (bus_off_) errors.bus_off = true;  // a state, not an event: reported while it lasts
  return errors;
}

void VirtualCanBus::inject_bus_off() {
  bus_off_ = true;
  errors_.bus_off = true;
}

void VirtualCanBus::restore() {
  bus_off_ = false;
  errors_.controller_restarted = true;
}

bool VirtualCanBus::passes(const CanFrame& frame) const {
  if (filters_.empty()) return true;
  return std::any_of(filters_.begin(), filters_.end(),
                     [&](const CanFilter& f) { return (frame.id & f.mask) == (f.id & f.mask); });
}

VirtualCanBus& VirtualCanNetwork::add_endpoint(const std::string& name, std::size_t queue_limit) {
  endpoints_.push_back(std::unique_ptr<VirtualCanBus>(new VirtualCanBus(*this, name, queue_limit)));
  return *endpoints_.back();
}

std::uint64_t VirtualCanNetwork::dropped() const {
  std::uint64_t total = 0;
  for (const auto& endpoint : endpoints_)
    total += endpoint->dropped_;
  return total;
}

void VirtualCanNetwork::deliver(const VirtualCanBus& from, const CanFrame& frame) {
  CanFrame stamped = frame;
  stamped.timestamp_ns = now_ns_;
  for (const auto& endpoint : endpoints_) {
    if (endpoint.get() == &from || endpoint->bus_off_ || !endpoint->passes(stamped)) continue;
    if (endpoint->received_.size() >= endpoint->queue_limit_) {
      ++endpoint->dropped_;
      continue;
    }
    endpoint->received_.push_back(stamped);
  }
}

}  // namespace omniflow::drivers
