// The parameters both ends of a drive bus declare (omni_drive, the host; drive_board_sim, the
// drives), declared once so that their names, defaults and ranges cannot drift apart.
#pragma once

#include "omniflow/omni_geometry_params.hpp"
#include "omniflow/plugin.hpp"

namespace omniflow::drivers {

inline constexpr ParamDecl kDriveBusParams[] = {
    {"protocol", ParamType::kString, "", "stm32", 0, 0, "stm32|cia402",
     "The paper's STM32 board (docs/stm32-drive-protocol.md) or three CiA 402 drives "
     "(docs/cia402-drive-protocol.md)"},
    {"bus", ParamType::kString, "", "virtual", 0, 0, nullptr,
     "`virtual`: the rx/tx ports are the bus (simulation, recorded); otherwise a SocketCAN "
     "interface name (can0, vcan0)"},
    {"first_node_id", ParamType::kInt, "", "1", 1, 125, nullptr,
     "CiA 402: node id of wheel 1 (wheels 2 and 3 follow)"},
    {"host_node_id", ParamType::kInt, "", "127", 1, 127, nullptr,
     "CiA 402: node id of the host's heartbeat, which the drives watch"},
    {"velocity_units_per_rad_per_s", ParamType::kDouble, "1/(rad/s)", "10430.378350470453", 1e-6,
     1e9, nullptr, "CiA 402: the drive's velocity units in one rad/s at the wheel"},
};

}  // namespace omniflow::drivers
