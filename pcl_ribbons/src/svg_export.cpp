#include <pcl_ribbons/svg_export.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <pcl_ribbons/detail/files.h>
#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {

Projection::Projection(const Camera& c, int width, int height)
  : eye_(c.eye)
  , orthographic_(c.orthographic)
  , cx_(0.5f * width)
  , cy_(0.5f * height)
{
  // View axes as vtkCamera: z backwards (from focal point to eye), y the view-up.
  const Eigen::Vector3f back = (c.eye - c.focal).normalized();
  const Eigen::Vector3f right = c.up.cross(back).normalized();
  const Eigen::Vector3f up = back.cross(right);
  rotation_.row(0) = right;
  rotation_.row(1) = up;
  rotation_.row(2) = back;
  // VTK's view angle is vertical; pixels are square.
  focal_px_ = 0.5f * height / std::tan(0.5f * c.view_angle_deg * static_cast<float>(M_PI) / 180.f);
  ortho_px_ = 0.5f * height / c.parallel_scale;
}

Eigen::Vector3f
Projection::operator()(const Eigen::Vector3f& p) const
{
  const Eigen::Vector3f v = rotation_ * (p - eye_);
  const float depth = -v.z();
  const float scale = orthographic_ ? ortho_px_ : focal_px_ / depth;
  return Eigen::Vector3f(cx_ + v.x() * scale, cy_ - v.y() * scale, depth);
}

float
Projection::pixelsPerUnit(float depth) const
{
  return orthographic_ ? ortho_px_ : focal_px_ / depth;
}

namespace {

/** Nearest depth per pixel of the occluder strips. */
class DepthBuffer
{
public:
  DepthBuffer(int w, int h)
    : w_(w)
    , h_(h)
    , depth_(static_cast<std::size_t>(w) * h, std::numeric_limits<float>::infinity())
  {
  }

  void triangle(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3f& c)
  {
    if (!(a.z() > 0.f && b.z() > 0.f && c.z() > 0.f))
      return; // behind the eye
    const float area = (b.x() - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (b.y() - a.y());
    if (!(std::abs(area) > 1e-12f))
      return;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({ a.x(), b.x(), c.x() }))));
    const int x1 = std::min(w_ - 1, static_cast<int>(std::ceil(std::max({ a.x(), b.x(), c.x() }))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({ a.y(), b.y(), c.y() }))));
    const int y1 = std::min(h_ - 1, static_cast<int>(std::ceil(std::max({ a.y(), b.y(), c.y() }))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const float px = x + 0.5f, py = y + 0.5f;
        const float wa = ((b.x() - px) * (c.y() - py) - (c.x() - px) * (b.y() - py)) / area;
        const float wb = ((c.x() - px) * (a.y() - py) - (a.x() - px) * (c.y() - py)) / area;
        const float wc = 1.f - wa - wb;
        if (wa < 0.f || wb < 0.f || wc < 0.f)
          continue;
        float& d = depth_[static_cast<std::size_t>(y) * w_ + x];
        d = std::min(d, wa * a.z() + wb * b.z() + wc * c.z());
      }
  }

  /** Nearest occluder depth at the pixel holding (x, y). */
  float at(float x, float y) const
  {
    const int px = std::min(w_ - 1, std::max(0, static_cast<int>(x)));
    const int py = std::min(h_ - 1, std::max(0, static_cast<int>(y)));
    return depth_[static_cast<std::size_t>(py) * w_ + px];
  }

private:
  int w_, h_;
  std::vector<float> depth_;
};

std::string
hex(const Eigen::Vector3f& c)
{
  char b[8];
  auto ch = [](float v) { return static_cast<int>(std::lround(std::clamp(v, 0.f, 1.f) * 255.f)); };
  std::snprintf(b, sizeof b, "#%02x%02x%02x", ch(c.x()), ch(c.y()), ch(c.z()));
  return b;
}

} // namespace

std::string
strokesToSVG(const StrokeSource& src,
             const Camera& camera,
             const StrokeParams& style,
             const SvgOptions& options)
{
  const Projection project(camera, options.width, options.height);
  StrokeGeometry geometry;
  buildStrokes(src, camera, style, geometry);
  DepthBuffer z(options.width, options.height);
  const StripMesh& occ = geometry.occluders;
  std::vector<Eigen::Vector3f> projected(occ.positions.size());
  for (std::size_t i = 0; i < occ.positions.size(); ++i)
    projected[i] = project(occ.positions[i]);
  for (std::size_t s = 0; s < occ.strips(); ++s)
    for (std::uint32_t i = occ.offsets[s]; i + 2 < occ.offsets[s + 1]; ++i)
      z.triangle(projected[i], projected[i + 1], projected[i + 2]);

  std::string out;
  char buf[96];
  std::snprintf(buf,
                sizeof buf,
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" ",
                options.width,
                options.height);
  out = std::string("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n") + buf;
  std::snprintf(buf, sizeof buf, "viewBox=\"0 0 %d %d\">\n", options.width, options.height);
  out += buf;
  out += "<rect width=\"100%\" height=\"100%\" fill=\"" + hex(options.paper) + "\"/>\n";
  out += "<g fill=\"none\" stroke=\"" + hex(options.ink) +
         "\" stroke-linecap=\"round\" stroke-linejoin=\"round\">\n";

  std::vector<Eigen::Vector2f> piece;
  float width_sum = 0.f;
  auto flush = [&]() {
    if (piece.size() >= 2) {
      std::snprintf(buf, sizeof buf, "<path stroke-width=\"%.3g\" d=\"", width_sum / piece.size());
      out += buf;
      for (std::size_t i = 0; i < piece.size(); ++i) {
        std::snprintf(
          buf, sizeof buf, "%s%.2f %.2f", i == 0 ? "M" : " L", piece[i].x(), piece[i].y());
        out += buf;
      }
      out += "\"/>\n";
    }
    piece.clear();
    width_sum = 0.f;
  };
  const float w = static_cast<float>(options.width), h = static_cast<float>(options.height);
  for (const StrokePolyline& line : strokePolylines(src, camera, style)) {
    for (std::size_t i = 0; i < line.points.size(); ++i) {
      const index_t p = line.points[i];
      const Eigen::Vector3f q = project(src.graph().xyz[p]);
      const bool inside = q.z() > 0.f && q.x() >= 0.f && q.y() >= 0.f && q.x() < w && q.y() < h;
      const float width_px = inside ? line.widths[i] * project.pixelsPerUnit(q.z()) : 0.f;
      const bool visible =
        inside && width_px >= options.min_width_px &&
        q.z() <= z.at(q.x(), q.y()) + options.depth_tolerance * src.graph().scale[p];
      if (!visible) {
        flush();
        continue;
      }
      piece.emplace_back(q.x(), q.y());
      width_sum += width_px;
    }
    flush();
  }
  out += "</g>\n</svg>\n";
  return out;
}

void
saveSVG(const std::string& path,
        const StrokeSource& source,
        const Camera& camera,
        const StrokeParams& style,
        const SvgOptions& options)
{
  detail::writeFileAtomically(path, strokesToSVG(source, camera, style, options));
}

} // namespace pcl_ribbons
