// Cameras and styles: X,Y,Z and WxH arguments, style defaults, the fitted or the sensor's camera.
#include "app_common.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace ribbons_app {

namespace {

/** "X,Y,Z" into v; false for anything else or a non-finite number. */
bool
readTriple(const std::string& text, Eigen::Vector3f& v)
{
  char comma1 = 0, comma2 = 0, rest = 0;
  return std::sscanf(
           text.c_str(), "%f %c %f %c %f %c", &v.x(), &comma1, &v.y(), &comma2, &v.z(), &rest) ==
           5 &&
         comma1 == ',' && comma2 == ',' && v.allFinite();
}

} // namespace

Eigen::Vector3f
parseTriple(const std::string& text, const std::string& option)
{
  Eigen::Vector3f v;
  if (!readTriple(text, v) || v.norm() == 0.f)
    throw Failure(
      usage, option + " must be three numbers X,Y,Z, not all 0 (such as 0,1,0); got " + text + ".");
  return v;
}

Eigen::Vector3f
parseViewpoint(const std::string& text)
{
  Eigen::Vector3f v;
  if (!readTriple(text, v))
    throw Failure(usage,
                  "--viewpoint must be sensor or three numbers X,Y,Z (such as 0,0,0); got " + text +
                    ".");
  return v;
}

pcl_ribbons::StrokeStyle
parseStyle(const std::string& name)
{
  if (name == "shaded")
    return pcl_ribbons::StrokeStyle::shaded;
  if (name == "hatching")
    return pcl_ribbons::StrokeStyle::hatching;
  if (name == "cross")
    return pcl_ribbons::StrokeStyle::cross_hatching;
  if (name == "silhouette")
    return pcl_ribbons::StrokeStyle::silhouette;
  throw Failure(usage,
                "--style must be shaded, hatching, cross or silhouette; got \"" + name + "\".");
}

float
defaultPen(const pcl_ribbons::StrokeParams& style)
{
  using S = pcl_ribbons::StrokeStyle;
  // One pen for every density (docs/design.md, "One pen"): hatching's is the width strokes
  // `spacing` apart have on a dense cloud. Silhouettes keep their widths (a thin pen broke the
  // outline: docs/tuning.md); shaded strips must cover the surface.
  if ((style.style == S::hatching || style.style == S::cross_hatching) && style.spacing > 0.f)
    return pcl_ribbons::spacingPen(style);
  return 0.f;
}

std::pair<float, float>
parseLight(const std::string& text)
{
  float az = 0.f, el = 0.f;
  char comma = 0, rest = 0;
  if (std::sscanf(text.c_str(), "%f %c %f %c", &az, &comma, &el, &rest) != 3 || comma != ',' ||
      !std::isfinite(az) || !std::isfinite(el) || std::abs(az) > 360.f || std::abs(el) > 90.f)
    throw Failure(usage,
                  "--light must be AZ,EL in degrees, AZ from -360 to 360 right of the eye and "
                  "EL from -90 to 90 above it (such as 30,20); got " +
                    text + ".");
  return { az, el };
}

void
applyStyleDefaults(pcl_ribbons::StrokeParams& style,
                   bool wmax_given,
                   bool tau_given,
                   bool spacing_given,
                   bool pen_given)
{
  // Hatching is thinned to strokes 3 px apart (docs/design.md, "Stroke density"). Shaded strips
  // must cover the surface, and silhouettes are lines along the outline, not a texture to thin:
  // both draw every ribbon unless --spacing says otherwise. Chosen as measured: docs/tuning.md.
  if (!spacing_given)
    style.spacing = style.style == pcl_ribbons::StrokeStyle::hatching ||
                        style.style == pcl_ribbons::StrokeStyle::cross_hatching
                      ? 3.f
                      : 0.f;
  // Shaded strips must cover the surface; silhouette fins are seen edge on and need more width.
  if (!wmax_given && style.style == pcl_ribbons::StrokeStyle::shaded)
    style.wmax = 1.5f;
  if (!wmax_given && style.style == pcl_ribbons::StrokeStyle::silhouette)
    style.wmax = 3.0f;
  // The silhouettes' width threshold: chosen as measured: docs/tuning.md.
  if (!tau_given && style.style == pcl_ribbons::StrokeStyle::silhouette)
    style.tau = 0.7f;
  if (!pen_given)
    style.pen = defaultPen(style);
}

namespace {

/**
 * The valid nodes that make up the bulk of the cloud: inside the box of the 1st to 99th
 * percentile of each coordinate, grown by a quarter of its size on every side. A clean cloud
 * keeps every point; stray points far out (outliers, a wall behind a scan) are left out.
 */
std::vector<Eigen::Vector3f>
bulkOf(const pcl_ribbons::RibbonGraph& g, bool all)
{
  std::vector<Eigen::Vector3f> pts;
  for (std::size_t i = 0; i < g.size(); ++i)
    if (g.valid[i])
      pts.push_back(g.xyz[i]);
  if (all || pts.size() < 100)
    return pts;
  Eigen::Vector3f lo, hi;
  std::vector<float> c(pts.size());
  for (int a = 0; a < 3; ++a) {
    for (std::size_t i = 0; i < pts.size(); ++i)
      c[i] = pts[i][a];
    const std::size_t k1 = c.size() / 100, k99 = c.size() - 1 - c.size() / 100;
    std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(k1), c.end());
    lo[a] = c[k1];
    std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(k99), c.end());
    hi[a] = c[k99];
  }
  const Eigen::Vector3f margin = 0.25f * (hi - lo);
  lo -= margin;
  hi += margin;
  std::vector<Eigen::Vector3f> bulk;
  for (const auto& p : pts)
    if ((p.array() >= lo.array()).all() && (p.array() <= hi.array()).all())
      bulk.push_back(p);
  return bulk;
}

} // namespace

pcl_ribbons::Camera
fittedCamera(const pcl_ribbons::RibbonGraph& g,
             const CameraOptions& asked,
             float aspect,
             CameraChoice* said)
{
  CameraChoice choice = chooseCamera(asked);
  CameraOptions o = asked;
  o.camera = choice.camera;
  if (choice.camera == "file") {
    pcl_ribbons::Camera cam = cameraOfFile(*o.file, o);
    if (said)
      *said = choice;
    return cam;
  }
  const bool by_default = asked.camera.empty();
  const std::vector<Eigen::Vector3f> pts = bulkOf(g, o.fit == "all");
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& p : pts) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3f centre =
    pts.empty() ? Eigen::Vector3f::Zero() : Eigen::Vector3f(0.5f * (lo + hi));
  pcl_ribbons::Camera cam;
  if (o.camera == "sensor") {
    // PCL's convention, as pcl_viewer applies it: the points are in the sensor's own frame and
    // VIEWPOINT is the sensor's pose in the world (pcl_viewer draws pose * points). Seen from the
    // sensor, that is from its origin along its +z, +x to the right and +y down, in the points'
    // own coordinates, whatever the pose: a Kinect or stereo scan comes out as the sensor saw it.
    const Eigen::Vector3f eye = (-o.origin).cast<float>(); // (0, 0, 0) in the input's coordinates
    const Eigen::Vector3f dir = Eigen::Vector3f::UnitZ(), up = -Eigen::Vector3f::UnitY();
    const Eigen::Vector3f right = dir.cross(up);
    double depth_sum = 0.0;
    std::size_t in_front = 0;
    float half = 0.f;
    for (const auto& p : pts) {
      const Eigen::Vector3f d = p - eye;
      const float depth = d.dot(dir);
      if (!(depth > 0.f))
        continue;
      ++in_front;
      depth_sum += depth;
      half =
        std::max({ half, std::abs(d.dot(up)) / depth, std::abs(d.dot(right)) / depth / aspect });
    }
    if (in_front == 0 && by_default) {
      // Chosen by default for its grid or pose, but the points are not in the sensor's frame.
      CameraOptions fitted = asked;
      fitted.camera = "fit";
      pcl_ribbons::Camera c = fittedCamera(g, fitted, aspect);
      if (said)
        *said = { "fit", choice.why + ", but no point in front of its sensor" };
      return c;
    }
    if (in_front == 0)
      throw Failure(usage,
                    "--camera sensor: no point lies in front of the sensor (it looks along the "
                    "points' +z axis; the cloud is not a scan in its sensor's frame).");
    cam.eye = eye;
    cam.focal = eye + static_cast<float>(depth_sum / in_front) * dir;
    cam.up = up;
    cam.view_angle_deg =
      std::clamp(2.f * std::atan(1.05f * half) * 180.f / static_cast<float>(M_PI), 1.f, 150.f);
  }
  else if (o.fit == "all" || o.distance > 0.f) {
    // The bounding sphere of every point (or a given distance).
    float radius = 1e-6f;
    for (const auto& p : pts)
      radius = std::max(radius, (p - centre).norm());
    cam = pcl_ribbons::Camera::fit(centre, radius, o.azimuth, o.elevation, o.distance);
  }
  else
    cam = pcl_ribbons::Camera::fitPoints(pts, o.azimuth, o.elevation, aspect);
  if (!o.up.empty()) {
    const Eigen::Vector3f want = parseTriple(o.up, "--up");
    const Eigen::Vector3f dir = (cam.focal - cam.eye).normalized();
    const Eigen::Vector3f up = want - want.dot(dir) * dir;
    if (!(up.norm() > 1e-3f * want.norm()))
      throw Failure(usage, "--up " + o.up + " points along the view direction; choose another.");
    cam.up = up.normalized();
  }
  if (said)
    *said = choice;
  return cam;
}

std::pair<int, int>
parseSize(const std::string& text, int most)
{
  int w = 0, h = 0;
  char x = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') ||
      w < 16 || h < 16 || w > most || h > most)
    throw Failure(usage,
                  "--size must be WIDTHxHEIGHT with each side 16 to " + std::to_string(most) +
                    " pixels, like 800x600; got \"" + text + "\".");
  return { w, h };
}

pcl_ribbons::StrokeParams
drawnStyle(pcl_ribbons::StrokeParams style, SilhouetteLines lines, const CameraChoice& camera)
{
  style.contours = lines == SilhouetteLines::contours ||
                   (lines == SilhouetteLines::by_camera && camera.camera == "sensor");
  return style;
}

} // namespace ribbons_app
