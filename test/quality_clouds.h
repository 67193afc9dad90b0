// The clouds on which ribbon quality is measured: a jittered grid, a tube sampled with 4:1
// density variation, a partial single-view scan (the linker issue), and the samplings users bring
// (the ribbon length issue): points at random on a mesh's faces, a Poisson-disk resampling and a
// single-view scan with range noise about the point spacing. Shared by the quality floor tests
// and the benchmark's table.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <pcl/PolygonMesh.h>
#include <pcl/conversions.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "ray_triangle.h"

namespace quality_clouds {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

/** n x n grid of spacing 1 in z = 0, each point moved by up to +-jitter in x and y. */
inline Cloud::Ptr
jitteredGrid(int n = 140, float jitter = 0.25f, unsigned seed = 5)
{
  auto cloud = pcl::make_shared<Cloud>();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-jitter, jitter);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      cloud->push_back(pcl::PointXYZ(i + u(rng), j + u(rng), 0.f));
  std::shuffle(cloud->begin(), cloud->end(), rng);
  return cloud;
}

/** Tube of radius 1 and length 12 along z whose density grows 4:1 from one end to the other. */
inline Cloud::Ptr
nonUniformTube(int n = 20000, unsigned seed = 6)
{
  auto cloud = pcl::make_shared<Cloud>();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  const float length = 12.f;
  for (int i = 0; i < n; ++i) {
    // Density proportional to 1 + 3 t on t in [0, 1]: invert its cumulative t + 1.5 t^2.
    const float c = unit(rng) * 2.5f;
    const float t = (-1.f + std::sqrt(1.f + 6.f * c)) / 3.f;
    const float a = unit(rng) * 2.f * static_cast<float>(M_PI);
    cloud->push_back(pcl::PointXYZ(std::cos(a), std::sin(a), t * length));
  }
  return cloud;
}

/**
 * A range scan of a triangle mesh seen from +z: an orthographic z-buffer of size x size over the
 * mesh's x-y extent, one point per covered pixel at the nearest surface, plus depth noise. With
 * `row_step` > 1 only every row_step-th pixel row is kept: scan lines row_step times farther apart
 * than the points along them, as a laser line scanner or a spinning LiDAR's rings give. With a
 * `view`, the mesh is seen turned by it (the scan is of view * mesh) and the points are turned
 * back.
 */
inline Cloud::Ptr
singleViewScan(const std::string& mesh_path,
               int size = 260,
               float noise = 2e-4f,
               unsigned seed = 7,
               int row_step = 1,
               const Eigen::Matrix3f* view = nullptr)
{
  pcl::PolygonMesh mesh;
  pcl::io::loadPLYFile(mesh_path, mesh);
  Cloud v;
  pcl::fromPCLPointCloud2(mesh.cloud, v);
  if (view)
    for (auto& p : v)
      p.getVector3fMap() = *view * p.getVector3fMap();
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& p : v) {
    lo = lo.cwiseMin(p.getVector3fMap());
    hi = hi.cwiseMax(p.getVector3fMap());
  }
  const float pixel = std::max(hi.x() - lo.x(), hi.y() - lo.y()) / static_cast<float>(size);
  std::vector<float> depth(static_cast<std::size_t>(size) * size,
                           -std::numeric_limits<float>::infinity());
  for (const auto& poly : mesh.polygons) {
    if (poly.vertices.size() != 3)
      continue;
    Eigen::Vector3f t[3];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f p = v[poly.vertices[k]].getVector3fMap();
      t[k] = Eigen::Vector3f((p.x() - lo.x()) / pixel, (p.y() - lo.y()) / pixel, p.z());
    }
    const float area =
      (t[1].x() - t[0].x()) * (t[2].y() - t[0].y()) - (t[2].x() - t[0].x()) * (t[1].y() - t[0].y());
    if (std::abs(area) < 1e-12f)
      continue;
    const int x0 =
      std::max(0, static_cast<int>(std::floor(std::min({ t[0].x(), t[1].x(), t[2].x() }))));
    const int x1 =
      std::min(size - 1, static_cast<int>(std::ceil(std::max({ t[0].x(), t[1].x(), t[2].x() }))));
    const int y0 =
      std::max(0, static_cast<int>(std::floor(std::min({ t[0].y(), t[1].y(), t[2].y() }))));
    const int y1 =
      std::min(size - 1, static_cast<int>(std::ceil(std::max({ t[0].y(), t[1].y(), t[2].y() }))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const float px = x + 0.5f, py = y + 0.5f;
        const float w0 =
          ((t[1].x() - px) * (t[2].y() - py) - (t[2].x() - px) * (t[1].y() - py)) / area;
        const float w1 =
          ((t[2].x() - px) * (t[0].y() - py) - (t[0].x() - px) * (t[2].y() - py)) / area;
        const float w2 = 1.f - w0 - w1;
        if (w0 < 0.f || w1 < 0.f || w2 < 0.f)
          continue;
        float& d = depth[static_cast<std::size_t>(y) * size + x];
        d = std::max(d, w0 * t[0].z() + w1 * t[1].z() + w2 * t[2].z());
      }
  }
  auto cloud = pcl::make_shared<Cloud>();
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, noise);
  for (int y = 0; y < size; y += row_step)
    for (int x = 0; x < size; ++x) {
      const float d = depth[static_cast<std::size_t>(y) * size + x];
      if (std::isfinite(d))
        cloud->push_back(
          pcl::PointXYZ(lo.x() + (x + 0.5f) * pixel, lo.y() + (y + 0.5f) * pixel, d + g(rng)));
    }
  if (view)
    for (auto& p : *cloud)
      p.getVector3fMap() = view->transpose() * p.getVector3fMap();
  std::shuffle(cloud->begin(), cloud->end(), rng);
  return cloud;
}

/** The triangles of a mesh file and their cumulative areas. */
struct Triangles
{
  std::vector<std::array<Eigen::Vector3f, 3>> tris;
  std::vector<double> cumulative;
  double area() const { return cumulative.empty() ? 0.0 : cumulative.back(); }
};

inline Triangles
loadTriangles(const std::string& path)
{
  pcl::PolygonMesh mesh;
  Triangles t;
  if (pcl::io::loadPLYFile(path, mesh) < 0)
    return t;
  Cloud v;
  pcl::fromPCLPointCloud2(mesh.cloud, v);
  double total = 0.0;
  for (const auto& poly : mesh.polygons) {
    if (poly.vertices.size() != 3)
      continue;
    const std::array<Eigen::Vector3f, 3> tri{ v[poly.vertices[0]].getVector3fMap(),
                                              v[poly.vertices[1]].getVector3fMap(),
                                              v[poly.vertices[2]].getVector3fMap() };
    total += 0.5 * (tri[1] - tri[0]).cross(tri[2] - tri[0]).norm();
    t.cumulative.push_back(total);
    t.tris.push_back(tri);
  }
  return t;
}

/**
 * bun_zipper (or another mesh) posed for kinectScan: scaled by 2 (its larger extent about 0.3 m),
 * turned 180 degrees about x (its up to the sensor's -y, its front towards the sensor) and its
 * bounding box centred at `distance` on the sensor's +z axis. The triangles are in the sensor's
 * frame: the truth for the scan.
 */
inline Triangles
kinectScanMesh(const std::string& mesh_path, float distance)
{
  Triangles t = loadTriangles(mesh_path);
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& tri : t.tris)
    for (const auto& p : tri) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  const Eigen::Vector3f centre = 0.5f * (lo + hi);
  const float scale = 2.f;
  for (auto& tri : t.tris)
    for (auto& p : tri) {
      const Eigen::Vector3f q = scale * (p - centre);
      p = Eigen::Vector3f(q.x(), -q.y(), -q.z() + distance);
    }
  return t;
}

/** The Kinect-like sensor of kinectScan: 640 x 480 pixels, focal length 525 px. */
struct KinectSensor
{
  int width = 640, height = 480;
  float f = 525.f, cx = 319.5f, cy = 239.5f;
  float baseline = 0.075f;  ///< m, for the disparity
  float disparity_step = 0.125f; ///< px
  double flying_share = 0.003;   ///< of the points, on depth edges
};

/**
 * The depth (along +z) of `tris` seen by `sensor` through each pixel's centre, by ray casting;
 * NaN where no triangle is hit. Row-major, top row first (+y down).
 */
inline std::vector<float>
rayCastDepth(const Triangles& tris, const KinectSensor& sensor = {})
{
  const int w = sensor.width, h = sensor.height;
  std::vector<float> depth(static_cast<std::size_t>(w) * h, std::numeric_limits<float>::infinity());
  for (const auto& tri : tris.tris) {
    if (tri[0].z() <= 0.f || tri[1].z() <= 0.f || tri[2].z() <= 0.f)
      continue;
    float u0 = 1e9f, u1 = -1e9f, v0 = 1e9f, v1 = -1e9f;
    for (const auto& p : tri) {
      const float u = sensor.cx + sensor.f * p.x() / p.z(), v = sensor.cy + sensor.f * p.y() / p.z();
      u0 = std::min(u0, u);
      u1 = std::max(u1, u);
      v0 = std::min(v0, v);
      v1 = std::max(v1, v);
    }
    const int ua = std::max(0, static_cast<int>(std::ceil(u0))),
              ub = std::min(w - 1, static_cast<int>(std::floor(u1)));
    const int va = std::max(0, static_cast<int>(std::ceil(v0))),
              vb = std::min(h - 1, static_cast<int>(std::floor(v1)));
    const Eigen::Vector3d a = tri[0].cast<double>(), e1 = (tri[1] - tri[0]).cast<double>(),
                          e2 = (tri[2] - tri[0]).cast<double>();
    for (int v = va; v <= vb; ++v)
      for (int u = ua; u <= ub; ++u) {
        // From the origin along the pixel's ray (z = 1): t is the depth.
        const Eigen::Vector3d d((u - sensor.cx) / sensor.f, (v - sensor.cy) / sensor.f, 1.0);
        double t = 0.0;
        if (!ray_triangle::hit(a, e1, e2, d, 1e-18, t))
          continue;
        float& z = depth[static_cast<std::size_t>(v) * w + u];
        if (t > 0.0 && t < z)
          z = static_cast<float>(t);
      }
  }
  for (auto& z : depth)
    if (!std::isfinite(z))
      z = std::numeric_limits<float>::quiet_NaN();
  return depth;
}

/**
 * A Kinect-like organized scan (640 x 480, f = 525 px) of a mesh posed by kinectScanMesh at
 * `distance`: ray-cast depth, axial noise sigma = 1.2 mm + 1.9 mm (z - 0.4 m)^2 (Nguyen, Izadi,
 * Lovell 2012), disparity quantised to 1/8 px with a 7.5 cm baseline, flying pixels (about 0.3%
 * of the points) on depth edges at depths between the two sides, NaN where nothing was hit.
 * Points in the sensor's frame (at the origin looking along +z, +y down), VIEWPOINT identity.
 */
inline Cloud::Ptr
kinectScan(const std::string& mesh_path, float distance, unsigned seed = 9)
{
  const KinectSensor s;
  std::vector<float> depth = rayCastDepth(kinectScanMesh(mesh_path, distance), s);
  const int w = s.width, h = s.height;
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  std::uniform_real_distribution<float> u01(0.f, 1.f);
  // Flying pixels: on a depth edge (a 4-neighbour farther by 5 cm or not hit), mixed depths.
  const float jump = 0.05f;
  std::vector<std::pair<std::size_t, float>> edge; // pixel and the far side's depth
  std::size_t valid = 0;
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * w + u;
      const float z = depth[i];
      if (!std::isfinite(z))
        continue;
      ++valid;
      float far = z;
      bool on_edge = false;
      const int du[4] = { 1, -1, 0, 0 }, dv[4] = { 0, 0, 1, -1 };
      for (int k = 0; k < 4; ++k) {
        const int uu = u + du[k], vv = v + dv[k];
        if (uu < 0 || vv < 0 || uu >= w || vv >= h)
          continue;
        const float zn = depth[static_cast<std::size_t>(vv) * w + uu];
        if (!std::isfinite(zn)) {
          on_edge = true;
          far = std::max(far, z + 0.3f);
        }
        else if (zn > z + jump) {
          on_edge = true;
          far = std::max(far, zn);
        }
      }
      if (on_edge)
        edge.emplace_back(i, far);
    }
  std::shuffle(edge.begin(), edge.end(), rng);
  const std::size_t flying =
    std::min(edge.size(), static_cast<std::size_t>(std::lround(s.flying_share * valid)));
  std::vector<float> measured = depth;
  for (std::size_t k = 0; k < flying; ++k) {
    const float z = depth[edge[k].first];
    measured[edge[k].first] = z + (0.1f + 0.8f * u01(rng)) * (edge[k].second - z);
  }
  auto cloud = pcl::make_shared<Cloud>(static_cast<std::uint32_t>(w), static_cast<std::uint32_t>(h));
  cloud->is_dense = false;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * w + u;
      float z = measured[i];
      pcl::PointXYZ& p = (*cloud)(static_cast<std::uint32_t>(u), static_cast<std::uint32_t>(v));
      if (!std::isfinite(z)) {
        p = pcl::PointXYZ(nan, nan, nan);
        continue;
      }
      const float sigma = 0.0012f + 0.0019f * (z - 0.4f) * (z - 0.4f);
      z += sigma * g(rng);
      const float disparity = s.f * s.baseline / z;
      const float quantised = std::round(disparity / s.disparity_step) * s.disparity_step;
      z = s.f * s.baseline / quantised;
      p = pcl::PointXYZ((u - s.cx) * z / s.f, (v - s.cy) * z / s.f, z);
    }
  return cloud;
}

/** n points uniform on a mesh's faces (area-weighted), in random order; empty if unreadable. */
inline Cloud::Ptr
randomResampling(const std::string& mesh_path, std::size_t n, unsigned seed = 8)
{
  const Triangles t = loadTriangles(mesh_path);
  auto cloud = pcl::make_shared<Cloud>();
  if (t.tris.empty())
    return cloud;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> area(0.0, t.area());
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  cloud->resize(n);
  for (auto& p : *cloud) {
    const auto f = std::lower_bound(t.cumulative.begin(), t.cumulative.end(), area(rng));
    const auto& tri = t.tris[std::min<std::size_t>(f - t.cumulative.begin(), t.tris.size() - 1)];
    float a = unit(rng), b = unit(rng);
    if (a + b > 1.f) {
      a = 1.f - a;
      b = 1.f - b;
    }
    p.getVector3fMap() = tri[0] + a * (tri[1] - tri[0]) + b * (tri[2] - tri[0]);
  }
  return cloud;
}

/**
 * A Poisson-disk resampling of a mesh's faces: dart throwing over `candidates` random samples,
 * each kept where no kept point lies within r, with r chosen for about n points. Random order.
 */
inline Cloud::Ptr
poissonDiskResampling(const std::string& mesh_path,
                      std::size_t n,
                      std::size_t candidates = 400000,
                      unsigned seed = 9)
{
  const Triangles t = loadTriangles(mesh_path);
  const auto dense = randomResampling(mesh_path, candidates, seed);
  auto cloud = pcl::make_shared<Cloud>();
  if (dense->empty())
    return cloud;
  // Random sequential adsorption jams near 0.55 of the area covered by disks of radius r / 2.
  const float r = static_cast<float>(std::sqrt(0.65 * t.area() / static_cast<double>(n)));
  auto key = [r](const Eigen::Vector3f& p, int dx, int dy, int dz) {
    const auto c = [r](float x, int d) {
      return static_cast<std::int64_t>(std::floor(x / r)) + d + (1 << 20);
    };
    return (c(p.x(), dx) << 42) | (c(p.y(), dy) << 21) | c(p.z(), dz);
  };
  std::unordered_map<std::int64_t, std::vector<Eigen::Vector3f>> grid;
  for (const auto& q : *dense) {
    const Eigen::Vector3f p = q.getVector3fMap();
    bool free = true;
    for (int dx = -1; dx <= 1 && free; ++dx)
      for (int dy = -1; dy <= 1 && free; ++dy)
        for (int dz = -1; dz <= 1 && free; ++dz) {
          const auto it = grid.find(key(p, dx, dy, dz));
          if (it == grid.end())
            continue;
          for (const auto& o : it->second)
            if ((o - p).squaredNorm() < r * r) {
              free = false;
              break;
            }
        }
    if (!free)
      continue;
    grid[key(p, 0, 0, 0)].push_back(p);
    cloud->push_back(q);
  }
  return cloud;
}

/** The pixel (point spacing) of singleViewScan at `size`: the mesh's larger x-y extent over it. */
inline float
scanPixel(const std::string& mesh_path, int size)
{
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& t : loadTriangles(mesh_path).tris)
    for (const auto& p : t) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  return std::max(hi.x() - lo.x(), hi.y() - lo.y()) / static_cast<float>(size);
}

/**
 * A single-view scan (singleViewScan) with range noise of about the point spacing (one pixel),
 * as a Kinect-class sensor gives at range.
 */
inline Cloud::Ptr
noisySingleViewScan(const std::string& mesh_path, int size = 260, unsigned seed = 7)
{
  return singleViewScan(mesh_path, size, scanPixel(mesh_path, size), seed);
}

/**
 * `views` single-view scans (singleViewScan, light noise) from azimuths evenly around y, merged
 * as overlapping scans are; each after the first moved by `offset` pixels (the scan's spacing) in
 * a random direction, as a registration left off by that much leaves them.
 */
inline Cloud::Ptr
misregisteredViews(const std::string& mesh_path, int views, float offset, unsigned seed = 11)
{
  const float pixel = scanPixel(mesh_path, 260);
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  auto all = pcl::make_shared<Cloud>();
  for (int i = 0; i < views; ++i) {
    const Eigen::Matrix3f turn =
      Eigen::AngleAxisf(static_cast<float>(2.0 * M_PI * i / views), Eigen::Vector3f::UnitY())
        .toRotationMatrix();
    const auto scan =
      singleViewScan(mesh_path, 260, 2e-4f, seed + static_cast<unsigned>(i), 1, &turn);
    Eigen::Vector3f t(g(rng), g(rng), g(rng));
    t = i == 0 ? Eigen::Vector3f::Zero() : Eigen::Vector3f(t.normalized() * offset * pixel);
    for (const auto& p : *scan)
      all->push_back(pcl::PointXYZ(p.x + t.x(), p.y + t.y(), p.z + t.z()));
  }
  return all;
}

/**
 * A single-view scan (singleViewScan, light noise) whose depths are rounded to steps of three
 * point spacings, as a Kinect-class sensor's disparity gives at range (PCL's
 * milk_cartoon_all_small_clorox.pcd: 508 distinct depths, steps of 11 mm at 2 m where the spacing
 * is about 4 mm). The surface becomes terraces.
 */
inline Cloud::Ptr
quantisedSingleViewScan(const std::string& mesh_path, int size = 260, unsigned seed = 7)
{
  const float step = 3.f * scanPixel(mesh_path, size);
  auto cloud = singleViewScan(mesh_path, size, 2e-4f, seed);
  for (auto& p : *cloud)
    p.z = std::round(p.z / step) * step;
  return cloud;
}

/**
 * `cloud` with `share` as many points again at random in its bounding box (dust, flying pixels, a
 * registration's left-overs), appended after its own.
 */
inline Cloud::Ptr
withStrays(const Cloud& cloud, double share, unsigned seed = 3)
{
  auto out = pcl::make_shared<Cloud>(cloud);
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& p : cloud) {
    lo = lo.cwiseMin(p.getVector3fMap());
    hi = hi.cwiseMax(p.getVector3fMap());
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  const auto n = static_cast<std::size_t>(share * static_cast<double>(cloud.size()));
  for (std::size_t i = 0; i < n; ++i)
    out->push_back(pcl::PointXYZ(lo.x() + unit(rng) * (hi.x() - lo.x()),
                                 lo.y() + unit(rng) * (hi.y() - lo.y()),
                                 lo.z() + unit(rng) * (hi.z() - lo.z())));
  return out;
}

/**
 * A line scan: scan lines six times farther apart than the points along them (520 points a line
 * across the bunny, light range noise of a third of that spacing; about 27,000 points).
 */
inline Cloud::Ptr
lineScan(const std::string& mesh_path, unsigned seed = 7)
{
  return singleViewScan(mesh_path, 520, 1e-4f, seed, 6);
}

} // namespace quality_clouds

#include <pcl_ribbons/ribbon_estimation.h>

#include "edit_params.h"
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>

namespace quality_clouds {

/** One way of making ribbons: the plain reading of the paper, or ours (the defaults). */
struct Method
{
  const char* name;
  pcl_ribbons::LinkParams link;
  pcl_ribbons::LinkerParams linker;
  int wide_k = pcl_ribbons::RibbonEstimation<pcl::PointXYZ>::default_wide_k;
};

/**
 * The paper as printed: smallest projection, candidates within H_p, one-sided links, Alg. 2
 * without detours.
 */
inline Method
plainMethod()
{
  Method m{ "plain", {}, {} };
  m.link.rule = pcl_ribbons::LinkRule::paper_projection;
  m.link.link_radius_factor = 1.0f;
  m.link.mutual_links = false;
  m.link.alignment_neighbours = 0;
  m.wide_k = 0;
  m.linker.reverse_link_detours = false;
  return m;
}

inline Method
defaultMethod()
{
  return { "ours", {}, {} };
}

/**
 * pcl_ribbons 0.2's defaults: 12 neighbours for everything, link reach 1.5 H_p, no lateral
 * weight, Alg. 1 along the links: what the wide neighbourhood adds.
 */
inline Method
narrowMethod()
{
  Method m{ "0.2: k 12 only", {}, {} };
  m.wide_k = 0;
  m.link.alignment_neighbours = 0;
  m.link.link_radius_factor = 1.5f;
  m.link.lateral_weight = 0.f;
  return m;
}

/** The defaults with the paper's one-sided links: what mutual links add. */
inline Method
oneSidedMethod()
{
  Method m{ "ours, one-sided links", {}, {} };
  m.link.mutual_links = false;
  return m;
}

/** Ribbon quality of a method on a cloud: u and v statistics averaged over four seeds. */
struct Quality
{
  double weighted_mean_length = 0.0;
  double turning_angle_deg = 0.0;
  double singleton_fraction = 0.0;
  double uv_abs_cos = 0.0; ///< meanUVAbsCos: 0 where u- and v-ribbons cross at right angles
};

inline Quality
measureOnce(const Cloud::ConstPtr& cloud, const Method& m, std::uint64_t seed, int k = 12)
{
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  est.setKSearch(k);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.rule = m.link.rule; });
  editParams(est, [&](pcl_ribbons::EstimationParams& p) {
    p.links.link_radius_factor = m.link.link_radius_factor;
  });
  editParams(
    est, [&](pcl_ribbons::EstimationParams& p) { p.links.lateral_weight = m.link.lateral_weight; });
  editParams(est,
             [&](pcl_ribbons::EstimationParams& p) { p.links.mutual_links = m.link.mutual_links; });
  editParams(est, [&](pcl_ribbons::EstimationParams& p) {
    p.links.alignment_neighbours = m.link.alignment_neighbours;
  });
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.wide_k = m.wide_k; });
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = seed; });
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  const auto graph = pcl_ribbons::makeRibbonGraph(*cloud, frames);
  Quality q;
  auto linker = m.linker;
  linker.seed = seed;
  pcl_ribbons::RibbonSet sets[2];
  for (const auto dir : { pcl_ribbons::RibbonDirection::u, pcl_ribbons::RibbonDirection::v }) {
    auto& set = sets[dir == pcl_ribbons::RibbonDirection::u ? 0 : 1];
    set = pcl_ribbons::linkRibbons(graph, dir, linker);
    const auto s = pcl_ribbons::computeRibbonStatistics(set, graph);
    q.weighted_mean_length += 0.5 * s.weighted_mean_length;
    q.turning_angle_deg += 0.5 * s.turning_angle_deg_mean;
    q.singleton_fraction += 0.5 * s.singleton_fraction;
  }
  q.uv_abs_cos = pcl_ribbons::meanUVAbsCos(sets[0], sets[1], graph);
  return q;
}

inline Quality
measure(const Cloud::ConstPtr& cloud, const Method& m, int k = 12)
{
  Quality mean;
  const std::uint64_t seeds[] = { 1, 2, 3, 4 };
  for (const auto seed : seeds) {
    const Quality q = measureOnce(cloud, m, seed, k);
    mean.weighted_mean_length += q.weighted_mean_length / 4;
    mean.turning_angle_deg += q.turning_angle_deg / 4;
    mean.singleton_fraction += q.singleton_fraction / 4;
    mean.uv_abs_cos += q.uv_abs_cos / 4;
  }
  return mean;
}

} // namespace quality_clouds
