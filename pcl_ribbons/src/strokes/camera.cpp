// The camera and its projection, as VTK's vtkCamera does them: the eye e of §5 and its pixels.
#include <pcl_ribbons/stroke_geometry.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

namespace pcl_ribbons {

Camera
Camera::fit(const Eigen::Vector3f& centre,
            float radius,
            float azimuth_deg,
            float elevation_deg,
            float distance)
{
  Camera c;
  const float az = azimuth_deg * static_cast<float>(M_PI) / 180.f;
  const float el = elevation_deg * static_cast<float>(M_PI) / 180.f;
  const Eigen::Vector3f dir(std::sin(az) * std::cos(el), std::sin(el), std::cos(az) * std::cos(el));
  if (!(distance > 0.f))
    distance =
      1.08f * radius / std::sin(0.5f * c.view_angle_deg * static_cast<float>(M_PI) / 180.f);
  c.focal = centre;
  c.eye = centre + distance * dir;
  // View-up: +y, made orthogonal to the view (straight up or down falls back to -z).
  Eigen::Vector3f up = Eigen::Vector3f::UnitY();
  if (std::abs(dir.dot(up)) > 0.999f)
    up = -Eigen::Vector3f::UnitZ() * (dir.y() > 0.f ? 1.f : -1.f);
  c.up = (up - up.dot(dir) * dir).normalized();
  c.parallel_scale = radius;
  return c;
}

Camera
Camera::fitPoints(const std::vector<Eigen::Vector3f>& points,
                  float azimuth_deg,
                  float elevation_deg,
                  float aspect,
                  float fill)
{
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  if (points.empty())
    lo = hi = Eigen::Vector3f::Zero();
  const Eigen::Vector3f centre = 0.5f * (lo + hi);
  float radius = 1e-6f;
  for (const auto& p : points)
    radius = std::max(radius, (p - centre).norm());
  // The sphere's camera gives the direction and the view-up; the distance is then the least at
  // which every point lies within `fill` of the half-angle on the picture's limiting side.
  Camera c = fit(centre, radius, azimuth_deg, elevation_deg);
  const Eigen::Vector3f back = (c.eye - c.focal).normalized();
  const Eigen::Vector3f right = c.up.cross(back);
  const float tan_half = std::tan(0.5f * c.view_angle_deg * static_cast<float>(M_PI) / 180.f);
  const float a = aspect > 0.f ? aspect : 1.f;
  float distance = 0.f, lateral_max = 1e-6f;
  for (const auto& p : points) {
    const Eigen::Vector3f d = p - centre;
    const float lateral = std::max(std::abs(d.dot(right)) / a, std::abs(d.dot(c.up)));
    lateral_max = std::max(lateral_max, lateral);
    distance = std::max(distance, d.dot(back) + lateral / (fill * tan_half));
  }
  if (!(distance > 1e-3f * radius))
    distance = 1.08f * radius / std::sin(std::atan(tan_half));
  c.eye = centre + distance * back;
  c.parallel_scale = lateral_max / fill;
  return c;
}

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

} // namespace pcl_ribbons
