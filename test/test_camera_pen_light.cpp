// Scans as sensors give them (issue 35): the sensor's camera by default for an organized cloud or
// one with a VIEWPOINT, camera files in pcl_viewer's format, one pen for sparse and dense clouds,
// and hatching by a light.
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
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
#include "pipeline.h"
#include "quality_clouds.h"
#include "temp_dir.h"
#include "test_clouds.h"

namespace {

const std::string bunny_mesh = test_clouds::dataPath("bun_zipper.ply");
const std::string table_scene = test_clouds::dataPath("table_scene_mug_stereo_textured.pcd");

struct ToolRun
{
  int code;
  std::string out, err;
};

std::string
fileText(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

bool
exists(const std::string& path)
{
  return std::ifstream(path).good();
}

/** A tool (its path and arguments, a shell string) run: exit code, stdout and stderr. */
ToolRun
run(const std::string& cmd)
{
  const TempDir scratch;
  const std::string out = scratch.path("out.txt"), err = scratch.path("err.txt");
  const int status = std::system((cmd + " >" + out + " 2>" + err).c_str());
  return { WIFEXITED(status) ? WEXITSTATUS(status) : -1, fileText(out), fileText(err) };
}

ToolRun
tool(const std::string& args)
{
  return run(std::string(PCD_TO_RIBBONS) + " " + args);
}

std::string
firstLine(const std::string& text)
{
  return text.substr(0, text.find('\n'));
}

/** bunny.pcd's points moved 0.5 along +z (in front of a sensor at the origin), with a pose. */
std::string
bunnyWithPose(const TempDir& dir, const Eigen::Quaternionf& orientation)
{
  pcl::PointCloud<pcl::PointXYZ> cloud;
  EXPECT_EQ(pcl::io::loadPCDFile(test_clouds::dataPath("bunny.pcd"), cloud), 0);
  for (auto& p : cloud)
    p.z += 0.5f;
  cloud.sensor_orientation_ = orientation;
  const std::string path = dir.path("posed_bunny.pcd");
  EXPECT_EQ(pcl::io::savePCDFileBinary(path, cloud), 0);
  return path;
}

} // namespace

// 1. The default camera.

TEST(DefaultCamera, AnOrganizedCloudIsDrawnFromItsSensor)
{
  const TempDir dir;
  const std::string byDefault = dir.path("default.png"), sensor = dir.path("sensor.png"),
                    fit = dir.path("fit.png");
  const ToolRun r = tool(table_scene + " --png " + byDefault);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(firstLine(r.out), "camera: sensor (organized 640x480 cloud)");
  ASSERT_EQ(tool(table_scene + " -q --camera sensor --png " + sensor).code, 0);
  ASSERT_EQ(tool(table_scene + " -q --camera fit --png " + fit).code, 0);
  EXPECT_EQ(fileText(byDefault), fileText(sensor));
  EXPECT_NE(fileText(byDefault), fileText(fit));
}

TEST(DefaultCamera, AnUnorganizedCloudWithAnIdentityViewpointIsFitted)
{
  const TempDir dir;
  const std::string byDefault = dir.path("default.svg"), fit = dir.path("fit.svg");
  const ToolRun r = tool(bunny_mesh + " --svg " + byDefault);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(firstLine(r.out), "camera: fit (unorganized cloud, VIEWPOINT identity)");
  ASSERT_EQ(tool(bunny_mesh + " -q --camera fit --svg " + fit).code, 0);
  EXPECT_EQ(fileText(byDefault), fileText(fit));
}

TEST(DefaultCamera, AViewpointOtherThanIdentityMeansTheSensor)
{
  const TempDir dir;
  const std::string input =
    bunnyWithPose(dir, Eigen::Quaternionf(Eigen::AngleAxisf(0.5f, Eigen::Vector3f::UnitY())));
  const std::string byDefault = dir.path("default.svg"), sensor = dir.path("sensor.svg");
  const ToolRun r = tool(input + " --svg " + byDefault);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(firstLine(r.out), "camera: sensor (its VIEWPOINT is not identity)");
  ASSERT_EQ(tool(input + " -q --camera sensor --svg " + sensor).code, 0);
  EXPECT_EQ(fileText(byDefault), fileText(sensor));
  // --camera forces a camera, and the first line says so.
  EXPECT_EQ(firstLine(tool(input + " --camera fit --svg " + sensor).out),
            "camera: fit (--camera fit)");
}

TEST(DefaultCamera, TheViewerSaysWhichCamera)
{
  const TempDir dir;
  const ToolRun r = run(std::string(RIBBONS_VIEWER) + " " + table_scene + " --size 160x120 --exit");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(firstLine(r.out), "camera: sensor (organized 640x480 cloud)");
}

// 2. The camera as data.

TEST(CameraFile, ASavedCameraDrawsTheSameViewByteForByte)
{
  const TempDir dir;
  for (const std::string& args :
       { bunny_mesh + " --azimuth 40 --elevation 15 --size 640x480", table_scene }) {
    const std::string first = dir.path("first.png"), again = dir.path("again.png"),
                      cam = dir.path("view.cam"), cam_again = dir.path("again.cam");
    ASSERT_EQ(tool(args + " -q --png " + first + " --save-camera " + cam).code, 0) << args;
    const std::string input = args.substr(0, args.find(' '));
    const ToolRun r = tool(input + " --png " + again + " --save-camera " + cam_again +
                       " --camera-file " + cam); // the file's window size: no --size
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(firstLine(r.out), "camera: file (" + cam + ")");
    EXPECT_EQ(fileText(first), fileText(again)) << args;
    EXPECT_EQ(fileText(cam), fileText(cam_again)) << args;
  }
}

TEST(CameraFile, ItIsPclViewersFormatInPclViewersCoordinates)
{
  // The table scene's VIEWPOINT turns it half a turn about x, as pcl_viewer draws it: seen from
  // its sensor (at the origin, looking along the points' +z with their -y up), in pcl_viewer's
  // coordinates the camera looks along -z with +y up.
  const TempDir dir;
  const std::string cam = dir.path("table.cam");
  ASSERT_EQ(tool(table_scene + " -q --svg " + dir.path("t.svg") + " --save-camera " + cam).code,
            0);
  std::string line = fileText(cam);
  ASSERT_FALSE(line.empty());
  EXPECT_EQ(line.back(), '\n');
  std::replace(line.begin(), line.end(), '/', ' ');
  std::replace(line.begin(), line.end(), ',', ' ');
  std::istringstream in(line);
  std::vector<double> v((std::istream_iterator<double>(in)), std::istream_iterator<double>());
  ASSERT_EQ(v.size(), 16u) << fileText(cam); // 2 + 3 + 3 + 3 + 1 + 2 + 2
  EXPECT_GT(v[0], 0.0);
  EXPECT_GT(v[1], v[0]);
  const Eigen::Vector3d focal(v[2], v[3], v[4]), eye(v[5], v[6], v[7]), up(v[8], v[9], v[10]);
  EXPECT_NEAR(eye.norm(), 0.0, 1e-9);
  EXPECT_GT((focal - eye).normalized().dot(-Eigen::Vector3d::UnitZ()), 0.999);
  EXPECT_GT(up.dot(Eigen::Vector3d::UnitY()), 0.999);
  EXPECT_GT(v[11], 0.0);
  EXPECT_LT(v[11], M_PI);
  EXPECT_EQ(v[12], 800.0);
  EXPECT_EQ(v[13], 800.0);
}

TEST(CameraFile, PclViewersOwnFileIsRead)
{
  // As pcl_viewer writes it (6 significant digits): the same view within rounding.
  const TempDir dir;
  const std::string exact = dir.path("exact.png"), rounded = dir.path("rounded.png"),
                    cam = dir.path("exact.cam"), pcl_cam = dir.path("pcl.cam");
  ASSERT_EQ(tool(bunny_mesh + " -q --azimuth -30 --png " + exact + " --save-camera " + cam).code,
            0);
  std::string line = fileText(cam);
  std::ostringstream six;
  std::string number;
  for (const char c : line) {
    if (c == ',' || c == '/' || c == '\n') {
      six << std::stod(number) << c; // the stream's default precision, as PCL's writer
      number.clear();
    }
    else
      number += c;
  }
  std::ofstream(pcl_cam) << six.str();
  ASSERT_NE(six.str(), line);
  ASSERT_EQ(tool(bunny_mesh + " -q --png " + rounded + " --camera-file " + pcl_cam).code, 0);
  EXPECT_GE(mesh_truth::iou(mesh_truth::inkOfPNG(exact), mesh_truth::inkOfPNG(rounded), 1), 0.95);
}

TEST(CameraFile, ABadCameraFileIsOneSentenceAndNothingIsWritten)
{
  const TempDir dir;
  struct Case
  {
    const char* name;
    const char* text; // nullptr: no such file
    int code;
  };
  for (const Case& c : { Case{ "missing.cam", nullptr, 3 },
                         Case{ "garbage.cam", "not a camera\n", 4 },
                         Case{ "six.cam", "0.1,10/0,0,0/0,0,1/0,1,0/0.5/800,800\n", 4 },
                         Case{ "nan.cam", "0.1,10/0,0,nan/0,0,1/0,1,0/0.5/800,800/0,0\n", 4 },
                         Case{ "same.cam", "0.1,10/0,0,0/0,0,0/0,1,0/0.5/800,800/0,0\n", 4 },
                         Case{ "up.cam", "0.1,10/0,0,0/0,0,1/0,0,2/0.5/800,800/0,0\n", 4 },
                         Case{ "angle.cam", "0.1,10/0,0,0/0,0,1/0,1,0/4/800,800/0,0\n", 4 },
                         Case{ "two.cam",
                               "0.1,10/0,0,0/0,0,1/0,1,0/0.5/800,800/0,0\n"
                               "0.1,10/0,0,0/0,0,1/0,1,0/0.5/800,800/0,0\n",
                               4 } }) {
    const std::string cam = dir.path(c.name), png = dir.path("out.png"), svg = dir.path("out.svg");
    if (c.text)
      std::ofstream(cam) << c.text;
    const ToolRun r = tool(bunny_mesh + " --camera-file " + cam + " --png " + png + " --svg " + svg +
                       " --stats " + dir.path("s.json"));
    EXPECT_EQ(r.code, c.code) << c.name << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find(cam), std::string::npos) << r.err;
    EXPECT_FALSE(exists(png) || exists(svg) || exists(dir.path("s.json"))) << c.name;
    const ToolRun v = run(std::string(RIBBONS_VIEWER) + " " + bunny_mesh + " --camera-file " + cam +
                      " --exit");
    EXPECT_EQ(v.code, c.code) << c.name << ": " << v.err;
  }
  EXPECT_EQ(tool(bunny_mesh + " --camera-file " + dir.path("x.cam") + " --azimuth 10 --svg " +
                 dir.path("o.svg"))
              .code,
            2);
  EXPECT_EQ(tool(bunny_mesh + " --save-camera " + dir.path("o.cam")).code, 2); // no picture
}

TEST(CameraFile, TheViewerSavesItsViewForTheTool)
{
  const TempDir dir;
  const std::string shot = dir.path("viewer.png"), cam = dir.path("viewer.cam"),
                    png = dir.path("tool.png");
  const ToolRun v = run(std::string(RIBBONS_VIEWER) + " " + bunny_mesh +
                    " --azimuth 60 --elevation 20 --size 640x480 --screenshot " + shot +
                    " --exit --save-camera " + cam);
  ASSERT_EQ(v.code, 0) << v.err;
  ASSERT_TRUE(exists(cam));
  ASSERT_EQ(tool(bunny_mesh + " -q --camera-file " + cam + " --png " + png).code, 0);
  const auto a = mesh_truth::inkOfPNG(shot), b = mesh_truth::inkOfPNG(png);
  EXPECT_EQ(b.width, 640);
  EXPECT_EQ(b.height, 480);
  EXPECT_GE(mesh_truth::iou(a, b, 1), 0.95);
}

// 3. One pen.

namespace {

/** The widths on screen (px) of a view's shaded strips: each pair of corners, projected. */
std::vector<float>
strokeWidthsPx(const pcl_ribbons::StrokeSource& source,
               const pcl_ribbons::Camera& camera,
               const pcl_ribbons::StrokeParams& style)
{
  pcl_ribbons::StrokeGeometry g;
  pcl_ribbons::buildStrokes(source, camera, style, g);
  const pcl_ribbons::Projection project(camera, camera.width_px, camera.height_px);
  std::vector<float> widths;
  for (std::size_t i = 0; i + 1 < g.shaded.positions.size(); i += 2) {
    const Eigen::Vector3f a = project(g.shaded.positions[i]), b = project(g.shaded.positions[i + 1]);
    widths.push_back((a.head<2>() - b.head<2>()).norm());
  }
  std::sort(widths.begin(), widths.end());
  return widths;
}

float
quantile(const std::vector<float>& sorted, double q)
{
  return sorted.empty() ? 0.f : sorted[static_cast<std::size_t>(q * (sorted.size() - 1))];
}

struct PenScene
{
  pcl_ribbons::StrokeSource source;
  pcl_ribbons::Camera camera;
};

PenScene
penScene(std::size_t points)
{
  const auto cloud = quality_clouds::randomResampling(bunny_mesh, points);
  PenScene s{ pipeline::strokeSource(cloud, false, true),
              pcl_ribbons::Camera::fitPoints(
                std::vector<Eigen::Vector3f>(
                  [&] {
                    std::vector<Eigen::Vector3f> p;
                    for (const auto& q : *cloud)
                      p.push_back(q.getVector3fMap());
                    return p;
                  }()),
                0.f,
                0.f,
                1.f) };
  s.camera.width_px = s.camera.height_px = 800;
  return s;
}

} // namespace

TEST(OnePen, HatchingOfSparseAndDenseCloudsIsBoundedByThePen)
{
  // 4k and 200k points at random on the bunny's faces, 800 x 800: the widest stroke at most the
  // pen (the spacing's own by default), and the sparse cloud's strokes as wide as the dense
  // one's. Without a pen, the sparse cloud's widths follow its H_p, many pixels.
  const PenScene sparse = penScene(4000), dense = penScene(200000);
  pcl_ribbons::StrokeParams style;
  style.spacing = 3.f;
  style.pen = pcl_ribbons::spacingPen(style);
  ASSERT_GT(style.pen, 1.f);
  const std::vector<float> s = strokeWidthsPx(sparse.source, sparse.camera, style);
  const std::vector<float> d = strokeWidthsPx(dense.source, dense.camera, style);
  ASSERT_GT(s.size(), 1000u);
  ASSERT_GT(d.size(), 1000u);
  // Measured between a strip's projected corners, which lie a little off the point the pen is
  // held at (nearer the eye on one side): within 5%.
  EXPECT_LE(s.back(), 1.05f * style.pen);
  EXPECT_LE(d.back(), 1.05f * style.pen);
  const float s90 = quantile(s, 0.9), d90 = quantile(d, 0.9);
  EXPECT_GT(s90, 0.75f * d90) << "sparse " << s90 << " px, dense " << d90 << " px";
  EXPECT_LT(s90, 1.33f * d90) << "sparse " << s90 << " px, dense " << d90 << " px";
  style.pen = 0.f;
  const std::vector<float> free = strokeWidthsPx(sparse.source, sparse.camera, style);
  EXPECT_GT(free.back(), 1.5f * pcl_ribbons::spacingPen(style));
}

TEST(OnePen, SilhouettesAreThinLines)
{
  const PenScene sparse = penScene(4000), dense = penScene(200000);
  pcl_ribbons::StrokeParams style;
  style.style = pcl_ribbons::StrokeStyle::silhouette;
  style.wmax = 3.f;
  style.tau = 0.7f;
  style.pen = 2.f;
  for (const PenScene* scene : { &sparse, &dense }) {
    const std::vector<float> w = strokeWidthsPx(scene->source, scene->camera, style);
    ASSERT_GT(w.size(), 100u);
    EXPECT_LE(w.back(), 1.05f * style.pen); // between projected corners, as above
  }
}

TEST(OnePen, TheToolsDefaultPenIsTheSpacings)
{
  // The default is written in the stats: the pen of strokes 3 px apart for hatching and cross;
  // none for silhouettes and shaded strips.
  const TempDir dir;
  for (const auto& [style, pen] : { std::pair<std::string, double>{ "hatching", 4.05 },
                                    { "cross", 4.05 },
                                    { "silhouette", 0.0 },
                                    { "shaded", 0.0 } }) {
    const std::string json = dir.path("s.json");
    ASSERT_EQ(tool(test_clouds::dataPath("bunny.pcd") + " --style " + style + " --stats " + json)
                .code,
              0);
    std::string stats = fileText(json);
    const std::size_t at = stats.find("\"pen\": ");
    ASSERT_NE(at, std::string::npos);
    EXPECT_NEAR(std::stod(stats.substr(at + 7)), pen, 1e-4) << style;
  }
}

// 4. Hatching by a light.

TEST(Light, AtTheEyeItIsThePapersRule)
{
  const TempDir dir;
  const std::string a = dir.path("a.svg"), b = dir.path("b.svg");
  ASSERT_EQ(tool(bunny_mesh + " -q --svg " + a).code, 0);
  ASSERT_EQ(tool(bunny_mesh + " -q --light 0,0 --svg " + b).code, 0);
  EXPECT_EQ(fileText(a), fileText(b));
  const ToolRun r = tool(bunny_mesh + " --light 30,20 --style silhouette --svg " + b);
  EXPECT_EQ(r.code, 2) << r.err;
}

TEST(Light, TheHatchingHasTheToneOfTheMeshLitByTheSameLight)
{
  // bun_zipper's vertices hatched with a light 40 degrees right of and 30 above the eye, against
  // the mesh lit by it (1 - max(0, n.l)): correlation of the blurred ink with that tone at least
  // 0.8, and closer to it than to the unlit 1 - |n.v|.
  const TempDir dir;
  const std::string png = dir.path("lit.png");
  ASSERT_EQ(tool(bunny_mesh + " -q --light 40,30 --png " + png).code, 0);
  const auto mesh = mesh_truth::loadMesh(bunny_mesh);
  const pcl_ribbons::Camera camera = mesh_truth::fittedCamera(mesh, 0.f, 0.f);
  const auto ink = mesh_truth::inkOfPNG(png);
  const auto lit = mesh_truth::toneTruth(mesh, camera, 800, 800, 40.f, 30.f);
  const auto unlit = mesh_truth::toneTruth(mesh, camera, 800, 800);
  const double tone = mesh_truth::toneCorrelation(ink, lit);
  const double unlit_tone = mesh_truth::toneCorrelation(ink, unlit);
  EXPECT_GE(tone, 0.8) << "against the unlit tone " << unlit_tone;
  EXPECT_GT(tone, unlit_tone);
}
