// Silhouettes of scans (issue 35 item 3): Kinect-like organized scans of bun_zipper's mesh
// (quality_clouds::kinectScan) drawn by pcd_to_ribbons with its defaults (the sensor's camera),
// scored against the mesh's visible silhouette lines seen by the same camera, hidden lines
// removed by ray casting (mesh_truth::silhouetteTruthExact).
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/stroke_geometry.h>

#include "mesh_truth.h"
#include "quality_clouds.h"
#include "temp_dir.h"
#include "test_clouds.h"

namespace {

const std::string bunny_mesh = test_clouds::dataPath("bun_zipper.ply");

std::string
fileText(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/** The camera of a camera file in pcl_viewer's format (the scan's VIEWPOINT is identity). */
bool
readCamera(const std::string& path, pcl_ribbons::Camera& c)
{
  std::string line = fileText(path);
  std::replace(line.begin(), line.end(), '/', ' ');
  std::replace(line.begin(), line.end(), ',', ' ');
  std::istringstream in(line);
  std::vector<double> v((std::istream_iterator<double>(in)), std::istream_iterator<double>());
  if (v.size() != 16u)
    return false;
  c.focal = Eigen::Vector3d(v[2], v[3], v[4]).cast<float>();
  c.eye = Eigen::Vector3d(v[5], v[6], v[7]).cast<float>();
  c.up = Eigen::Vector3d(v[8], v[9], v[10]).cast<float>();
  c.view_angle_deg = static_cast<float>(v[11] * 180.0 / M_PI);
  return true;
}

/** Silhouette F1 (within 3 px) of the tool's picture of a Kinect-like scan at `distance`. */
mesh_truth::LineScore
scanSilhouette(float distance)
{
  const TempDir dir;
  const std::string pcd = dir.path("scan.pcd"), png = dir.path("scan.png"),
                    cam = dir.path("scan.cam");
  const auto cloud = quality_clouds::kinectScan(bunny_mesh, distance);
  EXPECT_EQ(cloud->width, 640u);
  EXPECT_EQ(cloud->height, 480u);
  EXPECT_EQ(pcl::io::savePCDFileBinary(pcd, *cloud), 0);
  const std::string cmd = std::string(PCD_TO_RIBBONS) + " " + pcd +
                          " -q --style silhouette --contours --size 640x480 --png " + png +
                          " --save-camera " + cam + " >" + dir.path("out.txt") + " 2>&1";
  const int status = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << fileText(dir.path("out.txt"));
  pcl_ribbons::Camera camera;
  EXPECT_TRUE(readCamera(cam, camera)) << fileText(cam);
  const auto mesh = quality_clouds::kinectScanMesh(bunny_mesh, distance);
  const auto truth = mesh_truth::silhouetteTruthExact(mesh.tris, camera, 640, 480);
  const auto ink = mesh_truth::inkOfPNG(png);
  EXPECT_EQ(ink.width, 640);
  EXPECT_EQ(ink.height, 480);
  EXPECT_GT(truth.count(), 300u);
  if (const char* keep = std::getenv("PCL_RIBBONS_KEEP_PICTURES")) {
    const std::string stem = std::string(keep) + "/kinect_" + std::to_string(distance);
    mesh_truth::savePGM(truth, stem + "_truth.pgm");
    mesh_truth::savePGM(ink, stem + "_ink.pgm");
    std::ofstream(stem + ".pcd", std::ios::binary) << fileText(pcd);
  }
  if (ink.width != 640 || ink.height != 480)
    return {};
  return mesh_truth::scoreLines(ink, truth, 3);
}

} // namespace

TEST(ScanSilhouettes, TheKinectLikeScanIsOrganizedWithNoiseAndHoles)
{
  const auto cloud = quality_clouds::kinectScan(bunny_mesh, 0.6f);
  ASSERT_EQ(cloud->width, 640u);
  ASSERT_EQ(cloud->height, 480u);
  EXPECT_FALSE(cloud->is_dense);
  EXPECT_EQ(cloud->sensor_orientation_.w(), 1.f);
  std::size_t valid = 0;
  float lo = 1e9f, hi = 0.f;
  for (const auto& p : *cloud)
    if (std::isfinite(p.z)) {
      ++valid;
      lo = std::min(lo, p.z);
      hi = std::max(hi, p.z);
    }
  // The bunny fills a good part of the view, the rest is NaN.
  EXPECT_GT(valid, 640u * 480u / 8);
  EXPECT_LT(valid, 640u * 480u * 3 / 4);
  EXPECT_GT(lo, 0.3f);
  EXPECT_LT(hi, 1.2f);
}

TEST(ScanSilhouettes, AtSixtyCentimetresTheOutlineIsFound)
{
  const auto s = scanSilhouette(0.6f);
  // The floor is 0.75. Measured with contour lines: P 0.74 R 0.95 F1 0.84 (fins: F1 0.31,
  // docs/benchmarks.md).
  EXPECT_GE(s.f1, 0.8) << "precision " << s.precision << " recall " << s.recall;
}

TEST(ScanSilhouettes, AtOneMetreTheOutlineIsFound)
{
  const auto s = scanSilhouette(1.0f);
  // The floor is 0.6. Measured with contour lines: P 0.80 R 0.88 F1 0.83 (fins: F1 0.48,
  // docs/benchmarks.md).
  EXPECT_GE(s.f1, 0.78) << "precision " << s.precision << " recall " << s.recall;
}
