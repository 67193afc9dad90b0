// A view's stroke widths (§5.1) and screen points: which ribbons can be seen, the data's edges
// for silhouettes (§5.2), and the pass's SSE twin, bit for bit the same.
#include "view_widths.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include <Eigen/Geometry>
#include <cstddef>

#include <pcl_ribbons/detail/large_buffers.h>
#include "stroke_layout.h"
#include <pcl_ribbons/stroke_geometry.h>
#include <pcl_ribbons/types.h>

#include "view_steps.h"

namespace pcl_ribbons {

namespace {
std::atomic<bool> portable_stroke_loops{ false };
} // namespace

void
detail::usePortableStrokeLoops(bool portable)
{
  portable_stroke_loops.store(portable);
}

bool
strokes::portableStrokeLoops()
{
  return portable_stroke_loops.load();
}

float
strokeWidth(const StrokeParams& style,
            const Eigen::Vector3f& normal,
            const Eigen::Vector3f& view_direction,
            float scale)
{
  return strokes::widthOf(style, normal, view_direction, scale);
}

float
spacingPen(const StrokeParams& style)
{
  return strokes::penOfSpacing(style);
}

namespace strokes {

ViewShading::ViewShading(const Camera& camera, const StrokeParams& style, bool spacing)
{
  const Eigen::Vector3f back = (camera.eye - camera.focal).normalized();
  const Eigen::Vector3f right = camera.up.cross(back).normalized();
  const Eigen::Vector3f up = back.cross(right);
  if (style.lit() &&
      (style.style == StrokeStyle::hatching || style.style == StrokeStyle::cross_hatching)) {
    // In the camera's axes (x right, y up, z back towards the eye) the light lies at azimuth az
    // about y and elevation el above the x-z plane: the eye's direction turned by
    // Ry(az) Rx(el), which takes z to (cos el sin az, sin el, cos el cos az).
    const float az = style.light_azimuth_deg * static_cast<float>(M_PI) / 180.f;
    const float el = style.light_elevation_deg * static_cast<float>(M_PI) / 180.f;
    Eigen::Matrix3f ry, rx, axes;
    ry << std::cos(az), 0.f, std::sin(az), 0.f, 1.f, 0.f, -std::sin(az), 0.f, std::cos(az);
    rx << 1.f, 0.f, 0.f, 0.f, std::cos(el), std::sin(el), 0.f, -std::sin(el), std::cos(el);
    axes.row(0) = right;
    axes.row(1) = up;
    axes.row(2) = back;
    lit = true;
    turn = axes.transpose() * ry * rx * axes;
  }
  if (!spacing && camera.width_px > 0 && camera.height_px > 0) {
    pen_scale_px = penScalePx(style);
    pen_px = pen_scale_px > 0.f ? style.pen : 0.f;
    const Projection project(camera, camera.width_px, camera.height_px);
    eye = camera.eye;
    forward = -back;
    orthographic = camera.orthographic;
    focal_px = project.focalPx();
    ortho_px = project.orthoPx();
  }
}

/**
 * Where p lies at the edge of the data: the unit tangent direction away from its links. Inside,
 * a point has a link in each of its four directions (Left/Right/Up/Down) and their directions
 * cancel; at an edge one or two are missing and the rest lean inwards.
 */
Eigen::Vector3f
outwardAt(const RibbonGraph& g, index_t p)
{
  // Inside (every link there, most points) or alone: zero, without the four normalisations.
  const int links = (g.left[p] != p) + (g.right[p] != p) + (g.up[p] != p) + (g.down[p] != p);
  if (links == 0 || links == 4)
    return Eigen::Vector3f::Zero();
  return outwardFrom(g, p, g.normal[p], [p](index_t q) { return q != p; });
}

#if defined(__SSE2__)
WidthsAndScreenSse::WidthsAndScreenSse(const Projection& project,
                                       const Camera& camera,
                                       const StrokeParams& style)
  : project_(project)
  , camera_(camera)
  , style_(style)
{
  const Eigen::Matrix3f& m = project.rotation();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      m_[r][c] = _mm_set1_ps(m(r, c));
  for (int a = 0; a < 3; ++a) {
    eye_[a] = _mm_set1_ps(project.eye()[a]);
    camera_eye_[a] = _mm_set1_ps(camera.eye[a]);
  }
  // The view direction of an orthographic camera is one for all points.
  const Eigen::Vector3f flat = (camera.focal - camera.eye).normalized();
  for (int a = 0; a < 3; ++a)
    flat_[a] = _mm_set1_ps(flat[a]);
}

void
WidthsAndScreenSse::operator()(const StrokeLayout& layout,
                               std::size_t b,
                               std::size_t e,
                               float* width,
                               ScreenPoint* screen) const
{
  using P = StrokeLayout::Point;
  static_assert(offsetof(P, normal) == 12 && offsetof(P, scale) == 36, "the loads below");
  static_assert(sizeof(ScreenPoint) == 16, "four floats");
  const auto splat = [](float v) { return _mm_set1_ps(v); };
  const auto select = [](__m128 mask, __m128 a, __m128 b) {
    return _mm_or_ps(_mm_and_ps(mask, a), _mm_andnot_ps(mask, b));
  };
  const __m128 cx = splat(project_.centre().x()), cy = splat(project_.centre().y());
  const bool ortho = project_.orthographic();
  const __m128 focal = splat(project_.focalPx()), ortho_px = splat(project_.orthoPx());
  const __m128 zero = _mm_setzero_ps(), one = splat(1.f);
  const __m128 sign = splat(-0.f), abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  const bool shaded = style_.style == StrokeStyle::shaded;
  const __m128 wmax = splat(style_.wmax), tau = splat(style_.tau);
  std::size_t i = b;
  for (; i + 4 <= e; i += 4) {
    const P* pts = layout.points.data() + i;
    __m128 x = _mm_loadu_ps(pts[0].x.data()), y = _mm_loadu_ps(pts[1].x.data()),
           z = _mm_loadu_ps(pts[2].x.data()), nx = _mm_loadu_ps(pts[3].x.data());
    _MM_TRANSPOSE4_PS(x, y, z, nx); // x, y, z and the normal's x of the four points
    __m128 ny = _mm_loadu_ps(pts[0].normal.data() + 1), nz = _mm_loadu_ps(pts[1].normal.data() + 1),
           s0 = _mm_loadu_ps(pts[2].normal.data() + 1), s1 = _mm_loadu_ps(pts[3].normal.data() + 1);
    _MM_TRANSPOSE4_PS(ny, nz, s0, s1); // the normal's y and z (then the sides', unused)
    const __m128 scale = _mm_setr_ps(pts[0].scale, pts[1].scale, pts[2].scale, pts[3].scale);
    // screenPoint: Projection::withScale.
    const __m128 dx = _mm_sub_ps(x, eye_[0]), dy = _mm_sub_ps(y, eye_[1]),
                 dz = _mm_sub_ps(z, eye_[2]);
    const auto row = [&](int r) {
      return _mm_add_ps(_mm_mul_ps(m_[r][0], dx),
                        _mm_add_ps(_mm_mul_ps(m_[r][1], dy), _mm_mul_ps(m_[r][2], dz)));
    };
    const __m128 vx = row(0), vy = row(1), vz = row(2);
    const __m128 depth = _mm_xor_ps(vz, sign);
    const __m128 k = ortho ? ortho_px : _mm_div_ps(focal, depth);
    __m128 sx = _mm_add_ps(cx, _mm_mul_ps(vx, k)), sy = _mm_sub_ps(cy, _mm_mul_ps(vy, k)),
           sd = depth, sk = select(_mm_cmpgt_ps(depth, zero), k, one);
    _MM_TRANSPOSE4_PS(sx, sy, sd, sk);
    _mm_storeu_ps(&screen[i].x, sx);
    _mm_storeu_ps(&screen[i + 1].x, sy);
    _mm_storeu_ps(&screen[i + 2].x, sd);
    _mm_storeu_ps(&screen[i + 3].x, sk);
    // widthAt: widthOf with Camera::viewDirection.
    __m128 wx = flat_[0], wy = flat_[1], wz = flat_[2];
    if (!ortho) {
      wx = _mm_sub_ps(x, camera_eye_[0]), wy = _mm_sub_ps(y, camera_eye_[1]),
      wz = _mm_sub_ps(z, camera_eye_[2]);
      const __m128 n2 =
        _mm_add_ps(_mm_mul_ps(wx, wx), _mm_add_ps(_mm_mul_ps(wy, wy), _mm_mul_ps(wz, wz)));
      const __m128 positive = _mm_cmpgt_ps(n2, zero), root = _mm_sqrt_ps(n2);
      wx = select(positive, _mm_div_ps(wx, root), wx);
      wy = select(positive, _mm_div_ps(wy, root), wy);
      wz = select(positive, _mm_div_ps(wz, root), wz);
    }
    __m128 w;
    if (shaded)
      w = _mm_mul_ps(wmax, scale);
    else {
      const __m128 dot =
        _mm_add_ps(_mm_mul_ps(nx, wx), _mm_add_ps(_mm_mul_ps(ny, wy), _mm_mul_ps(nz, wz)));
      const __m128 abs_cos = _mm_and_ps(dot, abs_mask);
      w = _mm_mul_ps(_mm_mul_ps(wmax, _mm_sub_ps(_mm_sub_ps(one, abs_cos), tau)), scale);
    }
    _mm_storeu_ps(width + i, w);
  }
  for (; i < e; ++i) {
    const P& p = layout.points[i];
    screen[i] = screenPoint(project_, p.x);
    width[i] = widthOf(style_, p.normal, camera_.viewDirection(p.x), p.scale);
  }
}
#endif

/** layoutWidths with nothing after each ribbon. */
void
layoutWidths(const StrokeLayout& layout,
             const RibbonGraph& g,
             const Camera& camera,
             const StrokeParams& style,
             const std::vector<std::uint8_t>& visible,
             int threads,
             Widths& width,
             Spacing* spacing)
{
  layoutWidths(layout, g, camera, style, visible, threads, width, spacing, [](std::size_t) {});
}

/**
 * The spacing for a camera, into `s` (its buffer reused, sized for every layout point; the
 * points are projected with the widths, layoutWidths).
 */
void
spacingFor(const StrokeLayout& layout, const Camera& camera, const StrokeParams& style, Spacing& s)
{
  s.px = style.spacing;
  s.pen_scale_px = penScalePx(style);
  s.pen_px = s.pen_scale_px > 0.f ? style.pen : 0.f;
  s.width = camera.width_px;
  s.height = camera.height_px;
  if (s.active())
    detail::resizeLarge(s.screen, layout.points.size());
}

/**
 * With a spacing (and so a picture size): per ribbon, whether any of it can reach the picture.
 * A ribbon is left out where the box of its points, grown by its occluder's half width, lies in
 * front of the eye and its projection (Projection::screenBoxOf), grown by a pixel, misses the
 * picture: none of its points is in the picture (no run of it is drawn) and its occluder hides
 * nothing in it (Builder::occluderStride), and leaving it out changes nothing (a zoomed view shows
 * a part). Empty: every ribbon is visible.
 */
std::vector<std::uint8_t>
visibleRibbons(const StrokeLayout& layout,
               const Camera& camera,
               const StrokeParams& style,
               int threads)
{
  std::vector<std::uint8_t> visible;
  if (!(style.spacing > 0.f) || camera.width_px <= 0 || camera.height_px <= 0 ||
      layout.box_min.size() != layout.ribbons())
    return visible;
  const Projection project(camera, camera.width_px, camera.height_px);
  const float k = occluderHalfWidth(style);
  const float w = static_cast<float>(camera.width_px), h = static_cast<float>(camera.height_px);
  visible.assign(layout.ribbons(), 1);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(layout.ribbons()); ++r) {
    const float grow = k * layout.max_scale[r];
    const Eigen::Vector3f lo = layout.box_min[r] - Eigen::Vector3f::Constant(grow);
    const Eigen::Vector3f hi = layout.box_max[r] + Eigen::Vector3f::Constant(grow);
    Eigen::Vector4f box;
    if (project.screenBoxOf(lo, hi, box) &&
        (box[2] + 1.f < 0.f || box[3] + 1.f < 0.f || box[0] - 1.f > w || box[1] - 1.f > h))
      visible[r] = 0;
  }
  return visible;
}

} // namespace strokes

void
detail::viewPoints(const StrokeSource& src,
                   const Camera& camera,
                   const StrokeParams& style,
                   thread_count threads,
                   std::vector<float>& widths,
                   std::vector<Eigen::Vector4f>& screen)
{
  using namespace strokes;
  const int t = resolveThreadCount(threads);
  StrokeLayout fallback;
  const StrokeLayout& layout = layoutFor(src, style, fallback, t);
  Spacing spacing;
  spacingFor(layout, camera, style, spacing);
  Widths width;
  layoutWidths(layout, src.graph(), camera, style, {}, t, width, &spacing);
  widths.assign(width.begin(), width.end());
  screen.clear();
  for (const ScreenPoint& s : spacing.screen)
    screen.emplace_back(s.x, s.y, s.depth, s.px_per_unit);
}

} // namespace pcl_ribbons
