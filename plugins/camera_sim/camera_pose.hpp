// The level camera's pose from the robot's planar pose (frames in renderer.hpp).
#pragma once

#include <array>
#include <cmath>

namespace omniflow::camera_sim {

/// Unit quaternion (w, x, y, z) of the camera's orientation in the world frame: its rotation
/// matrix has the camera axes as columns, x_c = (sin theta, 0, -cos theta), y_c = (0, 1, 0),
/// z_c = (cos theta, 0, sin theta), which is a rotation by (pi/2 - theta) about the world's y
/// axis: q = (cos(phi/2), 0, sin(phi/2), 0) with phi = pi/2 - theta.
inline std::array<double, 4> camera_orientation_wxyz(double theta_rad) {
  const double half = 0.5 * (M_PI / 2.0 - theta_rad);
  return {std::cos(half), 0.0, std::sin(half), 0.0};
}

}  // namespace omniflow::camera_sim
