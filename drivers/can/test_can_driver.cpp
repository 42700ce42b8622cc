// The CAN layer without hardware: the STM32 board's codec (round trips, the bytes on the wire,
// malformed frames), the virtual bus, error-frame decoding, and SocketCAN's refusals on a
// kernel or interface that cannot serve it. Real vcan traffic is tested inside User Mode Linux.
#include <linux/can.h>
#include <linux/can/error.h>
#include <time.h>

#include <cmath>
#include <limits>

#include <catch2/catch.hpp>

#include "omniflow/drivers/can_bus.hpp"
#include "omniflow/drivers/cia402_protocol.hpp"
#include "omniflow/drivers/stm32_drive_protocol.hpp"

namespace stm32 = omniflow::drivers::stm32;
using omniflow::drivers::CanFrame;

namespace {

CanFrame encoded(const stm32::Message& message) {
  const auto frame = stm32::encode(message);
  REQUIRE(frame.has_value());
  return *frame;
}

template <class T>
T decoded(const CanFrame& frame) {
  const auto result = stm32::decode(frame);
  INFO("decode error: " << stm32::to_string(result.error));
  REQUIRE(result.message.has_value());
  REQUIRE(std::holds_alternative<T>(*result.message));
  return std::get<T>(*result.message);
}

stm32::DecodeError error_of(const CanFrame& frame) {
  const auto result = stm32::decode(frame);
  REQUIRE(!result.message.has_value());
  return result.error;
}

}  // namespace

TEST_CASE("a setpoint goes on the wire as the protocol document says") {
  // docs/stm32-drive-protocol.md: id 0x100 + wheel, int32 mrad/s little-endian, a counter.
  const CanFrame frame = encoded(stm32::Setpoint{2, -1.5, 7});
  CHECK(frame.id == 0x102);
  CHECK_FALSE(frame.extended);
  REQUIRE(frame.length == 5);
  // -1500 = 0xFFFFFA24
  CHECK(frame.data[0] == 0x24);
  CHECK(frame.data[1] == 0xFA);
  CHECK(frame.data[2] == 0xFF);
  CHECK(frame.data[3] == 0xFF);
  CHECK(frame.data[4] == 7);
}

TEST_CASE("every message survives a round trip within its fixed-point step") {
  for (const int wheel : {1, 2, 3}) {
    for (const double speed : {0.0, 0.0004, -0.0006, 12.3456, -33.3333, 200.0, -200.0}) {
      const auto back = decoded<stm32::Setpoint>(encoded(stm32::Setpoint{wheel, speed, 200}));
      CHECK(back.wheel == wheel);
      CHECK(back.speed_rad_per_s == Approx(speed).margin(0.5e-3));
      CHECK(back.counter == 200);
    }
    for (const double speed : {0.0, 0.004, -17.777, 327.67, -327.67, -327.68}) {
      const auto back = decoded<stm32::Feedback>(encoded(
          stm32::Feedback{wheel, std::numeric_limits<std::int32_t>::min() + wheel, speed, 9}));
      CHECK(back.wheel == wheel);
      CHECK(back.position_counts == std::numeric_limits<std::int32_t>::min() + wheel);
      CHECK(back.speed_rad_per_s == Approx(speed).margin(0.5e-2));
    }
  }
  for (const auto command : {stm32::EnableCommand::kDisable, stm32::EnableCommand::kEnable,
                             stm32::EnableCommand::kResetFaults}) {
    CHECK(decoded<stm32::Enable>(encoded(stm32::Enable{command})).command == command);
  }
  CHECK(decoded<stm32::HostHeartbeat>(encoded(stm32::HostHeartbeat{255})).counter == 255);
  stm32::BoardStatus status;
  status.state = stm32::BoardState::kFault;
  status.counter = 42;
  status.faults[0] = stm32::kStall;
  status.faults[2] = stm32::kOvercurrent | stm32::kWatchdog;
  status.supply_voltage_v = 23.7;
  const auto back = decoded<stm32::BoardStatus>(encoded(status));
  CHECK(back.state == stm32::BoardState::kFault);
  CHECK(back.counter == 42);
  CHECK(back.faults[0] == stm32::kStall);
  CHECK(back.faults[1] == 0);
  CHECK(back.faults[2] == (stm32::kOvercurrent | stm32::kWatchdog));
  CHECK(back.supply_voltage_v == Approx(23.7));
}

TEST_CASE("values the protocol cannot carry are refused at encoding") {
  CHECK_FALSE(stm32::encode(stm32::Setpoint{0, 1.0, 0}));
  CHECK_FALSE(stm32::encode(stm32::Setpoint{4, 1.0, 0}));
  CHECK_FALSE(stm32::encode(stm32::Setpoint{1, 200.001, 0}));
  CHECK_FALSE(stm32::encode(stm32::Setpoint{1, std::nan(""), 0}));
  CHECK_FALSE(stm32::encode(stm32::Setpoint{1, std::numeric_limits<double>::infinity(), 0}));
  CHECK_FALSE(stm32::encode(stm32::Feedback{1, 0, 327.7, 0}));
  CHECK_FALSE(stm32::encode(stm32::Feedback{1, 0, -327.69, 0}));
  stm32::BoardStatus status;
  status.faults[1] = 0x80;
  CHECK_FALSE(stm32::encode(status));
  status.faults[1] = 0;
  status.supply_voltage_v = 26.0;  // beyond 25.5 V in decivolts
  CHECK_FALSE(stm32::encode(status));
}

TEST_CASE("malformed frames are named, never decoded into a message") {
  CanFrame setpoint = encoded(stm32::Setpoint{1, 3.0, 0});
  CanFrame wrong_length = setpoint;
  wrong_length.length = 4;
  CHECK(error_of(wrong_length) == stm32::DecodeError::kWrongLength);
  wrong_length.length = 8;
  CHECK(error_of(wrong_length) == stm32::DecodeError::kWrongLength);
  CanFrame extended = setpoint;
  extended.extended = true;
  CHECK(error_of(extended) == stm32::DecodeError::kExtendedId);
  CanFrame unknown = setpoint;
  unknown.id = 0x104;  // a fourth wheel
  CHECK(error_of(unknown) == stm32::DecodeError::kUnknownId);
  unknown.id = 0x100;
  CHECK(error_of(unknown) == stm32::DecodeError::kUnknownId);
  CanFrame too_fast = setpoint;  // 0x7FFFFFFF mrad/s
  too_fast.data = {0xFF, 0xFF, 0xFF, 0x7F, 0, 0, 0, 0};
  CHECK(error_of(too_fast) == stm32::DecodeError::kOutOfRange);
  CanFrame enable = encoded(stm32::Enable{stm32::EnableCommand::kEnable});
  enable.data[0] = 3;
  CHECK(error_of(enable) == stm32::DecodeError::kOutOfRange);
  CanFrame status = encoded(stm32::BoardStatus{});
  status.data[0] = 3;
  CHECK(error_of(status) == stm32::DecodeError::kOutOfRange);
  status.data[0] = 0;
  status.data[3] = 0x10;
  CHECK(error_of(status) == stm32::DecodeError::kReservedBits);
  for (const auto e : {stm32::DecodeError::kUnknownId, stm32::DecodeError::kWrongLength,
                       stm32::DecodeError::kOutOfRange, stm32::DecodeError::kReservedBits,
                       stm32::DecodeError::kExtendedId}) {
    CHECK(stm32::to_string(e) != "?");
  }
}

TEST_CASE("the virtual bus delivers to the others, in order, through their filters") {
  omniflow::drivers::VirtualCanNetwork network;
  auto& host = network.add_endpoint("host");
  auto& board = network.add_endpoint("board");
  auto& sniffer = network.add_endpoint("sniffer", 2);
  REQUIRE(board.set_filters({{0x100, 0x780}}).ok);  // 0x100-0x17F: the setpoints
  network.set_time_ns(5'000);
  REQUIRE(host.send(encoded(stm32::Setpoint{1, 1.0, 1})).ok);
  REQUIRE(host.send(encoded(stm32::HostHeartbeat{1})).ok);
  REQUIRE(host.send(encoded(stm32::Setpoint{2, 2.0, 1})).ok);
  CHECK_FALSE(host.receive(0));  // not its own frames
  const auto first = board.receive(0);
  REQUIRE(first);
  CHECK(first->id == 0x101);
  CHECK(first->timestamp_ns == 5'000);
  const auto second = board.receive(0);
  REQUIRE(second);
  CHECK(second->id == 0x102);  // the heartbeat did not pass the filter
  CHECK_FALSE(board.receive(0));
  // The sniffer holds two frames: the third was dropped, and counted.
  CHECK(sniffer.receive(0));
  CHECK(sniffer.receive(0));
  CHECK_FALSE(sniffer.receive(0));
  CHECK(network.dropped() == 1);
  CanFrame nine;
  nine.length = 9;
  CHECK_FALSE(host.send(nine).ok);
}

TEST_CASE("a virtual bus-off refuses frames and is reported until the bus is back") {
  omniflow::drivers::VirtualCanNetwork network;
  auto& host = network.add_endpoint("host");
  auto& board = network.add_endpoint("board");
  host.inject_bus_off();
  const auto refused = host.send(encoded(stm32::HostHeartbeat{1}));
  CHECK_FALSE(refused.ok);
  CHECK_THAT(refused.error, Catch::Contains("host: bus-off"));
  CHECK(host.take_errors().bus_off);
  CHECK(host.take_errors().bus_off);  // still
  CHECK_FALSE(board.receive(0));
  host.restore();
  const auto errors = host.take_errors();
  CHECK_FALSE(errors.bus_off);
  CHECK(errors.controller_restarted);
  CHECK(host.send(encoded(stm32::HostHeartbeat{2})).ok);
  CHECK(board.receive(0));
}

TEST_CASE("SocketCAN error frames are decoded into the bus's states") {
  std::array<std::uint8_t, 8> data{};
  auto errors = omniflow::drivers::decode_error_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, data);
  CHECK(errors.bus_off);
  CHECK_FALSE(errors.error_passive);
  data[1] = CAN_ERR_CRTL_TX_PASSIVE;
  errors = omniflow::drivers::decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, data);
  CHECK(errors.error_passive);
  CHECK_FALSE(errors.bus_off);
  data[1] = CAN_ERR_CRTL_RX_WARNING;
  errors = omniflow::drivers::decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, data);
  CHECK(errors.error_warning);
  CHECK_FALSE(errors.error_passive);
  errors = omniflow::drivers::decode_error_frame(
      CAN_ERR_FLAG | CAN_ERR_RESTARTED | CAN_ERR_LOSTARB | CAN_ERR_ACK, data);
  CHECK(errors.controller_restarted);
  CHECK(errors.lost_arbitration);
  CHECK(errors.no_acknowledgement);
}

TEST_CASE("SocketCAN says why it cannot open an interface, naming it") {
  std::string error;
  CHECK_FALSE(omniflow::drivers::SocketCanBus::open("", error));
  CHECK_THAT(error, Catch::Contains("not a valid interface name"));
  CHECK_FALSE(omniflow::drivers::SocketCanBus::open("a-name-longer-than-ifnamsiz", error));
  CHECK_THAT(error, Catch::Contains("a-name-longer-than-ifnamsiz"));
  // On a kernel without CAN (this project's hosts) the socket itself fails; with CAN, the
  // interface does not exist. Either way the message names the interface and the cause.
  CHECK_FALSE(omniflow::drivers::SocketCanBus::open("nocan7", error));
  CHECK_THAT(error, Catch::StartsWith("nocan7: "));
  const bool no_kernel_can = error.find("this kernel has no SocketCAN") != std::string::npos;
  const bool no_interface = error.find("no such CAN interface") != std::string::npos;
  CHECK((no_kernel_can || no_interface));
}

// Real kernel SocketCAN: hidden from the default run (this host has no CAN) and run inside
// User Mode Linux by scripts/in-uml-vcan, with vcan0 up and vcan1 down (tests/CMakeLists.txt).
namespace {

std::unique_ptr<omniflow::drivers::SocketCanBus> open_vcan0() {
  std::string error;
  auto bus = omniflow::drivers::SocketCanBus::open("vcan0", error);
  INFO(error);
  REQUIRE(bus);
  return bus;
}

std::int64_t realtime_ns() {
  timespec now{};
  clock_gettime(CLOCK_REALTIME, &now);
  return static_cast<std::int64_t>(now.tv_sec) * 1'000'000'000 + now.tv_nsec;
}

}  // namespace

TEST_CASE("on vcan0, frames pass between sockets in order, stamped by the kernel", "[.vcan]") {
  auto host = open_vcan0();
  auto board = open_vcan0();
  const std::int64_t before = realtime_ns();
  for (int k = 0; k < 100; ++k) {
    const auto frame =
        stm32::encode(stm32::Setpoint{1 + k % 3, 0.1 * k, static_cast<std::uint8_t>(k)});
    REQUIRE(frame);
    const auto sent = host->send(*frame);
    INFO(sent.error);
    REQUIRE(sent.ok);
  }
  for (int k = 0; k < 100; ++k) {
    const auto frame = board->receive(100'000'000);
    REQUIRE(frame);
    CHECK(frame->timestamp_ns >= before);
    CHECK(frame->timestamp_ns <= realtime_ns());
    const auto setpoint = decoded<stm32::Setpoint>(*frame);
    CHECK(setpoint.wheel == 1 + k % 3);
    CHECK(setpoint.counter == k);
    CHECK(setpoint.speed_rad_per_s == Approx(0.1 * k).margin(1e-3));
  }
  CHECK_FALSE(host->receive(0));  // its own frames are not echoed to it
}

TEST_CASE("on vcan0, the kernel applies the receive filters", "[.vcan]") {
  auto host = open_vcan0();
  auto board = open_vcan0();
  REQUIRE(board->set_filters({{stm32::kSetpointBaseId, 0x780}}).ok);
  REQUIRE(host->send(*stm32::encode(stm32::HostHeartbeat{1})).ok);
  REQUIRE(host->send(*stm32::encode(stm32::Setpoint{3, 1.0, 2})).ok);
  const auto frame = board->receive(100'000'000);
  REQUIRE(frame);
  CHECK(frame->id == stm32::kSetpointBaseId + 3);
  CHECK_FALSE(board->receive(20'000'000));  // waits its 20 ms, then nothing
}

TEST_CASE("on a CAN kernel, a missing or downed interface is refused by name", "[.vcan]") {
  std::string error;
  CHECK_FALSE(omniflow::drivers::SocketCanBus::open("vcan1", error));
  CHECK_THAT(error, Catch::Contains("vcan1: the interface is down"));
  CHECK_FALSE(omniflow::drivers::SocketCanBus::open("can9", error));
  CHECK_THAT(error, Catch::Contains("can9: no such CAN interface"));
}

TEST_CASE("frames for can-utils: the documented bytes out, cansend's frames in", "[.candump]") {
  // Run by drivers/can/candump-check inside User Mode Linux, with candump logging vcan0 and
  // cansend injecting, a second after the start: 101#E80300002A (wheel 1 at 1 rad/s), 101#E803
  // (too short) and 104#0000000000 (no such wheel).
  auto bus = open_vcan0();
  REQUIRE(bus->send(*stm32::encode(stm32::Setpoint{2, -1.5, 7})).ok);
  namespace cia402 = omniflow::drivers::cia402;
  REQUIRE(bus->send(*cia402::encode_rpdo1(3, {cia402::kEnableOperation, -1000})).ok);
  REQUIRE(bus->send(*cia402::encode_heartbeat(3, cia402::NmtState::kOperational)).ok);
  int valid = 0, malformed = 0;
  double speed = 0.0;
  const std::int64_t deadline = realtime_ns() + 5'000'000'000;
  while (valid + malformed < 3 && realtime_ns() < deadline) {
    const auto frame = bus->receive(100'000'000);
    if (!frame) continue;
    const auto result = stm32::decode(*frame);
    if (result.message && std::holds_alternative<stm32::Setpoint>(*result.message)) {
      ++valid;
      speed = std::get<stm32::Setpoint>(*result.message).speed_rad_per_s;
    } else {
      ++malformed;
    }
  }
  CHECK(valid == 1);
  CHECK(speed == Approx(1.0));
  CHECK(malformed == 2);
}
