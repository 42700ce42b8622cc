#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <fmt/format.h>

#include "omniflow/drivers/can_bus.hpp"

namespace omniflow::drivers {

namespace {

std::string why(int error) {
  return std::strerror(error);
}

}  // namespace

std::unique_ptr<SocketCanBus> SocketCanBus::open(const std::string& interface, std::string& error) {
  if (interface.empty() || interface.size() >= IFNAMSIZ) {
    error = fmt::format("CAN interface name '{}' is not a valid interface name", interface);
    return nullptr;
  }
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) {
    const int e = errno;
    if (e == EAFNOSUPPORT || e == EPROTONOSUPPORT) {
      error = fmt::format(
          "{}: this kernel has no SocketCAN (socket(AF_CAN) failed: {}); load the can and "
          "can-raw modules, or use the virtual bus (bus: virtual)",
          interface, why(e));
    } else if (e == EPERM || e == EACCES) {
      error = fmt::format("{}: no permission to open a CAN socket ({})", interface, why(e));
    } else {
      error = fmt::format("{}: cannot open a CAN socket: {}", interface, why(e));
    }
    return nullptr;
  }
  std::unique_ptr<SocketCanBus> bus(new SocketCanBus(fd, interface));
  ifreq request{};
  std::memcpy(request.ifr_name, interface.c_str(), interface.size() + 1);
  if (::ioctl(fd, SIOCGIFINDEX, &request) < 0) {
    error = fmt::format("{}: no such CAN interface ({}); `ip link show` lists the interfaces",
                        interface, why(errno));
    return nullptr;
  }
  const int index = request.ifr_ifindex;
  if (::ioctl(fd, SIOCGIFFLAGS, &request) == 0 && (request.ifr_flags & IFF_UP) == 0) {
    error = fmt::format("{}: the interface is down (`ip link set up {}`)", interface, interface);
    return nullptr;
  }
  // Error frames (bus-off, error-passive, restarts, lost arbitration) come in as frames with
  // CAN_ERR_FLAG; the driver decodes them rather than letting a silent bus look healthy.
  const can_err_mask_t error_mask = CAN_ERR_MASK;
  ::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &error_mask, sizeof(error_mask));
  const int on = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof(on));
  sockaddr_can address{};
  address.can_family = AF_CAN;
  address.can_ifindex = index;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) < 0) {
    error = fmt::format("{}: cannot bind the CAN socket: {}", interface, why(errno));
    return nullptr;
  }
  return bus;
}

SocketCanBus::~SocketCanBus() {
  if (fd_ >= 0) ::close(fd_);
}

CanResult SocketCanBus::send(const CanFrame& frame) {
  if (frame.length > 8) {
    return CanResult::failure(fmt::format("{}: a classic CAN frame carries at most 8 bytes, not {}",
                                          interface_, frame.length));
  }
  can_frame raw{};
  raw.can_id =
      frame.extended ? ((frame.id & CAN_EFF_MASK) | CAN_EFF_FLAG) : (frame.id & CAN_SFF_MASK);
  raw.len = frame.length;
  std::memcpy(raw.data, frame.data.data(), frame.length);
  const ssize_t written = ::write(fd_, &raw, sizeof(raw));
  if (written == static_cast<ssize_t>(sizeof(raw))) return CanResult::success();
  const int e = errno;
  if (e == ENETDOWN)
    return CanResult::failure(fmt::format("{}: the interface is down", interface_));
  if (e == EAGAIN || e == ENOBUFS) {
    return CanResult::failure(
        fmt::format("{}: transmit queue full (is the bus connected?)", interface_));
  }
  return CanResult::failure(fmt::format("{}: send failed: {}", interface_, why(e)));
}

std::optional<CanFrame> SocketCanBus::receive(std::int64_t timeout_ns) {
  for (;;) {
    can_frame raw{};
    iovec vector{&raw, sizeof(raw)};
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(timespec))];
    msghdr message{};
    message.msg_iov = &vector;
    message.msg_iovlen = 1;
    message.msg_control = control;
    message.msg_controllen = sizeof(control);
    const ssize_t got = ::recvmsg(fd_, &message, 0);
    if (got < 0) {
      if (errno != EAGAIN || timeout_ns <= 0) return std::nullopt;
      pollfd wait{fd_, POLLIN, 0};
      const int milliseconds = static_cast<int>((timeout_ns + 999'999) / 1'000'000);
      if (::poll(&wait, 1, milliseconds) <= 0) return std::nullopt;
      timeout_ns = 0;  // one wait; what arrives is read on the next pass
      continue;
    }
    if (got != static_cast<ssize_t>(sizeof(raw))) continue;  // not a classic frame
    if ((raw.can_id & CAN_ERR_FLAG) != 0) {
      std::array<std::uint8_t, 8> data{};
      std::memcpy(data.data(), raw.data, 8);
      errors_ |= decode_error_frame(raw.can_id, data);
      continue;
    }
    CanFrame frame;
    frame.extended = (raw.can_id & CAN_EFF_FLAG) != 0;
    frame.id = raw.can_id & (frame.extended ? CAN_EFF_MASK : CAN_SFF_MASK);
    frame.length = std::min<std::uint8_t>(raw.len, 8);
    std::memcpy(frame.data.data(), raw.data, frame.length);
    for (cmsghdr* c = CMSG_FIRSTHDR(&message); c != nullptr; c = CMSG_NXTHDR(&message, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_TIMESTAMPNS) {
        timespec stamp{};
        std::memcpy(&stamp, CMSG_DATA(c), sizeof(stamp));
        frame.timestamp_ns =
            static_cast<std::int64_t>(stamp.tv_sec) * 1'000'000'000 + stamp.tv_nsec;
      }
    }
    return frame;
  }
}

CanResult SocketCanBus::set_filters(const std::vector<CanFilter>& filters) {
  std::vector<can_filter> raw;
  raw.reserve(filters.size());
  for (const CanFilter& f : filters)
    raw.push_back({f.id, f.mask});
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, raw.empty() ? nullptr : raw.data(),
                   static_cast<socklen_t>(raw.size() * sizeof(can_filter))) < 0) {
    return CanResult::failure(
        fmt::format("{}: cannot set receive filters: {}", interface_, why(errno)));
  }
  return CanResult::success();
}

CanBusErrors SocketCanBus::take_errors() {
  CanBusErrors errors = errors_;
  errors_ = {};
  return errors;
}

CanResult SocketCanBus::set_receive_buffer_bytes(int bytes) {
  if (::setsockopt(fd_, SOL_SOCKET, SO_RCVBUFFORCE, &bytes, sizeof(bytes)) == 0 ||
      ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &bytes, sizeof(bytes)) == 0) {
    return CanResult::success();
  }
  return CanResult::failure(fmt::format("{}: cannot set the receive buffer to {} bytes: {}",
                                        interface_, bytes, why(errno)));
}

CanBusErrors decode_error_frame(std::uint32_t can_id, const std::array<std::uint8_t, 8>& data) {
  CanBusErrors errors;
  errors.bus_off = (can_id & CAN_ERR_BUSOFF) != 0;
  errors.controller_restarted = (can_id & CAN_ERR_RESTARTED) != 0;
  errors.lost_arbitration = (can_id & CAN_ERR_LOSTARB) != 0;
  errors.no_acknowledgement = (can_id & CAN_ERR_ACK) != 0;
  errors.protocol_violation = (can_id & CAN_ERR_PROT) != 0;
  if ((can_id & CAN_ERR_CRTL) != 0) {
    errors.error_passive = (data[1] & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0;
    errors.error_warning = (data[1] & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0;
  }
  return errors;
}

CanFrame encode_error_frame(const CanBusErrors& errors) {
  CanFrame frame;
  frame.length = CAN_ERR_DLC;
  if (errors.bus_off) frame.id |= CAN_ERR_BUSOFF;
  if (errors.controller_restarted) frame.id |= CAN_ERR_RESTARTED;
  if (errors.lost_arbitration) frame.id |= CAN_ERR_LOSTARB;
  if (errors.no_acknowledgement) frame.id |= CAN_ERR_ACK;
  if (errors.protocol_violation) frame.id |= CAN_ERR_PROT;
  if (errors.error_passive || errors.error_warning) {
    frame.id |= CAN_ERR_CRTL;
    if (errors.error_passive) frame.data[1] |= CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE;
    if (errors.error_warning) frame.data[1] |= CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING;
  }
  return frame;
}

}  // namespace omniflow::drivers
