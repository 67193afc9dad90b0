// Silhouettes of scans (issue 35 item 3): Kinect-like organized scans of bun_zipper's mesh
// (quality_clouds::kinectScan) drawn by pcd_to_ribbons with its defaults (the sensor's camera, and
// so contour lines), scored against the mesh's visible silhouette lines seen by the same camera,
// hidden lines removed by ray casting (mesh_truth::silhouetteTruthExact). Which lines a picture
// takes: contours from the sensor, fins otherwise, --contours and --fins to force one. The same
// scans hatched by default and by a light, against the mesh's tone from the same camera.
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <vtkCellArray.h>
#include <vtkCleanPolyData.h>
#include <vtkPoints.h>

#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/stroke_geometry.h>

#include "mesh_truth.h"
#include "quality_clouds.h"
#include "temp_dir.h"
#include "test_clouds.h"
#include "tool_run.h"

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
                          " -q --style silhouette --size 640x480 --png " + png +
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
  // The floor is 0.75; this one sits a little under the measured F1 (docs/benchmarks.md,
  // "Silhouettes").
  EXPECT_GE(s.f1, 0.8) << "precision " << s.precision << " recall " << s.recall;
}

TEST(ScanSilhouettes, AtOneMetreTheOutlineIsFound)
{
  const auto s = scanSilhouette(1.0f);
  // The floor is 0.6; this one sits a little under the measured F1 (docs/benchmarks.md,
  // "Silhouettes").
  EXPECT_GE(s.f1, 0.78) << "precision " << s.precision << " recall " << s.recall;
}

namespace {

const std::string kinect_scene = test_clouds::dataPath("milk_cartoon_all_small_clorox.pcd");

/** The stats' camera "silhouettes" of a silhouette SVG of `input` drawn with `args`, and the SVG. */
struct Lines
{
  int code = -1;
  std::string first_line, silhouettes, svg, err;
  int tiles = 0;
};

Lines
silhouettesOf(const std::string& input, const std::string& args)
{
  const TempDir dir;
  const std::string svg = dir.path("s.svg"), stats = dir.path("s.json");
  const std::string out = dir.path("out.txt"), err = dir.path("err.txt");
  const int status = std::system((std::string(PCD_TO_RIBBONS) + " " + input +
                                  " --style silhouette --size 320x240 " + args + " --svg " + svg +
                                  " --stats " + stats + " >" + out + " 2>" + err)
                                   .c_str());
  Lines l;
  l.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  l.err = fileText(err);
  const std::string printed = fileText(out);
  l.first_line = printed.substr(0, printed.find('\n'));
  l.svg = fileText(svg);
  l.tiles = tool_run::tilesIn(stats);
  const std::string j = fileText(stats);
  const std::size_t at = j.find("\"silhouettes\": \"");
  if (at != std::string::npos)
    l.silhouettes = j.substr(at + 16, j.find('"', at + 16) - at - 16);
  return l;
}

} // namespace

TEST(ScanSilhouettes, FromItsSensorAScanTakesContourLinesByDefault)
{
  const Lines byDefault = silhouettesOf(kinect_scene, "");
  ASSERT_EQ(byDefault.code, 0) << byDefault.err;
  EXPECT_EQ(byDefault.first_line,
            "camera: sensor (organized 640x480 cloud), silhouettes as contour lines");
  EXPECT_EQ(byDefault.silhouettes, "contours");
  const Lines asked = silhouettesOf(kinect_scene, "--contours");
  EXPECT_EQ(asked.svg, byDefault.svg);
  // --fins forces the paper's fins, and they are another picture.
  const Lines fins = silhouettesOf(kinect_scene, "--fins");
  ASSERT_EQ(fins.code, 0) << fins.err;
  EXPECT_EQ(fins.silhouettes, "fins");
  EXPECT_EQ(fins.first_line, "camera: sensor (organized 640x480 cloud), silhouettes as fins");
  EXPECT_NE(fins.svg, byDefault.svg);
}

TEST(ScanSilhouettes, AFittedCameraTakesFinsByDefault)
{
  const Lines fitted = silhouettesOf(kinect_scene, "--camera fit");
  ASSERT_EQ(fitted.code, 0) << fitted.err;
  EXPECT_EQ(fitted.silhouettes, "fins");
  EXPECT_EQ(fitted.svg, silhouettesOf(kinect_scene, "--camera fit --fins").svg);
  const Lines cloud = silhouettesOf(test_clouds::dataPath("bunny.pcd"), "");
  ASSERT_EQ(cloud.code, 0) << cloud.err;
  EXPECT_EQ(cloud.first_line,
            "camera: fit (unorganized cloud, VIEWPOINT identity), silhouettes as fins");
  EXPECT_EQ(silhouettesOf(test_clouds::dataPath("bunny.pcd"), "--contours").silhouettes,
            "contours");
}

TEST(ScanSilhouettes, TilesTakeTheLinesOfOnePiece)
{
  const Lines tiled = silhouettesOf(kinect_scene, "--tile-size 0.3");
  ASSERT_EQ(tiled.code, 0) << tiled.err;
  EXPECT_GT(tiled.tiles, 1);
  EXPECT_EQ(tiled.silhouettes, "contours");
  EXPECT_EQ(silhouettesOf(kinect_scene, "--tile-size 0.3 --fins").silhouettes, "fins");
}

TEST(ScanSilhouettes, ContoursAndFinsAtOnceAreRefused)
{
  const Lines both = silhouettesOf(kinect_scene, "--contours --fins");
  EXPECT_EQ(both.code, 2);
  EXPECT_NE(both.err.find("--fins"), std::string::npos) << both.err;
  EXPECT_TRUE(both.svg.empty());
}

namespace {

/** Triangles as a VTK mesh, their shared corners merged (smooth normals for mesh_truth). */
vtkSmartPointer<vtkPolyData>
polyDataOf(const std::vector<std::array<Eigen::Vector3f, 3>>& tris)
{
  vtkNew<vtkPoints> points;
  vtkNew<vtkCellArray> cells;
  for (const auto& t : tris) {
    vtkIdType ids[3];
    for (int c = 0; c < 3; ++c)
      ids[c] = points->InsertNextPoint(t[c].x(), t[c].y(), t[c].z());
    cells->InsertNextCell(3, ids);
  }
  vtkNew<vtkPolyData> soup;
  soup->SetPoints(points);
  soup->SetPolys(cells);
  vtkNew<vtkCleanPolyData> clean;
  clean->SetInputData(soup);
  clean->PointMergingOn();
  clean->SetTolerance(0.0);
  clean->Update();
  return clean->GetOutput();
}

/**
 * The tone correlation of the tool's default hatching (`flags` added) of a Kinect-like scan at
 * `distance` with the mesh's 1 - |n.v| (or its light's) seen by the same camera.
 */
double
scanTone(float distance, const std::string& flags = "", float light_az = 0.f, float light_el = 0.f)
{
  const TempDir dir;
  const std::string pcd = dir.path("scan.pcd"), png = dir.path("scan.png"),
                    cam = dir.path("scan.cam");
  EXPECT_EQ(pcl::io::savePCDFileBinary(pcd, *quality_clouds::kinectScan(bunny_mesh, distance)), 0);
  const std::string cmd = std::string(PCD_TO_RIBBONS) + " " + pcd + " -q --size 640x480 " + flags +
                          " --png " + png + " --save-camera " + cam + " >" +
                          dir.path("out.txt") + " 2>&1";
  const int status = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << fileText(dir.path("out.txt"));
  pcl_ribbons::Camera camera;
  EXPECT_TRUE(readCamera(cam, camera)) << fileText(cam);
  const auto mesh = polyDataOf(quality_clouds::kinectScanMesh(bunny_mesh, distance).tris);
  const auto tone = mesh_truth::toneTruth(mesh, camera, 640, 480, light_az, light_el);
  return mesh_truth::toneCorrelation(mesh_truth::inkOfPNG(png), tone);
}

} // namespace

// Default-flag hatching of the Kinect-like scans (from the sensor, as the tool chooses), and lit by
// --light 40,30, against the mesh's tone seen by the same camera. The figures are in
// docs/benchmarks.md ("Silhouettes"); the floors sit a little under them.

TEST(ScanHatching, AtSixtyCentimetresItHasTheSurfacesTone)
{
  EXPECT_GE(scanTone(0.6f), 0.8);
  EXPECT_GE(scanTone(0.6f, "--light 40,30", 40.f, 30.f), 0.85);
}

TEST(ScanHatching, AtOneMetreItHasTheSurfacesTone)
{
  EXPECT_GE(scanTone(1.0f), 0.78);
  EXPECT_GE(scanTone(1.0f, "--light 40,30", 40.f, 30.f), 0.83);
}
