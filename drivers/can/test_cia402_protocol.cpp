// CiA 402 in profile velocity mode: the statusword's states, the controlword sequence that
// enables a drive (against a drive state machine written from the profile's transition table),
// the CANopen frames on the wire, and malformed frames.
#include <array>

#include <catch2/catch.hpp>

#include "omniflow/drivers/cia402_protocol.hpp"

namespace cia402 = omniflow::drivers::cia402;
using cia402::DriveState;

namespace {

/// A drive's power state machine, from CiA 402's transition table (numbers in comments), with
/// the statusword it reports. The test's own reading of the profile, not the codec's.
class DriveStateMachine {
 public:
  void command(std::uint16_t controlword) {
    const bool reset_edge = (controlword & 0x80) != 0 && (previous_ & 0x80) == 0;
    previous_ = controlword;
    const bool shutdown = (controlword & 0x87) == 0x06;
    const bool switch_on = (controlword & 0x8F) == 0x07;
    const bool enable = (controlword & 0x8F) == 0x0F;
    const bool disable_voltage = (controlword & 0x82) == 0x00;
    const bool quick_stop = (controlword & 0x86) == 0x02;
    switch (state_) {
      case DriveState::kSwitchOnDisabled:
        if (shutdown) state_ = DriveState::kReadyToSwitchOn;  // 2
        break;
      case DriveState::kReadyToSwitchOn:
        if (switch_on) state_ = DriveState::kSwitchedOn;     // 3
        if (enable) state_ = DriveState::kOperationEnabled;  // 3 + 4, as many drives allow
        if (disable_voltage || quick_stop) state_ = DriveState::kSwitchOnDisabled;  // 7
        break;
      case DriveState::kSwitchedOn:
        if (enable) state_ = DriveState::kOperationEnabled;                         // 4
        if (shutdown) state_ = DriveState::kReadyToSwitchOn;                        // 6
        if (disable_voltage || quick_stop) state_ = DriveState::kSwitchOnDisabled;  // 10
        break;
      case DriveState::kOperationEnabled:
        if (switch_on) state_ = DriveState::kSwitchedOn;              // 5
        if (shutdown) state_ = DriveState::kReadyToSwitchOn;          // 8
        if (disable_voltage) state_ = DriveState::kSwitchOnDisabled;  // 9
        if (quick_stop) state_ = DriveState::kQuickStopActive;        // 11
        break;
      case DriveState::kQuickStopActive:
        if (disable_voltage) state_ = DriveState::kSwitchOnDisabled;  // 12
        break;
      case DriveState::kFault:
        if (reset_edge) state_ = DriveState::kSwitchOnDisabled;  // 15
        break;
      default:
        break;
    }
  }
  void fault() { state_ = DriveState::kFault; }
  std::uint16_t statusword() const {
    // Voltage enabled (bit 4) and remote (bit 9) set throughout: they must not change the
    // state read.
    constexpr std::uint16_t extra = 0x0210;
    switch (state_) {
      case DriveState::kSwitchOnDisabled:
        return 0x0040 | extra;
      case DriveState::kReadyToSwitchOn:
        return 0x0021 | extra;
      case DriveState::kSwitchedOn:
        return 0x0023 | extra;
      case DriveState::kOperationEnabled:
        return 0x0027 | extra;
      case DriveState::kQuickStopActive:
        return 0x0007 | extra;
      case DriveState::kFault:
        return 0x0008 | extra;
      default:
        return 0x0000;
    }
  }
  DriveState state() const { return state_; }

 private:
  DriveState state_ = DriveState::kSwitchOnDisabled;
  std::uint16_t previous_ = 0;
};

int steps_to_operation(DriveStateMachine& drive) {
  std::uint16_t controlword = 0;
  for (int step = 1; step <= 10; ++step) {
    controlword = cia402::next_controlword_towards_operation(cia402::state_of(drive.statusword()),
                                                             controlword);
    drive.command(controlword);
    if (drive.state() == DriveState::kOperationEnabled) return step;
  }
  return -1;
}

}  // namespace

TEST_CASE("the statusword's state is read from bits 0-3, 5 and 6 alone") {
  struct Case {
    std::uint16_t bits;
    DriveState state;
  };
  for (const Case c :
       {Case{0x0000, DriveState::kNotReadyToSwitchOn}, Case{0x0040, DriveState::kSwitchOnDisabled},
        Case{0x0021, DriveState::kReadyToSwitchOn}, Case{0x0023, DriveState::kSwitchedOn},
        Case{0x0027, DriveState::kOperationEnabled}, Case{0x0007, DriveState::kQuickStopActive},
        Case{0x000F, DriveState::kFaultReactionActive}, Case{0x0008, DriveState::kFault}}) {
    INFO("statusword " << c.bits);
    CHECK(cia402::state_of(c.bits) == c.state);
    // Voltage enabled, warning, remote, target reached, manufacturer bits: no effect.
    CHECK(cia402::state_of(static_cast<std::uint16_t>(c.bits | 0xFE90)) == c.state);
  }
  CHECK(cia402::state_of(0x0001) == DriveState::kUnknown);
  CHECK(cia402::to_string(DriveState::kOperationEnabled) == "operation enabled");
}

TEST_CASE("the controlword sequence enables a drive, and recovers it from a fault") {
  DriveStateMachine drive;
  CHECK(steps_to_operation(drive) == 3);  // shutdown, switch on, enable operation
  drive.fault();
  // Fault reset on a rising edge of bit 7, then the three steps again.
  CHECK(steps_to_operation(drive) == 4);
  drive.command(cia402::kQuickStop);
  REQUIRE(drive.state() == DriveState::kQuickStopActive);
  CHECK(steps_to_operation(drive) == 4);  // disable voltage first
  // A reset held high is no edge: the sequence drops bit 7 before raising it again.
  drive.fault();
  drive.command(cia402::kFaultReset);
  drive.fault();
  CHECK(cia402::next_controlword_towards_operation(DriveState::kFault, cia402::kFaultReset) ==
        cia402::kDisableVoltage);
  CHECK(steps_to_operation(drive) > 0);
}

TEST_CASE("CANopen frames carry the ids and bytes of CiA 301 and the mapping in the docs") {
  const auto nmt = cia402::encode_nmt(cia402::NmtCommand::kStart, 5);
  REQUIRE(nmt);
  CHECK(nmt->id == 0x000);
  CHECK(nmt->length == 2);
  CHECK(nmt->data[0] == 0x01);
  CHECK(nmt->data[1] == 5);
  CHECK(cia402::encode_nmt(cia402::NmtCommand::kResetNode, 0));  // 0: every node
  CHECK_FALSE(cia402::encode_nmt(cia402::NmtCommand::kStart, 128));
  const auto sync = cia402::encode_sync();
  REQUIRE(sync);
  CHECK(sync->id == 0x080);
  CHECK(sync->length == 0);
  const auto sdo = cia402::encode_set_profile_velocity_mode(3);
  REQUIRE(sdo);
  CHECK(sdo->id == 0x603);
  CHECK(sdo->length == 8);
  CHECK(sdo->data[0] == 0x2F);  // expedited download of one byte
  CHECK(sdo->data[1] == 0x60);  // 0x6060, little-endian
  CHECK(sdo->data[2] == 0x60);
  CHECK(sdo->data[3] == 0x00);
  CHECK(sdo->data[4] == 3);  // profile velocity
  const auto rpdo = cia402::encode_rpdo1(3, {cia402::kEnableOperation, -1000});
  REQUIRE(rpdo);
  CHECK(rpdo->id == 0x203);
  CHECK(rpdo->length == 6);
  CHECK(rpdo->data[0] == 0x0F);
  CHECK(rpdo->data[1] == 0x00);
  CHECK(rpdo->data[2] == 0x18);  // -1000 = 0xFFFFFC18
  CHECK(rpdo->data[3] == 0xFC);
  CHECK(rpdo->data[4] == 0xFF);
  CHECK(rpdo->data[5] == 0xFF);
  const auto heartbeat = cia402::encode_heartbeat(3, cia402::NmtState::kOperational);
  REQUIRE(heartbeat);
  CHECK(heartbeat->id == 0x703);
  CHECK(heartbeat->data[0] == 0x05);
  for (const std::uint8_t bad : {std::uint8_t{0}, std::uint8_t{128}, std::uint8_t{255}}) {
    CHECK_FALSE(cia402::encode_rpdo1(bad, {}));
    CHECK_FALSE(cia402::encode_tpdo1(bad, {}));
    CHECK_FALSE(cia402::encode_heartbeat(bad, cia402::NmtState::kOperational));
    CHECK_FALSE(cia402::encode_emergency(bad, {}));
    CHECK_FALSE(cia402::encode_set_profile_velocity_mode(bad));
  }
}

TEST_CASE("CANopen frames decode back, and malformed ones are named") {
  const auto tpdo = cia402::decode_tpdo1(*cia402::encode_tpdo1(7, {0x0627, -123456}), 7);
  REQUIRE(tpdo.value);
  CHECK(tpdo.value->statusword == 0x0627);
  CHECK(tpdo.value->velocity_actual == -123456);
  const auto rpdo = cia402::decode_rpdo1(*cia402::encode_rpdo1(7, {0x000F, 2147483647}), 7);
  REQUIRE(rpdo.value);
  CHECK(rpdo.value->target_velocity == 2147483647);
  const auto emergency = cia402::decode_emergency(*cia402::encode_emergency(7, {0x2310, 0x03}), 7);
  REQUIRE(emergency.value);
  CHECK(emergency.value->error_code == 0x2310);  // continuous over-current
  CHECK(emergency.value->error_register == 0x03);
  for (const auto state : {cia402::NmtState::kBootUp, cia402::NmtState::kStopped,
                           cia402::NmtState::kOperational, cia402::NmtState::kPreOperational}) {
    const auto decoded = cia402::decode_heartbeat(*cia402::encode_heartbeat(9, state), 9);
    REQUIRE(decoded.value);
    CHECK(*decoded.value == state);
  }
  // Another node's frame, a short one, an extended id, an undefined NMT state.
  CHECK(cia402::decode_tpdo1(*cia402::encode_tpdo1(7, {}), 8).error ==
        cia402::DecodeError::kWrongId);
  auto short_frame = *cia402::encode_tpdo1(7, {});
  short_frame.length = 5;
  CHECK(cia402::decode_tpdo1(short_frame, 7).error == cia402::DecodeError::kWrongLength);
  auto extended = *cia402::encode_tpdo1(7, {});
  extended.extended = true;
  CHECK(cia402::decode_tpdo1(extended, 7).error == cia402::DecodeError::kWrongId);
  auto heartbeat = *cia402::encode_heartbeat(9, cia402::NmtState::kOperational);
  heartbeat.data[0] = 0x06;
  CHECK(cia402::decode_heartbeat(heartbeat, 9).error == cia402::DecodeError::kOutOfRange);
  CHECK(cia402::decode_heartbeat(heartbeat, 0).error == cia402::DecodeError::kBadNodeId);
  // SDO answers: acknowledged, aborted with its code, anything else refused.
  omniflow::drivers::CanFrame answer;
  answer.id = 0x583;
  answer.length = 8;
  answer.data = {0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0};
  const auto ok = cia402::decode_sdo_response(answer, 3);
  REQUIRE(ok.value);
  CHECK(ok.value->acknowledged);
  CHECK(ok.value->index == 0x6060);
  answer.data = {0x80, 0x60, 0x60, 0x00, 0x11, 0x00, 0x09, 0x06};
  const auto abort = cia402::decode_sdo_response(answer, 3);
  REQUIRE(abort.value);
  CHECK_FALSE(abort.value->acknowledged);
  CHECK(abort.value->abort_code == 0x06090011);  // sub-index does not exist
  // An expedited upload of four bytes (0x43) and of two (0x4B, the upper two ignored).
  answer.data[0] = 0x43;
  const auto four = cia402::decode_sdo_response(answer, 3);
  REQUIRE(four.value);
  CHECK(four.value->uploaded);
  CHECK(four.value->value == 0x06090011);
  answer.data[0] = 0x4B;
  CHECK(cia402::decode_sdo_response(answer, 3).value->value == 0x0011);
  // A segmented transfer's answer is not in this subset.
  answer.data[0] = 0x41;
  CHECK(cia402::decode_sdo_response(answer, 3).error == cia402::DecodeError::kOutOfRange);
  for (const auto e : {cia402::DecodeError::kWrongId, cia402::DecodeError::kWrongLength,
                       cia402::DecodeError::kBadNodeId, cia402::DecodeError::kOutOfRange}) {
    CHECK(cia402::to_string(e) != "?");
  }
}

TEST_CASE("the error code of a fault whose EMCY was lost is read with an SDO upload of 0x603F") {
  const auto request = cia402::encode_sdo_upload_request(2, cia402::kErrorCode);
  REQUIRE(request);
  CHECK(request->id == 0x602);
  CHECK(request->length == 8);
  const std::array<std::uint8_t, 8> expected{0x40, 0x3F, 0x60, 0x00, 0, 0, 0, 0};
  CHECK(request->data == expected);
  cia402::SdoAnswer upload;
  upload.uploaded = true;
  upload.index = cia402::kErrorCode;
  upload.value = 0x8130;  // heartbeat error
  const auto response = cia402::encode_sdo_response(2, upload);
  REQUIRE(response);
  CHECK(response->id == 0x582);
  const std::array<std::uint8_t, 8> bytes{0x4B, 0x3F, 0x60, 0x00, 0x30, 0x81, 0, 0};
  CHECK(response->data == bytes);
  const auto decoded = cia402::decode_sdo_response(*response, 2);
  REQUIRE(decoded.value);
  CHECK(decoded.value->uploaded);
  CHECK(decoded.value->index == cia402::kErrorCode);
  CHECK(decoded.value->value == 0x8130);
  upload.value = 0x10000;  // does not fit the two bytes
  CHECK_FALSE(cia402::encode_sdo_response(2, upload));
  CHECK_FALSE(cia402::encode_sdo_upload_request(0, cia402::kErrorCode));
}

TEST_CASE("a simulated drive's statusword reads back as its state") {
  using cia402::DriveState;
  for (const auto state :
       {DriveState::kNotReadyToSwitchOn, DriveState::kSwitchOnDisabled,
        DriveState::kReadyToSwitchOn, DriveState::kSwitchedOn, DriveState::kOperationEnabled,
        DriveState::kQuickStopActive, DriveState::kFaultReactionActive, DriveState::kFault}) {
    CAPTURE(cia402::to_string(state));
    CHECK(cia402::state_of(cia402::statusword_of(state)) == state);
  }
  CHECK(cia402::state_of(cia402::statusword_of(DriveState::kUnknown)) == DriveState::kFault);
}
