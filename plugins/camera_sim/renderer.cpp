#include "renderer.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

namespace omniflow::camera_sim {

namespace {

// Shading by surface orientation, so that faces at a corner differ (diffuse light from above).
constexpr float kShadeXFace = 1.0F, kShadeZFace = 0.8F, kShadeTop = 0.92F, kShadeCeiling = 0.7F;
/// Pass 1 marks floor and ceiling pixels with this (radiance is never negative).
constexpr float kPlaneMarker = -1.0F;

/// floor(log2(x)) for a positive normal float, from its exponent bits.
inline int floor_log2(float x) {
  return static_cast<int>((std::bit_cast<std::uint32_t>(x) >> 23) & 0xFF) - 127;
}

/// The mip level whose texels are about one pixel, for `texels_per_pixel_squared` (the square,
/// so that no square root is needed: level = floor(log2(x) / 2)).
inline int mip_level(const Texture& texture, float texels_per_pixel_squared) {
  if (!(texels_per_pixel_squared > 1.0F)) return 0;
  return std::min(floor_log2(texels_per_pixel_squared) / 2, texture.size_log2);
}

/// Bilinear sample of one mip level at (s, t) in that level's texels; the tile wraps.
inline float bilinear(const Texture& texture, int level, float s, float t) {
  const int size_log2 = texture.size_log2 - level;
  const int mask = (1 << size_log2) - 1;
  s -= 0.5F;
  t -= 0.5F;
  // floor() by truncation and a correction: baseline x86-64 has no single floor instruction.
  int si = static_cast<int>(s), ti = static_cast<int>(t);
  si -= static_cast<float>(si) > s;
  ti -= static_cast<float>(ti) > t;
  const float fs = s - static_cast<float>(si), ft = t - static_cast<float>(ti);
  const int s0 = si & mask, t0 = ti & mask;
  const int s1 = (s0 + 1) & mask, t1 = (t0 + 1) & mask;
  const float* texels = texture.levels[static_cast<std::size_t>(level)].data();
  const float* row0 = texels + (t0 << size_log2);
  const float* row1 = texels + (t1 << size_log2);
  const float top = row0[s0] + fs * (row0[s1] - row0[s0]);
  const float bottom = row1[s0] + fs * (row1[s1] - row1[s0]);
  return top + ft * (bottom - top);
}

/// A texel coordinate in 16.16 fixed point. Arithmetic wraps modulo 2^16 texels, which every
/// tile size divides, so wrapping agrees with the tile's own repetition.
inline std::uint32_t to_fixed(double texels) {
  return static_cast<std::uint32_t>(static_cast<std::int64_t>(std::floor(texels * 65536.0)));
}

/// bilinear() at fixed-point coordinates: no float-to-int conversion per pixel.
inline float bilinear_fixed(const Texture& texture, int level, std::uint32_t s, std::uint32_t t) {
  s -= 0x8000U;  // texel centres
  t -= 0x8000U;
  const int size_log2 = texture.size_log2 - level;
  const std::uint32_t mask = (1U << size_log2) - 1U;
  const std::uint32_t s0 = (s >> 16) & mask, t0 = (t >> 16) & mask;
  const std::uint32_t s1 = (s0 + 1U) & mask, t1 = (t0 + 1U) & mask;
  constexpr float kFraction = 1.0F / 65536.0F;
  const float fs = static_cast<float>(s & 0xFFFFU) * kFraction;
  const float ft = static_cast<float>(t & 0xFFFFU) * kFraction;
  const float* texels = texture.levels[static_cast<std::size_t>(level)].data();
  const float* row0 = texels + (t0 << size_log2);
  const float* row1 = texels + (t1 << size_log2);
  const float top = row0[s0] + fs * (row0[s1] - row0[s0]);
  const float bottom = row1[s0] + fs * (row1[s1] - row1[s0]);
  return top + ft * (bottom - top);
}

/// Texels per metre at a mip level.
inline float level_scale(const Texture& texture, int level) {
  return static_cast<float>(texture.texels_per_metre) / static_cast<float>(1 << level);
}

}  // namespace

Renderer::Renderer(const World& world, const CameraModel& camera) : world_(world), camera_(camera) {
  inverse_row_.resize(static_cast<std::size_t>(camera.height_px));
  column_radiance_.resize(static_cast<std::size_t>(camera.width_px) * camera.height_px);
  column_depth_.resize(column_radiance_.size());
  row_planes_.resize(static_cast<std::size_t>(camera.height_px));
  for (int v = 0; v < camera.height_px; ++v) {
    const double offset = v - camera.cy_px;
    inverse_row_[static_cast<std::size_t>(v)] =
        offset == 0.0 ? 0.0F : static_cast<float>(1.0 / offset);
  }
}

void Renderer::render(double x_m, double z_m, double theta_rad, float* radiance, float* depth_m) {
  const double cos_t = std::cos(theta_rad), sin_t = std::sin(theta_rad);
  // Pass 1, column by column: which surface each pixel sees (the ray casting), shading faces
  // and obstacle tops. Floor and ceiling pixels are only marked: pass 2 shades them row by row,
  // where depth, mip level and texture step are constant along a row and the texture is read
  // in order. Columns go into column-major buffers (writing down an image column directly would
  // touch a new cache line per pixel).
  const int width = camera_.width_px, rows = camera_.height_px;
  for (int u = 0; u < width; ++u) {
    render_column(u, x_m, z_m, cos_t, sin_t,
                  column_radiance_.data() + static_cast<std::size_t>(u) * rows,
                  column_depth_.data() + static_cast<std::size_t>(u) * rows);
  }
  // Pass 2. On row v the floor (or ceiling) is at depth t_v, and a pixel's ground point is
  // (x, z) + t_v (f + a_u r) with a_u = (u - cx) / fx: linear in u.
  const Texture& floor_texture = world_.textures[world_.floor_texture];
  const Texture& ceiling_texture = world_.textures[world_.ceiling_texture];
  const double h = camera_.height_m, ceiling = world_.ceiling_height_m;
  struct RowPlane {
    const Texture* texture = nullptr;
    float shade = 1.0F;
    float depth = 0.0F;
    int level = 0;
    std::uint32_t s0 = 0, t0 = 0, ds = 0, dt = 0;  // fixed-point texels at u = 0, step per pixel
  };
  constexpr int kBlock = 16;
  for (int v = 0; v < rows; ++v) {
    RowPlane plane;
    const double inverse = inverse_row_[static_cast<std::size_t>(v)];
    if (inverse > 0.0) {
      plane.texture = &floor_texture;
      plane.depth = static_cast<float>(camera_.fy_px * h * inverse);
    } else if (inverse < 0.0) {
      plane.texture = &ceiling_texture;
      plane.shade = kShadeCeiling;
      plane.depth = static_cast<float>(camera_.fy_px * (h - ceiling) * inverse);
    }
    if (plane.texture != nullptr) {
      const double t = plane.depth;
      const double surface = inverse > 0.0 ? h : ceiling - h;  // height of the eye above the plane
      const double tpm = plane.texture->texels_per_metre;
      const double lateral = t / camera_.fx_px, along = t * t / (camera_.fy_px * surface);
      plane.level = mip_level(*plane.texture, static_cast<float>(lateral * along * tpm * tpm));
      const double scale = level_scale(*plane.texture, plane.level);
      const double a0 = -camera_.cx_px / camera_.fx_px, da = 1.0 / camera_.fx_px;
      plane.s0 = to_fixed((x_m + t * (cos_t + a0 * sin_t)) * scale);
      plane.t0 = to_fixed((z_m + t * (sin_t - a0 * cos_t)) * scale);
      plane.ds = to_fixed(t * da * sin_t * scale);
      plane.dt = to_fixed(-t * da * cos_t * scale);
    }
    row_planes_[static_cast<std::size_t>(v)] = {
        plane.shade, plane.depth, plane.level, plane.s0,
        plane.t0,    plane.ds,    plane.dt,    plane.texture == &ceiling_texture};
  }
  // In 16 x 16 tiles, so that the column-major reads stay in cache.
  for (int v0 = 0; v0 < rows; v0 += kBlock)
    for (int u0 = 0; u0 < width; u0 += kBlock) {
      const int u1 = std::min(width, u0 + kBlock);
      for (int v = v0; v < std::min(rows, v0 + kBlock); ++v) {
        const RowParameters& plane = row_planes_[static_cast<std::size_t>(v)];
        const Texture& texture = plane.ceiling ? ceiling_texture : floor_texture;
        float* radiance_row = radiance + static_cast<std::size_t>(v) * width;
        float* depth_row = depth_m + static_cast<std::size_t>(v) * width;
        for (int u = u0; u < u1; ++u) {
          const std::size_t from = static_cast<std::size_t>(u) * rows + v;
          const float value = column_radiance_[from];
          if (value >= 0.0F) {
            radiance_row[u] = value;
            depth_row[u] = column_depth_[from];
            continue;
          }
          const auto step = static_cast<std::uint32_t>(u);
          radiance_row[u] =
              plane.shade * bilinear_fixed(texture, plane.level, plane.s0 + step * plane.ds,
                                           plane.t0 + step * plane.dt);
          depth_row[u] = plane.depth;
        }
      }
    }
}

void Renderer::render_column(int u, double x_m, double z_m, double cos_t, double sin_t,
                             float* radiance, float* depth_m) const {
  // `radiance` and `depth_m` are this column's, indexed by row.
  const CameraModel& cam = camera_;
  const OccupancyGrid& grid = world_.grid;
  const int rows = cam.height_px;
  const double h = cam.height_m, ceiling = world_.ceiling_height_m;
  // Ray on the ground plane, scaled so that its forward component is 1: the ray parameter is
  // the depth along the optical axis.
  const double a = (u - cam.cx_px) / cam.fx_px;
  const double dx = cos_t + a * sin_t, dz = sin_t - a * cos_t;
  const double lateral_m_per_pixel = 1.0 / cam.fx_px;  // times depth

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
    pixel_range(row_of(level, t1),
                t0 <= 0.0 ? std::numeric_limits<double>::infinity() : row_of(level, t0), first,
                end);
    if (level == 0.0) {  // the floor: shaded row by row in pass 2
      for (int v = first; v < end; ++v)
        radiance[static_cast<std::size_t>(v)] = kPlaneMarker;
      if (end > first) open_end = first;
      return;
    }
    // Footprint of a pixel: the geometric mean of its lateral extent t / fx and its extent
    // along the ray t^2 / (fy (h - level)), squared and in texels.
    const auto height_factor = static_cast<float>(cam.fy_px * (h - level));
    const auto footprint_factor =
        static_cast<float>(lateral_m_per_pixel / (cam.fy_px * (h - level)) *
                           texture.texels_per_metre * texture.texels_per_metre);
    const auto fx_m = static_cast<float>(x_m), fz_m = static_cast<float>(z_m);
    const auto fdx = static_cast<float>(dx), fdz = static_cast<float>(dz);
    for (int v = first; v < end; ++v) {
      const float t = height_factor * inverse_row_[static_cast<std::size_t>(v)];
      const int mip = mip_level(texture, t * t * t * footprint_factor);
      const float scale = level_scale(texture, mip);
      const auto i = static_cast<std::size_t>(v);
      radiance[i] =
          shade * bilinear(texture, mip, (fx_m + t * fdx) * scale, (fz_m + t * fdz) * scale);
      depth_m[i] = t;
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
  const auto width_cells = static_cast<int>(grid.width_cells);
  const auto height_cells = static_cast<int>(grid.height_cells);
  const float* heights = world_.cell_height_m.data();
  double t_enter = 0.0;           // where the ray entered the current cell
  bool entered_through_x = true;  // through a face of constant x (else of constant z)
  auto advance = [&] {
    if (t_max_x < t_max_z) {
      t_enter = t_max_x;
      t_max_x += delta_x;
      cx += step_x;
      entered_through_x = true;
    } else {
      t_enter = t_max_z;
      t_max_z += delta_z;
      cz += step_z;
      entered_through_x = false;
    }
  };
  auto inside = [&] { return cx >= 0 && cz >= 0 && cx < width_cells && cz < height_cells; };

  // The camera's own cell counts as floor, even in a collision. A run of free cells is drawn
  // once, when it ends: most of a ray's steps cross free cells, and each is then one lookup.
  double floor_from = 0.0;
  double previous_height = 0.0;
  while (open_end > 0) {
    advance();
    const bool in_map = inside();
    const std::size_t cell = in_map ? static_cast<std::size_t>(cz) * width_cells + cx : 0;
    const double height = in_map ? heights[cell] : ceiling;
    if (height == 0.0) {
      if (previous_height != 0.0) floor_from = t_enter;  // a new run of floor
      previous_height = 0.0;
      continue;
    }
    if (previous_height == 0.0) draw_top(0.0, floor_from, t_enter, floor_texture, 1.0F);
    const Texture& texture = in_map ? world_.textures[world_.cell_texture[cell]]
                                    : world_.textures[world_.outside_texture];
    if (height > previous_height) {
      // The face through which the ray entered, from the lower surface up to this cell's top.
      int first, end;
      pixel_range(row_of(height, t_enter), row_of(previous_height, t_enter), first, end);
      const double hit_x = x_m + t_enter * dx, hit_z = z_m + t_enter * dz;
      const double along = entered_through_x ? hit_z : hit_x;
      const float shade = entered_through_x ? kShadeXFace : kShadeZFace;
      // One mip level for the whole span (the face is at one depth); the texture row moves
      // linearly down the column.
      const float texels_per_pixel =
          static_cast<float>(t_enter * lateral_m_per_pixel * texture.texels_per_metre);
      const int level = mip_level(texture, texels_per_pixel * texels_per_pixel);
      const float scale = level_scale(texture, level);
      const std::uint32_t s_texel = to_fixed(along * scale);
      // Texture row: (ceiling - height above the floor) in texels, height = h - (v - cy) t / fy.
      std::uint32_t t_texel =
          to_fixed((ceiling - (h - (first - cam.cy_px) * t_enter / cam.fy_px)) * scale);
      const std::uint32_t row_step = to_fixed(t_enter / cam.fy_px * scale);
      const auto depth = static_cast<float>(t_enter);
      for (int v = first; v < end; ++v, t_texel += row_step) {
        const auto i = static_cast<std::size_t>(v);
        radiance[i] = shade * bilinear_fixed(texture, level, s_texel, t_texel);
        depth_m[i] = depth;
      }
      if (end > first) open_end = first;
    }
    if (height >= ceiling) break;
    const double t_exit = std::min(t_max_x, t_max_z);
    if (height < h) draw_top(height, t_enter, t_exit, texture, kShadeTop);
    // Done when what is left open lies above the ceiling's image at this depth.
    if (open_end <= static_cast<int>(std::ceil(row_of(ceiling, t_exit)))) break;
    previous_height = height;
  }
  // The rest of the column, from the top, is ceiling: shaded row by row in pass 2.
  for (int v = 0; v < open_end; ++v)
    radiance[static_cast<std::size_t>(v)] = kPlaneMarker;
}

}  // namespace omniflow::camera_sim
