#include "renderer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace omniflow::camera_sim {

Renderer::Renderer(const World& world, const CameraModel& camera) : world_(world), camera_(camera) {
  inverse_row_.resize(static_cast<std::size_t>(camera.height_px));
  for (int v = 0; v < camera.height_px; ++v) {
    const double offset = v - camera.cy_px;
    inverse_row_[static_cast<std::size_t>(v)] =
        offset == 0.0 ? 0.0F : static_cast<float>(1.0 / offset);
  }
}

void Renderer::render(double x_m, double z_m, double theta_rad, float* radiance,
                      float* depth_m) const {
  const double cos_t = std::cos(theta_rad), sin_t = std::sin(theta_rad);
  for (int u = 0; u < camera_.width_px; ++u) render_column(u, x_m, z_m, cos_t, sin_t, radiance, depth_m);
}

/// Bilinear sample at (s, t) metres, from the mip level whose texels are about one pixel.
float Renderer::sample(const Texture& texture, double s_m, double t_m, double metres_per_pixel) const {
  const double texels_per_pixel = metres_per_pixel * texture.texels_per_metre;
  int level = 0;
  if (texels_per_pixel > 1.0) {
    level = std::min(static_cast<int>(std::log2(texels_per_pixel)), texture.size_log2);
  }
  const int size = 1 << (texture.size_log2 - level);
  const int mask = size - 1;
  const double scale = texture.texels_per_metre / static_cast<double>(1 << level);
  const double s = s_m * scale - 0.5, t = t_m * scale - 0.5;
  const double s_floor = std::floor(s), t_floor = std::floor(t);
  const auto fs = static_cast<float>(s - s_floor), ft = static_cast<float>(t - t_floor);
  const int s0 = static_cast<int>(static_cast<std::int64_t>(s_floor) & mask);
  const int t0 = static_cast<int>(static_cast<std::int64_t>(t_floor) & mask);
  const int s1 = (s0 + 1) & mask, t1 = (t0 + 1) & mask;
  const float* texels = texture.levels[static_cast<std::size_t>(level)].data();
  const float a = texels[t0 * size + s0], b = texels[t0 * size + s1];
  const float c = texels[t1 * size + s0], d = texels[t1 * size + s1];
  const float top = a + fs * (b - a), bottom = c + fs * (d - c);
  return top + ft * (bottom - top);
}

void Renderer::render_column(int u, double x_m, double z_m, double cos_t, double sin_t,
                             float* radiance, float* depth_m) const {
  const CameraModel& cam = camera_;
  const OccupancyGrid& grid = world_.grid;
  const int width = cam.width_px, rows = cam.height_px;
  const double h = cam.height_m, ceiling = world_.ceiling_height_m;
  // Ray on the ground plane, scaled so that its forward component is 1: the ray parameter is
  // the depth along the optical axis.
  const double a = (u - cam.cx_px) / cam.fx_px;
  const double dx = cos_t + a * sin_t, dz = sin_t - a * cos_t;
  const double lateral_m_per_pixel = 1.0 / cam.fx_px;  // times depth

  // Shading by surface orientation, so that faces at a corner differ (diffuse light from above).
  constexpr float kShadeXFace = 1.0F, kShadeZFace = 0.8F, kShadeTop = 0.92F, kShadeCeiling = 0.7F;

  auto write = [&](int v, float value, double depth) {
    const std::size_t i = static_cast<std::size_t>(v) * width + u;
    radiance[i] = value;
    depth_m[i] = static_cast<float>(depth);
  };
  // Continuous image row of a point at height Y (m above the floor) and depth t.
  auto row_of = [&](double height, double t) { return cam.cy_px + cam.fy_px * (h - height) / t; };
  // Pixels with centres in [top, bottom) of the continuous rows, clipped to what is still open.
  int open_end = rows;  // rows >= open_end are drawn (the frontier rises as surfaces are drawn)
  auto pixel_range = [&](double top, double bottom, int& first, int& end) {
    first = std::max(0, static_cast<int>(std::ceil(top)));
    end = bottom >= rows ? open_end : std::min(open_end, static_cast<int>(std::ceil(bottom)));
  };
  // A horizontal surface at height `level` (< h) seen between depths t0 and t1.
  auto draw_top = [&](double level, double t0, double t1, const Texture& texture, float shade) {
    if (!(t1 > t0)) return;  // a cell the ray only touched at a corner
    int first, end;
    pixel_range(row_of(level, t1), t0 <= 0.0 ? std::numeric_limits<double>::infinity() : row_of(level, t0), first, end);
    for (int v = first; v < end; ++v) {
      const double t = cam.fy_px * (h - level) * inverse_row_[static_cast<std::size_t>(v)];
      const double px = x_m + t * dx, pz = z_m + t * dz;
      // Footprint: geometric mean of the lateral and the along-ray extent of the pixel.
      const double along = t * t / (cam.fy_px * (h - level));
      const double footprint = std::sqrt(t * lateral_m_per_pixel * along);
      write(v, shade * sample(texture, px, pz, footprint), t);
    }
    if (end > first) open_end = first;
  };

  const double res = grid.resolution_m;
  int cx = static_cast<int>(std::floor((x_m - grid.origin_x_m) / res));
  int cz = static_cast<int>(std::floor((z_m - grid.origin_z_m) / res));
  const int step_x = dx > 0 ? 1 : -1, step_z = dz > 0 ? 1 : -1;
  const double inf = std::numeric_limits<double>::infinity();
  const double delta_x = dx != 0.0 ? res / std::abs(dx) : inf;
  const double delta_z = dz != 0.0 ? res / std::abs(dz) : inf;
  const double next_x_boundary = grid.origin_x_m + (cx + (step_x > 0 ? 1 : 0)) * res;
  const double next_z_boundary = grid.origin_z_m + (cz + (step_z > 0 ? 1 : 0)) * res;
  // A camera exactly on a cell boundary may compute a boundary a rounding error behind it.
  double t_max_x = dx != 0.0 ? std::max(0.0, (next_x_boundary - x_m) / dx) : inf;
  double t_max_z = dz != 0.0 ? std::max(0.0, (next_z_boundary - z_m) / dz) : inf;

  const Texture& floor_texture = world_.textures[world_.floor_texture];
  double t_enter = 0.0;
  double previous_height = 0.0;  // the camera's own cell counts as floor, even in a collision
  bool entered_through_x = true;
  const auto width_cells = static_cast<int>(grid.width_cells);
  const auto height_cells = static_cast<int>(grid.height_cells);
  bool first_cell = true;
  while (open_end > 0) {
    const bool inside = cx >= 0 && cz >= 0 && cx < width_cells && cz < height_cells;
    const std::size_t cell = inside ? static_cast<std::size_t>(cz) * width_cells + cx : 0;
    const double height = !inside ? ceiling : first_cell ? 0.0 : world_.cell_height_m[cell];
    const Texture& texture =
        !inside ? world_.textures[world_.outside_texture]
                : height > 0.0 ? world_.textures[world_.cell_texture[cell]] : floor_texture;
    if (height > previous_height && t_enter > 0.0) {
      // The face through which the ray entered, from the lower surface up to this cell's top.
      int first, end;
      pixel_range(row_of(height, t_enter), row_of(previous_height, t_enter), first, end);
      const double hit_x = x_m + t_enter * dx, hit_z = z_m + t_enter * dz;
      const double along = entered_through_x ? hit_z : hit_x;
      const float shade = entered_through_x ? kShadeXFace : kShadeZFace;
      const double footprint = t_enter * lateral_m_per_pixel;
      for (int v = first; v < end; ++v) {
        const double y_above_floor = h - (v - cam.cy_px) * t_enter / cam.fy_px;
        write(v, shade * sample(texture, along, ceiling - y_above_floor, footprint), t_enter);
      }
      if (end > first) open_end = first;
    }
    if (height >= ceiling) break;
    const double t_exit = std::min(t_max_x, t_max_z);
    if (height < h) draw_top(height, t_enter, t_exit, texture, height > 0.0 ? kShadeTop : 1.0F);
    // Done when what is left open lies above the ceiling's image at this depth.
    if (open_end <= static_cast<int>(std::ceil(row_of(ceiling, t_exit)))) break;
    previous_height = height;
    first_cell = false;
    t_enter = t_exit;
    if (t_max_x < t_max_z) {
      t_max_x += delta_x;
      cx += step_x;
      entered_through_x = true;
    } else {
      t_max_z += delta_z;
      cz += step_z;
      entered_through_x = false;
    }
  }
  // The rest of the column, from the top, is ceiling.
  const Texture& ceiling_texture = world_.textures[world_.ceiling_texture];
  for (int v = 0; v < open_end; ++v) {
    const double inverse = inverse_row_[static_cast<std::size_t>(v)];
    const double t = inverse < 0.0 ? cam.fy_px * (h - ceiling) * inverse : 1e6;
    const double px = x_m + t * dx, pz = z_m + t * dz;
    const double along = t * t / (cam.fy_px * (ceiling - h));
    write(v, kShadeCeiling * sample(ceiling_texture, px, pz, std::sqrt(t * lateral_m_per_pixel * along)), t);
  }
}

}  // namespace omniflow::camera_sim
