// The visible strokes as SVG paths: a z-buffer of the occluders, then each ink strip's visible
// centre line in pieces of about constant width.
#include <pcl_ribbons/svg_export.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/files.h>

namespace pcl_ribbons {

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

/** The occluder strips, projected, into the nearest depth per pixel. */
void
addOccluders(const StripMesh& occ, const Projection& project, DepthBuffer& z)
{
  std::vector<Eigen::Vector3f> projected(occ.positions.size());
  for (std::size_t i = 0; i < occ.positions.size(); ++i)
    projected[i] = project(occ.positions[i]);
  for (std::size_t s = 0; s < occ.strips(); ++s)
    for (std::uint32_t i = occ.offsets[s]; i + 2 < occ.offsets[s + 1]; ++i)
      z.triangle(projected[i], projected[i + 1], projected[i + 2]);
}

/** The document up to the strokes: the page, the paper and the ink's group. */
std::string
svgHead(const SvgOptions& options)
{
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
         "\" stroke-linecap=\"butt\" stroke-linejoin=\"bevel\" shape-rendering=\"crispEdges\">\n";
  return out;
}

} // namespace

struct SvgInParts::Impl
{
  Impl(const Camera& c, const StrokeParams& st, const SvgOptions& o)
    : style(st)
    , options(o)
    , project(c, o.width, o.height)
    , z(o.width, o.height)
  {
  }
  StrokeParams style;
  SvgOptions options;
  Projection project;
  DepthBuffer z;
};

SvgInParts::SvgInParts(const Camera& camera, const StrokeParams& style, const SvgOptions& options)
  : impl_(std::make_unique<Impl>(camera, style, options))
{
}

SvgInParts::~SvgInParts() = default;

void
SvgInParts::occlude(const StripMesh& occluders)
{
  addOccluders(occluders, impl_->project, impl_->z);
}

std::string
SvgInParts::head() const
{
  return svgHead(impl_->options);
}

std::string
SvgInParts::tail()
{
  return "</g>\n</svg>\n";
}

std::string
SvgInParts::paths(const StripMesh& ink) const
{
  const SvgOptions& options = impl_->options;
  const StrokeParams& style = impl_->style;
  const Projection& project = impl_->project;
  const DepthBuffer& z = impl_->z;
  std::string out;
  char buf[96];

  // The ink strips the PNG draws, as centre lines: ribbon point i of a strip has its two corners
  // at vertices 2i and 2i + 1; its centre is their middle and its width on screen their distance
  // (so foreshortening narrows it as in the PNG). Half a segment is drawn where its middle is not
  // behind the occluders' z-buffer (within SvgOptions::depth_tolerance of the segment's length).
  // Consecutive visible pieces of similar width make one path, of their mean width.
  struct Corner
  {
    Eigen::Vector2f centre;
    Eigen::Vector2f half; ///< from the centre to one corner, on screen
    float width_px;
    float depth;
  };
  std::vector<Corner> corners;
  std::vector<Eigen::Vector2f> piece;
  float width_sum = 0.f;
  std::size_t width_count = 0;
  auto flush = [&]() {
    if (piece.size() >= 2 && width_count > 0) {
      const float width = width_sum / static_cast<float>(width_count);
      if (width >= options.min_width_px) {
        std::snprintf(buf, sizeof buf, "<path stroke-width=\"%.3g\" d=\"", width);
        out += buf;
        for (std::size_t i = 0; i < piece.size(); ++i) {
          std::snprintf(
            buf, sizeof buf, "%s%.2f %.2f", i == 0 ? "M" : " L", piece[i].x(), piece[i].y());
          out += buf;
        }
        out += "\"/>\n";
      }
    }
    piece.clear();
    width_sum = 0.f;
    width_count = 0;
  };
  const float w = static_cast<float>(options.width), h = static_cast<float>(options.height);
  // Silhouette fins stand out of the surface, and often only their outer half shows: they are
  // drawn as two lanes of half the width, each tested on its own. Other strokes (contour lines
  // too) lie on the surface and are drawn whole.
  const bool lanes = style.style == StrokeStyle::silhouette && !style.contours;
  const float lane_offsets_split[2] = { 0.5f, -0.5f };
  const float lane_offsets_whole[1] = { 0.f };
  const float* lane_offset = lanes ? lane_offsets_split : lane_offsets_whole;
  const int lane_count = lanes ? 2 : 1;
  for (std::size_t s = 0; s < ink.strips(); ++s) {
    const std::uint32_t first = ink.offsets[s], last = ink.offsets[s + 1];
    corners.clear();
    for (std::uint32_t v = first; v + 1 < last; v += 2) {
      const Eigen::Vector3f a = project(ink.positions[v]), b = project(ink.positions[v + 1]);
      corners.push_back({ 0.5f * (a.head<2>() + b.head<2>()),
                          0.5f * (a.head<2>() - b.head<2>()),
                          (a.head<2>() - b.head<2>()).norm(),
                          0.5f * (a.z() + b.z()) });
    }
    for (int lane = 0; lane < lane_count; ++lane) {
      const float offset = lane_offset[lane];
      const float width_share = lanes ? 0.5f : 1.f;
      for (std::size_t i = 0; i + 1 < corners.size(); ++i) {
        const std::uint32_t v = first + 2 * static_cast<std::uint32_t>(i);
        const float tolerance =
          options.depth_tolerance * (ink.positions[v] - ink.positions[v + 3]).norm();
        const Corner& a = corners[i];
        const Corner& b = corners[i + 1];
        const Eigen::Vector2f a_centre = a.centre + offset * a.half;
        const Eigen::Vector2f b_centre = b.centre + offset * b.half;
        // Each segment in two halves, each tested at its middle: a stroke is cut about where
        // the PNG's depth test cuts it.
        for (int half = 0; half < 2; ++half) {
          const float t0 = 0.5f * half, t1 = t0 + 0.5f, tm = 0.5f * (t0 + t1);
          const Eigen::Vector2f p0 = a_centre + t0 * (b_centre - a_centre);
          const Eigen::Vector2f p1 = a_centre + t1 * (b_centre - a_centre);
          const Eigen::Vector2f mid = 0.5f * (p0 + p1);
          const float depth = a.depth + tm * (b.depth - a.depth);
          const bool inside = a.depth > 0.f && b.depth > 0.f && mid.x() >= 0.f && mid.y() >= 0.f &&
                              mid.x() < w && mid.y() < h;
          const bool visible = inside && depth <= z.at(mid.x(), mid.y()) + tolerance;
          const float seg_width = width_share * (a.width_px + tm * (b.width_px - a.width_px));
          if (!visible) {
            flush();
            continue;
          }
          // A new path where the width changes by more than about 15%.
          if (!piece.empty() && width_count > 0) {
            const float mean = width_sum / static_cast<float>(width_count);
            if (seg_width > 1.15f * mean || seg_width < 0.87f * mean) {
              const Eigen::Vector2f joint = piece.back();
              flush();
              piece.push_back(joint);
            }
          }
          if (piece.empty())
            piece.push_back(p0);
          piece.push_back(p1);
          width_sum += seg_width;
          ++width_count;
        }
      }
      flush();
    }
  }
  return out;
}

std::string
strokesToSVG(const StrokeSource& src,
             const Camera& camera,
             const StrokeParams& style,
             const SvgOptions& options)
{
  StrokeGeometry geometry;
  buildStrokes(src, camera, style, geometry);
  geometry.scratch.release(); // one drawing: its working buffers are not kept for a redraw
  SvgInParts svg(camera, style, options);
  svg.occlude(geometry.occluders);
  return svg.head() + svg.paths(geometry.shaded) + SvgInParts::tail();
}

void
saveSVG(const std::string& path,
        const StrokeSource& source,
        const Camera& camera,
        const StrokeParams& style,
        const SvgOptions& options)
{
  writeFileAtomically(path, strokesToSVG(source, camera, style, options));
}

} // namespace pcl_ribbons
