// The contract between open_v4l2_camera() and the backend library it loads.
#pragma once

#include <string>

#include "omniflow/drivers/v4l2_camera.hpp"

namespace omniflow::drivers {

inline constexpr const char* kBackendFile = "omniflow_v4l2_backend.so";
inline constexpr const char* kBackendSymbol = "omniflow_v4l2_open";
/// Opens the camera with the settings; on failure returns false with the cause in `error`.
using OpenBackendFn = bool (*)(const V4l2Settings& settings, CaptureThread::Grab& grab,
                               std::string& error);

}  // namespace omniflow::drivers
