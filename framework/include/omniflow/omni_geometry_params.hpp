// The robot-geometry parameters every plugin using eq. 6 declares, declared once so that their
// names, units, defaults and ranges cannot drift apart between plugins.
#pragma once

#include <array>
#include <cstddef>

#include "omniflow/omni_kinematics.hpp"
#include "omniflow/plugin.hpp"

namespace omniflow {

inline constexpr ParamDecl kOmniGeometryParams[] = {
    {"wheel_radius_m", ParamType::kDouble, "m", "0.03", 1e-4, 10.0, nullptr,
     "r of eq. 6 (the paper's 60 mm wheel)"},
    {"center_to_wheel_m", ParamType::kDouble, "m", "0.20", 1e-4, 10.0, nullptr, "L of eq. 6"},
    {"first_wheel_angle_rad", ParamType::kDouble, "rad", "-1.0471975511965976", -10.0, 10.0,
     nullptr, "alpha_1 of eq. 6"},
};

/// A plugin's own declarations followed by the shared ones, as one list for OMNIFLOW_PLUGIN.
template <std::size_t N, std::size_t M>
constexpr std::array<ParamDecl, N + M> join_params(const ParamDecl (&own)[N],
                                                   const ParamDecl (&shared)[M]) {
  std::array<ParamDecl, N + M> all{};
  for (std::size_t i = 0; i < N; ++i)
    all[i] = own[i];
  for (std::size_t i = 0; i < M; ++i)
    all[N + i] = shared[i];
  return all;
}

/// Eq. 6 for the geometry in `params` (declared with kOmniGeometryParams).
inline OmniKinematics omni_kinematics_from(const Parameters& params) {
  return OmniKinematics(params.get_double("wheel_radius_m"), params.get_double("center_to_wheel_m"),
                        params.get_double("first_wheel_angle_rad"));
}

}  // namespace omniflow
