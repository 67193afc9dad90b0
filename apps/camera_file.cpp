// The camera as data: the sensor facts the default camera is chosen from, and camera files in
// pcl_viewer's format (read and written in pcl_viewer's coordinates, the points moved by their
// VIEWPOINT).
#include "app_common.h"

#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

namespace ribbons_app {

bool
SensorFacts::identityPose() const
{
  const Eigen::Quaterniond& q = orientation;
  return position.x() == 0.0 && position.y() == 0.0 && position.z() == 0.0 && q.x() == 0.0 &&
         q.y() == 0.0 && q.z() == 0.0 && (q.w() == 1.0 || q.w() == -1.0);
}

SensorFacts
sensorFacts(const LoadedCloud& cloud)
{
  SensorFacts s;
  s.known = true;
  s.width = cloud.fields.width;
  s.height = cloud.fields.height;
  s.position = cloud.sensor_origin.cast<double>() + cloud.origin;
  s.orientation = cloud.sensor_orientation.cast<double>();
  return s;
}

namespace {

/** The file's line split at `sep`, as PCL splits it (runs of separators count as one). */
std::vector<std::string>
split(const std::string& text, char sep)
{
  std::vector<std::string> parts(1);
  for (const char c : text) {
    if (c == sep) {
      if (!parts.back().empty())
        parts.emplace_back();
    }
    else
      parts.back() += c;
  }
  if (parts.size() > 1 && parts.back().empty())
    parts.pop_back();
  return parts;
}

/** `n` finite numbers separated by commas, or false. */
bool
numbers(const std::string& text, std::size_t n, double* out)
{
  const std::vector<std::string> parts = split(text, ',');
  if (parts.size() != n)
    return false;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string& t = parts[i];
    std::size_t b = t.find_first_not_of(" \t"), e = t.find_last_not_of(" \t\r");
    if (b == std::string::npos)
      return false;
    const std::string word = t.substr(b, e - b + 1);
    char* end = nullptr;
    errno = 0;
    out[i] = std::strtod(word.c_str(), &end);
    if (end != word.c_str() + word.size() || errno == ERANGE || !std::isfinite(out[i]))
      return false;
  }
  return true;
}

std::string
formatted(double v)
{
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v == 0.0 ? 0.0 : v); // -0 as 0
  return b;
}

} // namespace

CameraFile
readCameraFile(const std::string& path)
{
  struct stat st;
  if (::stat(path.c_str(), &st) != 0)
    throw Failure(missing_input, "cannot read --camera-file " + path + ": there is no such file.");
  if (!S_ISREG(st.st_mode))
    throw Failure(unreadable_input,
                  "cannot read --camera-file " + path + ": it is " + kindOfFile(st.st_mode) +
                    ", not a camera file.");
  const auto bad = [&](const std::string& what) {
    return Failure(unreadable_input,
                   "--camera-file " + path +
                     " is not a camera file (one line near,far/focal x,y,z/position x,y,z/"
                     "view-up x,y,z/view angle in radians/width,height/x,y, as pcl_viewer "
                     "saves): " +
                     what + ".");
  };
  // A camera file is one line: a few hundred bytes.
  if (st.st_size > 4096)
    throw bad("it is " + std::to_string(static_cast<long long>(st.st_size)) + " bytes long");
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw Failure(unreadable_input,
                  "cannot read --camera-file " + path + ": " + std::strerror(errno) + ".");
  std::string line, rest;
  while (std::getline(in, line) && line.find_first_not_of(" \t\r") == std::string::npos) {
  }
  while (std::getline(in, rest))
    if (rest.find_first_not_of(" \t\r") != std::string::npos)
      throw bad("it has more than one line");
  const std::vector<std::string> parts = split(line, '/');
  if (parts.size() != 7)
    throw bad(
      "it has " +
      std::to_string(line.find_first_not_of(" \t\r") == std::string::npos ? 0 : parts.size()) +
      " parts separated by '/', not 7");
  CameraFile f;
  double focal[3], eye[3], up[3], angle[1], size[2], pos[2];
  if (!numbers(parts[0], 2, f.clip))
    throw bad("its clipping range is not two numbers");
  if (!numbers(parts[1], 3, focal))
    throw bad("its focal point is not three numbers");
  if (!numbers(parts[2], 3, eye))
    throw bad("its position is not three numbers");
  if (!numbers(parts[3], 3, up))
    throw bad("its view-up is not three numbers");
  if (!numbers(parts[4], 1, angle))
    throw bad("its view angle is not a number");
  if (!numbers(parts[5], 2, size))
    throw bad("its window size is not two numbers");
  if (!numbers(parts[6], 2, pos))
    throw bad("its window position is not two numbers");
  f.focal = Eigen::Vector3d(focal[0], focal[1], focal[2]);
  f.eye = Eigen::Vector3d(eye[0], eye[1], eye[2]);
  f.up = Eigen::Vector3d(up[0], up[1], up[2]);
  f.view_angle_rad = angle[0];
  const Eigen::Vector3d dir = f.focal - f.eye;
  if (!(dir.norm() > 0.0))
    throw bad("its position is its focal point");
  if (!(f.up.cross(dir).norm() > 1e-6 * f.up.norm() * dir.norm()))
    throw bad("its view-up is zero or along the view");
  if (!(f.view_angle_rad > 0.0 && f.view_angle_rad < M_PI))
    throw bad("its view angle " + number(f.view_angle_rad) + " is not between 0 and pi radians");
  const auto whole = [](double v) {
    return v == std::floor(v) && std::abs(v) <= std::numeric_limits<int>::max();
  };
  if (!whole(size[0]) || !whole(size[1]) || size[0] < 0 || size[1] < 0 || !whole(pos[0]) ||
      !whole(pos[1]))
    throw bad("its window size or position is not whole numbers");
  f.width = static_cast<int>(size[0]);
  f.height = static_cast<int>(size[1]);
  f.x = static_cast<int>(pos[0]);
  f.y = static_cast<int>(pos[1]);
  return f;
}

std::string
cameraFileText(const CameraFile& f)
{
  const auto triple = [](const Eigen::Vector3d& v) {
    return formatted(v.x()) + "," + formatted(v.y()) + "," + formatted(v.z());
  };
  return formatted(f.clip[0]) + "," + formatted(f.clip[1]) + "/" + triple(f.focal) + "/" +
         triple(f.eye) + "/" + triple(f.up) + "/" + formatted(f.view_angle_rad) + "/" +
         std::to_string(f.width) + "," + std::to_string(f.height) + "/" + std::to_string(f.x) +
         "," + std::to_string(f.y) + "\n";
}

CameraChoice
chooseCamera(const CameraOptions& o)
{
  if (o.file)
    return { "file", o.file_path };
  if (!o.camera.empty())
    return { o.camera, "--camera " + o.camera };
  if (o.azimuth != 0.f || o.elevation != 0.f || o.distance > 0.f)
    return { "fit", "--azimuth, --elevation or --distance" };
  const SensorFacts& s = o.sensor;
  if (!s.known)
    return { "fit", "a ribbons file: no sensor" };
  if (s.organized())
    return { "sensor",
             "organized " + std::to_string(s.width) + "x" + std::to_string(s.height) + " cloud" };
  if (!s.identityPose())
    return { "sensor", "its VIEWPOINT is not identity" };
  return { "fit", "unorganized cloud, VIEWPOINT identity" };
}

void
DepthSpan::add(const pcl_ribbons::Camera& camera, const Eigen::Vector3f& p)
{
  const Eigen::Vector3f dir = (camera.focal - camera.eye).normalized();
  const float d = (p - camera.eye).dot(dir);
  if (d > 0.f) {
    near = std::min(near, d);
    far = std::max(far, d);
  }
}

CameraFile
cameraFileOf(const pcl_ribbons::Camera& camera,
             const pcl_ribbons::RibbonGraph& graph,
             const CameraOptions& o,
             int width,
             int height,
             int x,
             int y)
{
  DepthSpan span;
  for (std::size_t i = 0; i < graph.size(); ++i)
    if (graph.valid[i])
      span.add(camera, graph.xyz[i]);
  return cameraFileOf(camera, span, o, width, height, x, y);
}

CameraFile
cameraFileOf(const pcl_ribbons::Camera& camera,
             const DepthSpan& span,
             const CameraOptions& o,
             int width,
             int height,
             int x,
             int y)
{
  CameraFile f;
  // The graph's coordinates are the input's less the origin; pcl_viewer's are the input's moved
  // by the sensor's pose. With neither, the floats as they are (so that they read back the same).
  const bool moved = o.origin != Eigen::Vector3d::Zero() || !o.sensor.identityPose();
  const Eigen::Matrix3d r = o.sensor.orientation.normalized().toRotationMatrix();
  const auto place = [&](const Eigen::Vector3f& p) -> Eigen::Vector3d {
    const Eigen::Vector3d q = p.cast<double>();
    return moved ? Eigen::Vector3d(r * (q + o.origin) + o.sensor.position) : q;
  };
  f.eye = place(camera.eye);
  f.focal = place(camera.focal);
  f.up = moved ? Eigen::Vector3d(r * camera.up.cast<double>()) : camera.up.cast<double>();
  f.view_angle_rad = static_cast<double>(camera.view_angle_deg) * M_PI / 180.0;
  f.width = width;
  f.height = height;
  f.x = x;
  f.y = y;
  // The clipping range around the points in front of the eye (rigid moves keep depths).
  if (span.far > 0.f) {
    f.clip[1] = 1.1 * span.far;
    f.clip[0] = std::max(0.9 * span.near, 1e-3 * f.clip[1]);
  }
  return f;
}

/** The camera file's view in the graph's coordinates (cameraFileOf undone). */
pcl_ribbons::Camera
cameraOfFile(const CameraFile& f, const CameraOptions& o)
{
  const bool moved = o.origin != Eigen::Vector3d::Zero() || !o.sensor.identityPose();
  const Eigen::Matrix3d rt = o.sensor.orientation.normalized().toRotationMatrix().transpose();
  const auto place = [&](const Eigen::Vector3d& p) -> Eigen::Vector3f {
    return (moved ? Eigen::Vector3d(rt * (p - o.sensor.position) - o.origin) : p).cast<float>();
  };
  pcl_ribbons::Camera c;
  c.eye = place(f.eye);
  c.focal = place(f.focal);
  Eigen::Vector3d up = moved ? Eigen::Vector3d(rt * f.up) : f.up;
  if (std::abs(up.norm() - 1.0) > 1e-6) // pcl_viewer's (ours are unit already, kept to the bit)
    up.normalize();
  c.up = up.cast<float>();
  c.view_angle_deg = static_cast<float>(f.view_angle_rad * 180.0 / M_PI);
  return c;
}

} // namespace ribbons_app
