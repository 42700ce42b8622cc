// Renders the warehouse through a pinhole camera whose optical axis is horizontal, the paper's
// mounting (section III.B: the camera's OXZ plane is parallel to the ground). With a level
// camera every image column is one vertical plane of the world, so the 2.5-D world is ray-cast
// column by column on the map's grid, and each surface's depth along the optical axis is exact.
#pragma once

#include <cstdint>
#include <vector>

#include "world.hpp"

namespace omniflow::camera_sim {

/// Pinhole intrinsics (pixels) and the optical centre's height above the floor (metres).
struct CameraModel {
  int width_px = 640;
  int height_px = 480;
  double fx_px = 320.0;
  double fy_px = 320.0;
  double cx_px = 319.5;
  double cy_px = 239.5;
  double height_m = 0.3;
};

/// World frame (messages.hpp): ground plane x-z, y down, floor at y = 0. A robot at (x, z)
/// with heading theta looks along f = (cos theta, 0, sin theta); the camera's x axis (right) is
/// r = (sin theta, 0, -cos theta) and its y axis is the world's y (down). Its optical centre is
/// at (x, -h, z). A pixel (u, v) sees the ray f + ((u - cx)/fx) r + ((v - cy)/fy) y: the depth
/// of a point along it is its distance along f.
class Renderer final {
 public:
  Renderer(const World& world, const CameraModel& camera);

  /// Renders radiance (grey levels, 0-255 before exposure) and depth (m along the optical axis)
  /// for a camera at ground position (x, z) and heading theta. Both buffers are width x height,
  /// row-major. Allocates nothing.
  void render(double x_m, double z_m, double theta_rad, float* radiance, float* depth_m);

  const CameraModel& camera() const { return camera_; }

 private:
  void render_column(int u, double x_m, double z_m, double cos_t, double sin_t, float* radiance,
                     float* depth_m) const;

  const World& world_;
  CameraModel camera_;
  std::vector<float> inverse_row_;                     ///< 1 / (v - cy), per row.
  std::vector<float> column_radiance_, column_depth_;  ///< Column-major scratch.
  /// Floor (or ceiling) seen on one image row: its depth, mip level and texel coordinates.
  struct RowParameters {
    float shade, depth;
    int level;
    std::uint32_t s0, t0, ds, dt;
    bool ceiling;
  };
  std::vector<RowParameters> row_planes_;
};

}  // namespace omniflow::camera_sim
