// Synthetic and bundled clouds shared by the tests.
#pragma once

#include <cmath>
#include <cstring>
#include <random>
#include <string>

#include <pcl/PolygonMesh.h>
#include <pcl/conversions.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "edit_params.h"

namespace test_clouds {

/**
 * A cloud of x, y, z stored as double, width x height: point i is `at(i)` (an Eigen::Vector3d,
 * NaN for a row without a point).
 */
template<typename At>
pcl::PCLPointCloud2
doubleXyzCloud(std::uint32_t width, std::uint32_t height, At&& at)
{
  pcl::PCLPointCloud2 c;
  c.width = width;
  c.height = height;
  c.point_step = 24;
  c.row_step = c.point_step * c.width;
  for (int a = 0; a < 3; ++a) {
    pcl::PCLPointField f;
    f.name = std::string(1, "xyz"[a]);
    f.offset = static_cast<std::uint32_t>(8 * a);
    f.datatype = pcl::PCLPointField::FLOAT64;
    f.count = 1;
    c.fields.push_back(f);
  }
  c.data.resize(static_cast<std::size_t>(c.row_step) * c.height);
  for (std::size_t i = 0; i < static_cast<std::size_t>(width) * height; ++i) {
    const Eigen::Vector3d p = at(i);
    std::memcpy(c.data.data() + 24 * i, p.data(), 3 * sizeof(double));
  }
  return c;
}

inline std::string
dataPath(const std::string& name)
{
  return std::string(PCL_RIBBONS_TEST_DATA) + "/" + name;
}

/** nx * ny grid in the z = 0 plane, spacing sx along x and sy along y; point (i, j) is row j*nx+i.
 */
inline pcl::PointCloud<pcl::PointXYZ>::Ptr
grid(int nx, int ny, float sx, float sy, float jitter = 0.f, unsigned seed = 1)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-jitter, jitter);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i)
      cloud->push_back(pcl::PointXYZ(i * sx + u(rng) * sx, j * sy + u(rng) * sy, 0.f));
  return cloud;
}

/** n points uniformly at random on the sphere of radius r about c. */
inline pcl::PointCloud<pcl::PointXYZ>::Ptr
sphere(int n, float r, unsigned seed = 1, Eigen::Vector3f c = Eigen::Vector3f::Zero())
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3f d(g(rng), g(rng), g(rng));
    const Eigen::Vector3f p = c + r * d.normalized();
    cloud->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  }
  return cloud;
}

/** n points uniformly at random on the open cylinder of radius r, axis z, height h. */
inline pcl::PointCloud<pcl::PointXYZ>::Ptr
cylinder(int n, float r, float h, unsigned seed = 1)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> t(0.f, 2.f * float(M_PI));
  std::uniform_real_distribution<float> z(0.f, h);
  for (int i = 0; i < n; ++i) {
    const float a = t(rng);
    cloud->push_back(pcl::PointXYZ(r * std::cos(a), r * std::sin(a), z(rng)));
  }
  return cloud;
}

/** The bundled bun_zipper.ply: its vertices as a cloud, and its faces. */
struct BunnyMesh
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;
  pcl::PolygonMesh mesh;
};

inline BunnyMesh
bunnyMesh()
{
  BunnyMesh b;
  b.cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  pcl::io::loadPLYFile(dataPath("bun_zipper.ply"), b.mesh);
  pcl::fromPCLPointCloud2(b.mesh.cloud, *b.cloud);
  return b;
}

/** Area-weighted vertex normals of a triangle mesh (zero where a vertex has no face). */
inline std::vector<Eigen::Vector3f>
vertexNormals(const BunnyMesh& b)
{
  std::vector<Eigen::Vector3f> n(b.cloud->size(), Eigen::Vector3f::Zero());
  for (const auto& poly : b.mesh.polygons) {
    if (poly.vertices.size() != 3)
      continue;
    const Eigen::Vector3f p0 = (*b.cloud)[poly.vertices[0]].getVector3fMap();
    const Eigen::Vector3f p1 = (*b.cloud)[poly.vertices[1]].getVector3fMap();
    const Eigen::Vector3f p2 = (*b.cloud)[poly.vertices[2]].getVector3fMap();
    const Eigen::Vector3f fn = (p1 - p0).cross(p2 - p0); // length = 2 * area
    for (const auto v : poly.vertices)
      n[v] += fn;
  }
  return n;
}

} // namespace test_clouds
