// The tool's picture is the viewer's picture: each style drawn by pcd_to_ribbons --png and by
// ribbons_viewer --screenshot for the same cloud, camera and size gives the same ink; and the
// tool's silhouette recalls the mesh's true outline (issue 17).
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <utility>

#include <gtest/gtest.h>

#include <pcl/io/pcd_io.h>
#include <pcl_ribbons/svg_export.h>

#include "mesh_truth.h"
#include "quality_clouds.h"
#include "temp_dir.h"
#include "test_clouds.h"

namespace {

/** bun_zipper's mesh, whose faces the clouds are made from and the pictures are scored against. */
const std::string bunny_mesh = test_clouds::dataPath("bun_zipper.ply");

int
run(const std::string& cmd)
{
  const int status = std::system((cmd + " >/dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

} // namespace

TEST(OneRenderingPath, TheToolAndTheViewerDrawTheSameInk)
{
  const TempDir dir;
  const std::string input = bunny_mesh;
  for (const char* style : { "silhouette", "hatching", "cross", "shaded" }) {
    for (const char* view : { "", " --azimuth 60 --elevation 20" }) {
      const std::string png = dir.path(std::string("tool_") + style + ".png");
      const std::string shot = dir.path(std::string("viewer_") + style + ".png");
      const std::string common = input + " --style " + style + view + " --size 800x800";
      ASSERT_EQ(run(std::string(PCD_TO_RIBBONS) + " " + common + " -q --png " + png), 0);
      ASSERT_EQ(
        run(std::string(RIBBONS_VIEWER) + " " + common + " --screenshot " + shot + " --exit"), 0);
      const auto a = mesh_truth::inkOfPNG(png), b = mesh_truth::inkOfPNG(shot);
      EXPECT_GE(mesh_truth::iou(a, b, 1), 0.95)
        << style << view << ": tool ink " << a.count() << ", viewer ink " << b.count();
      std::remove(png.c_str());
      std::remove(shot.c_str());
    }
  }
}

TEST(OneRenderingPath, TheSvgDrawsWhatThePngDraws)
{
  // The SVG rasterised by rsvg-convert against the PNG of the same run: ink IoU after a one-pixel
  // dilation. Measured: bun_zipper hatching 0.952, cross 0.964, silhouette 0.876, shaded 0.968;
  // milk.pcd (a noisy single-view scan) hatching 0.950. (0.50 on the bunny when strokes under
  // 1.25 px were left out of the SVG and widths ignored foreshortening.)
  const std::string rsvg = RSVG_CONVERT;
  ASSERT_TRUE(!rsvg.empty() && rsvg.find("NOTFOUND") == std::string::npos)
    << "rsvg-convert was not found when the build was configured: install librsvg2-bin "
       "(scripts/setup-debian.sh) and configure again.";
  const TempDir dir;
  struct Case
  {
    const char* cloud;
    const char* style;
    double floor;
  };
  for (const Case& c : { Case{ "bun_zipper.ply", "hatching", 0.9 },
                         Case{ "bun_zipper.ply", "cross", 0.9 },
                         Case{ "bun_zipper.ply", "silhouette", 0.8 },
                         Case{ "bun_zipper.ply", "shaded", 0.9 },
                         Case{ "milk.pcd", "hatching", 0.8 } }) {
    const std::string png = dir.path(std::string("svgcmp_") + c.cloud + "_" + c.style + ".png");
    const std::string svg = dir.path(std::string("svgcmp_") + c.cloud + "_" + c.style + ".svg");
    const std::string raster = svg + ".png";
    ASSERT_EQ(run(std::string(PCD_TO_RIBBONS) + " " + test_clouds::dataPath(c.cloud) + " --style " +
                  c.style + " --size 800x800 -q --png " + png + " --svg " + svg),
              0);
    ASSERT_EQ(run(rsvg + " -b white " + svg + " -o " + raster), 0);
    const auto a = mesh_truth::inkOfPNG(png), b = mesh_truth::inkOfPNG(raster);
    EXPECT_GE(mesh_truth::iou(a, b, 1), c.floor)
      << c.cloud << " " << c.style << ": PNG ink " << a.count() << ", SVG ink " << b.count();
    for (const std::string& f : { png, svg, raster })
      std::remove(f.c_str());
  }
}

TEST(OneRenderingPath, TheToolsSilhouetteRecallsTheTrueOutline)
{
  const TempDir dir;
  const std::string input = bunny_mesh;
  const auto mesh = mesh_truth::loadMesh(input);
  for (const auto& [az, el] : { std::pair<float, float>{ 0.f, 0.f }, { 60.f, 20.f } }) {
    const std::string png = dir.path("silhouette.png");
    ASSERT_EQ(run(std::string(PCD_TO_RIBBONS) + " " + input +
                  " --style silhouette --size 800x800 -q --azimuth " + std::to_string(az) +
                  " --elevation " + std::to_string(el) + " --png " + png),
              0);
    const auto truth =
      mesh_truth::silhouetteTruth(mesh, mesh_truth::fittedCamera(mesh, az, el), 800, 800);
    const auto ink = mesh_truth::inkOfPNG(png);
    if (const char* keep = std::getenv("PCL_RIBBONS_KEEP_PICTURES")) {
      mesh_truth::savePGM(
        truth, std::string(keep) + "/truth_silhouette_" + std::to_string(int(az)) + ".pgm");
      mesh_truth::savePGM(
        ink, std::string(keep) + "/ink_silhouette_" + std::to_string(int(az)) + ".pgm");
    }
    const auto s = mesh_truth::scoreLines(ink, truth, 3);
    EXPECT_GT(truth.count(), 1000u) << "azimuth " << az;
    EXPECT_GE(s.recall, 0.90) << "azimuth " << az;
    EXPECT_GE(s.f1, 0.75) << "azimuth " << az << ": precision " << s.precision;
    std::remove(png.c_str());
  }
}

namespace {

/** Ink rows: how much ink lies in the upper and in the lower half of a picture. */
std::pair<std::size_t, std::size_t>
halves(const mesh_truth::Mask& m)
{
  std::size_t upper = 0, lower = 0;
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x)
      (y < m.height / 2 ? upper : lower) += m.at(x, y);
  return { upper, lower };
}

/** The share of the frame the ink spans, on its larger side. */
double
fillOf(const mesh_truth::Mask& m)
{
  int x0 = m.width, x1 = -1, y0 = m.height, y1 = -1;
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x)
      if (m.at(x, y)) {
        x0 = std::min(x0, x);
        x1 = std::max(x1, x);
        y0 = std::min(y0, y);
        y1 = std::max(y1, y);
      }
  return x1 < 0 ? 0.0
                : std::max(static_cast<double>(x1 - x0) / m.width,
                           static_cast<double>(y1 - y0) / m.height);
}

} // namespace

namespace {

/** A cloud drawn by the tool at 800 x 800 from the front: its ink, points and fitted camera. */
struct Drawn
{
  mesh_truth::Mask ink;
  std::vector<Eigen::Vector3f> points;
  pcl_ribbons::Camera camera; ///< the one the tool fits to a clean cloud's points with a frame
  bool ran = false;
};

Drawn
drawCloud(const std::string& name,
          const quality_clouds::Cloud& cloud,
          const std::string& style,
          const std::string& extra = "")
{
  const TempDir scratch;
  const std::string pcd = scratch.path("drawn_" + name + ".pcd"),
                    png = scratch.path("drawn_" + name + ".png"),
                    frames = scratch.path("drawn_" + name + "_frames.pcd");
  Drawn d;
  d.ran = pcl::io::savePCDFileBinary(pcd, cloud) == 0 &&
          run(std::string(PCD_TO_RIBBONS) + " " + pcd + " --style " + style +
              " --size 800x800 -q --png " + png + " --frames " + frames + " " + extra) == 0;
  EXPECT_TRUE(d.ran) << name << " " << style;
  pcl::PointCloud<pcl_ribbons::RibbonFrame> f;
  if (d.ran) {
    d.ink = mesh_truth::inkOfPNG(png);
    EXPECT_EQ(pcl::io::loadPCDFile(frames, f), 0);
  }
  // The tool frames the points with a frame (strays have none).
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (i >= f.size() || f[i].valid)
      d.points.push_back(cloud[i].getVector3fMap());
  d.camera = pcl_ribbons::Camera::fitPoints(d.points, 0.f, 0.f, 1.f);
  return d;
}

/** Keeps only the pixels of `m` within `r` px of a point of `pts` on screen (a scan's side). */
void
keepNear(mesh_truth::Mask& m,
         const std::vector<Eigen::Vector3f>& pts,
         const pcl_ribbons::Camera& cam,
         int r)
{
  const mesh_truth::Mask seen = mesh_truth::nearPoints(pts, cam, m.width, m.height, r);
  for (std::size_t i = 0; i < m.on.size(); ++i)
    m.on[i] = m.on[i] && seen.on[i];
}

/**
 * The silhouette of a cloud made from bun_zipper's mesh against the mesh's true outline, with the
 * camera the tool fits to the cloud. Where `partial`, only the true lines near the cloud's points
 * on screen count (a scan sees one side).
 */
mesh_truth::LineScore
silhouetteOfCloud(const char* name, const quality_clouds::Cloud::ConstPtr& cloud, bool partial)
{
  const Drawn d = drawCloud(name, *cloud, "silhouette");
  if (!d.ran)
    return {};
  const auto mesh = mesh_truth::loadMesh(bunny_mesh);
  auto truth = mesh_truth::silhouetteTruth(mesh, d.camera, 800, 800);
  if (partial)
    keepNear(truth, d.points, d.camera, 4);
  const auto& ink = d.ink;
  const auto s = mesh_truth::scoreLines(ink, truth, 3);
  EXPECT_GT(truth.count(), 1000u) << name;
  return s;
}

} // namespace

// Silhouettes of clouds made from bun_zipper's mesh, 800 x 800 from the front, against its true
// outline. Without drawing the scans' edges that are outlines (StrokeParams::boundary_tilt) the
// scans' recall was 0.72 and F1 0.70 / 0.71.

TEST(OneRenderingPath, TheSilhouetteOfARandomResamplingFindsTheOutline)
{
  // Measured: P 0.79 R 0.95 F1 0.86.
  const auto random =
    silhouetteOfCloud("random", quality_clouds::randomResampling(bunny_mesh, 36000), false);
  EXPECT_GE(random.f1, 0.8) << "precision " << random.precision << " recall " << random.recall;
}

TEST(OneRenderingPath, TheSilhouetteOfASingleViewScanFindsTheOutline)
{
  // Measured: P 0.70 R 0.93 F1 0.80.
  const auto scan = silhouetteOfCloud("scan", quality_clouds::singleViewScan(bunny_mesh), true);
  EXPECT_GE(scan.f1, 0.75) << "precision " << scan.precision << " recall " << scan.recall;
}

TEST(OneRenderingPath, TheSilhouetteOfANoisyScanFindsTheOutline)
{
  // Range noise of one spacing. Measured: P 0.70 R 0.86 F1 0.77 (0.05 in 0.2, before the wide
  // neighbourhood).
  const auto noisy =
    silhouetteOfCloud("noisy_scan", quality_clouds::noisySingleViewScan(bunny_mesh), true);
  EXPECT_GE(noisy.f1, 0.75) << "precision " << noisy.precision << " recall " << noisy.recall;
}

namespace {

/**
 * The share of the object's area (bun_zipper's faces, same camera) that a shaded picture of a
 * cloud paints; for a scan, of the area near its points on screen.
 */
double
shadedCoverage(const char* name, const quality_clouds::Cloud::ConstPtr& cloud, bool partial)
{
  const Drawn d = drawCloud(name, *cloud, "shaded");
  if (!d.ran)
    return 0.0;
  auto object = mesh_truth::objectMask(mesh_truth::loadMesh(bunny_mesh), d.camera, 800, 800);
  if (partial)
    keepNear(object, d.points, d.camera, 2);
  const auto& ink = d.ink;
  std::size_t painted = 0;
  for (std::size_t i = 0; i < object.on.size(); ++i)
    painted += object.on[i] && ink.on[i];
  return object.count() ? static_cast<double>(painted) / object.count() : 0.0;
}

/** bun_zipper's vertices as a cloud. */
quality_clouds::Cloud::Ptr
bunnyVertices()
{
  auto vertices = pcl::make_shared<quality_clouds::Cloud>();
  pcl::io::loadPLYFile(bunny_mesh, *vertices);
  return vertices;
}

} // namespace

// The share of the object a shaded picture paints (800 x 800, front view). The figures measured
// in brackets are those while the occluders lay on the surface and cut the ink of the next ribbon
// over wherever the points were a little uneven in depth.

TEST(OneRenderingPath, AShadedPictureOfTheVerticesCoversTheSurface)
{
  // Measured: 0.995 (0.90).
  EXPECT_GE(shadedCoverage("vertices", bunnyVertices(), false), 0.97);
}

TEST(OneRenderingPath, AShadedPictureOfARandomResamplingCoversTheSurface)
{
  // Measured: 0.995 (0.88).
  EXPECT_GE(shadedCoverage("random", quality_clouds::randomResampling(bunny_mesh, 36000), false),
            0.97);
}

TEST(OneRenderingPath, AShadedPictureOfASingleViewScanCoversTheSurface)
{
  // Measured: 0.998 (0.86).
  EXPECT_GE(shadedCoverage("scan", quality_clouds::singleViewScan(bunny_mesh), true), 0.97);
}

TEST(OneRenderingPath, AShadedPictureOfANoisyScanCoversTheSurface)
{
  // Measured: 0.916 (0.59).
  EXPECT_GE(shadedCoverage("noisy_scan", quality_clouds::noisySingleViewScan(bunny_mesh), true),
            0.9);
}

namespace {

/** The share of the hatching's ink in 8-connected specks under 10 px (800 x 800, default flags). */
void
hatchingSpeckle(const char* name, const quality_clouds::Cloud& cloud, double& speckle)
{
  const Drawn d = drawCloud(name, cloud, "hatching");
  ASSERT_TRUE(d.ran);
  speckle = mesh_truth::speckle(d.ink);
}

} // namespace

// Hatching in strokes, not specks. Measured, thinned to 3 px (the default); in brackets, every
// ribbon drawn (--spacing 0). 0.2's 12 neighbours gave 0.63 on a noisy scan.

TEST(OneRenderingPath, TheHatchingOfTheVerticesIsStrokesNotSpecks)
{
  // Measured: 0.02 (0.10).
  double s = 1.0;
  ASSERT_NO_FATAL_FAILURE(hatchingSpeckle("vertices", *bunnyVertices(), s));
  EXPECT_LE(s, 0.06);
}

TEST(OneRenderingPath, TheHatchingOfANoisyScanIsStrokesNotSpecks)
{
  // Measured: 0.09 (0.21).
  double s = 1.0;
  ASSERT_NO_FATAL_FAILURE(
    hatchingSpeckle("noisy_scan", *quality_clouds::noisySingleViewScan(bunny_mesh), s));
  EXPECT_LE(s, 0.15);
}

TEST(OneRenderingPath, TheHatchingOfThreeHundredThousandRandomPointsIsStrokesNotSpecks)
{
  // Measured: 0.02 (0.20).
  double s = 1.0;
  ASSERT_NO_FATAL_FAILURE(
    hatchingSpeckle("random_300k", *quality_clouds::randomResampling(bunny_mesh, 300000), s));
  EXPECT_LE(s, 0.06);
}

namespace {

/** A hatching's figures against bun_zipper's mesh (mesh_truth). */
struct Score
{
  double speckle, tone, ink;
};

/**
 * The tool's hatching of a cloud (800 x 800, default flags and `flags`): its speckle, its tone
 * (blurred ink against the mesh's 1 - |n.v|, mesh_truth::toneCorrelation) and its ink share;
 * for a scan, near its points on screen.
 */
Score
hatchingScore(const char* name,
              const quality_clouds::Cloud::ConstPtr& cloud,
              bool scan,
              const std::string& flags = "")
{
  const auto mesh = mesh_truth::loadMesh(bunny_mesh);
  const Drawn d = drawCloud(name, *cloud, "hatching", flags);
  if (!d.ran)
    return Score{ 1.0, 0.0, 0.0 };
  auto tone = mesh_truth::toneTruth(mesh, d.camera, 800, 800);
  if (scan) {
    const auto near = mesh_truth::nearPoints(d.points, d.camera, 800, 800, 2);
    for (std::size_t i = 0; i < tone.v.size(); ++i)
      if (!near.on[i])
        tone.v[i] = std::nanf("");
  }
  return Score{ mesh_truth::speckle(d.ink),
                mesh_truth::toneCorrelation(d.ink, tone),
                mesh_truth::inkShare(d.ink, tone) };
}

} // namespace

// The pictures issue's floors for hatching. Every ribbon drawn (--spacing 0) measured: 1M speckle
// 0.210, tone 0.932, ink 0.227 (a stippling); the noisy scan 0.191 / 0.920.

TEST(OneRenderingPath, AMillionRandomPointsDrawHatchingWithTheSurfacesTone)
{
  // 1M random points on bun_zipper's faces: speckle under 0.12, tone at least 0.85. Measured:
  // speckle 0.013, tone 0.860. The tone varies more with the seed than its margin (seeds 1, 2, 3:
  // 0.856, 0.856, 0.868).
  const Score dense =
    hatchingScore("random_1m", quality_clouds::randomResampling(bunny_mesh, 1000000), false);
  EXPECT_LT(dense.speckle, 0.12);
  EXPECT_GE(dense.tone, 0.85);
}

TEST(OneRenderingPath, ANoisyScanDrawsHatchingWithTheSurfacesTone)
{
  // The noisy single-view scan: speckle under 0.15, tone at least 0.8. Measured: 0.071 / 0.827.
  const Score noisy =
    hatchingScore("noisy_scan", quality_clouds::noisySingleViewScan(bunny_mesh), true);
  EXPECT_LT(noisy.speckle, 0.15);
  EXPECT_GE(noisy.tone, 0.8);
}

TEST(OneRenderingPath, ALineScanDrawsHatchingWithTheSurfacesTone)
{
  // quality_clouds::lineScan (lines six times farther apart than their points). Measured: speckle
  // 0.011, tone 0.711; before the frames' PCA reached past a scan line, -0.396 (dark blotches
  // where the normals were the noise's).
  const Score lines = hatchingScore("line_scan", quality_clouds::lineScan(bunny_mesh), true);
  EXPECT_LT(lines.speckle, 0.05);
  EXPECT_GE(lines.tone, 0.65);
}

TEST(OneRenderingPath, DepthStepsMendedDrawHatchingWithTheSurfacesTone)
{
  // A scan with its depths in steps of three spacings (quality_clouds::quantisedSingleViewScan,
  // RibbonEstimation's depth step mending): tone at least 0.8, ink at least 0.1. Measured: tone
  // 0.844, ink 0.134 (the scan without steps: 0.825, 0.146); as they are (--keep-depth-steps), the
  // terraces face the camera and little is drawn where the bunny does (0.757, ink 0.060).
  const auto quantised = quality_clouds::quantisedSingleViewScan(bunny_mesh);
  const Score steps = hatchingScore("quantised_scan", quantised, true);
  const Score steps_kept =
    hatchingScore("quantised_scan_kept", quantised, true, "--keep-depth-steps");
  EXPECT_GE(steps.tone, 0.8);
  EXPECT_GE(steps.ink, 0.1);
  EXPECT_LT(steps_kept.ink, 0.75 * steps.ink);
}

TEST(OneRenderingPath, TheHatchingsInkShareDoesNotGrowWithThePointCount)
{
  // 100k and 1M points: ink shares within 20% of each other. Measured: 1M 0.141, 100k 0.121.
  const std::string mesh_path = bunny_mesh;
  const Score dense =
    hatchingScore("random_1m", quality_clouds::randomResampling(mesh_path, 1000000), false);
  const Score light =
    hatchingScore("random_100k", quality_clouds::randomResampling(mesh_path, 100000), false);
  EXPECT_GT(light.ink, 0.0);
  EXPECT_LT(std::abs(dense.ink / light.ink - 1.0), 0.2);
}

TEST(OneRenderingPath, StraysDrawNoWedges)
{
  // 100k points at random on bun_zipper's faces and 1,000 at random in their box (dust, flying
  // pixels): their ribbons drew wide black wedges over and around the bunny. By default the
  // strays have no frame (RibbonEstimation's stray rejection): the ink off the object (more than
  // 3 px from it) is about what a clean cloud leaves there. Measured: 0.45% of the ink off the
  // object (the clean cloud's 0.0%), 37% with --keep-strays.
  const std::string mesh_path = bunny_mesh;
  const auto mesh = mesh_truth::loadMesh(mesh_path);
  const auto clean = *quality_clouds::randomResampling(mesh_path, 100000);
  const auto cloud = quality_clouds::withStrays(clean, 0.01);
  const auto offObject = [&](const Drawn& d) {
    const mesh_truth::Mask object =
      mesh_truth::dilate(mesh_truth::objectMask(mesh, d.camera, 800, 800), 3);
    std::size_t ink = 0, off = 0;
    for (std::size_t i = 0; i < d.ink.on.size(); ++i) {
      ink += d.ink.on[i] ? 1 : 0;
      off += d.ink.on[i] && !object.on[i] ? 1 : 0;
    }
    return ink ? static_cast<double>(off) / static_cast<double>(ink) : 1.0;
  };
  const double none = offObject(drawCloud("dust_free", clean, "hatching"));
  const double rejected = offObject(drawCloud("dust", *cloud, "hatching"));
  const double kept = offObject(drawCloud("dust_kept", *cloud, "hatching", "--keep-strays"));
  EXPECT_LT(rejected, none + 0.01);
  EXPECT_GT(kept, rejected + 0.02); // what the rule takes away
}

namespace {

const std::string table_scene = test_clouds::dataPath("table_scene_mug_stereo_textured.pcd");

/** pcd_to_ribbons' picture of `args` (the input and options): the tool's exit code. */
int
drawPng(const std::string& args, const std::string& png)
{
  return run(std::string(PCD_TO_RIBBONS) + " " + args + " -q --png " + png);
}

} // namespace

TEST(Framing, TheCameraFramesTheBulk)
{
  const TempDir dir;
  const std::string fitted = dir.path("table_fit.png"), all = dir.path("table_all.png");
  // The fitted camera (an organized scan is drawn from its sensor by default).
  ASSERT_EQ(drawPng(table_scene + " --camera fit", fitted), 0);
  ASSERT_EQ(drawPng(table_scene + " --camera fit --fit all", all), 0);
  const double fill = fillOf(mesh_truth::inkOfPNG(fitted));
  const double fill_all = fillOf(mesh_truth::inkOfPNG(all));
  EXPECT_GE(fill, 0.6);
  EXPECT_GT(fill, fill_all);
}

TEST(Framing, TheSensorSeesTheSceneUpright)
{
  // From the sensor, the table (dense strokes) lies below the wall behind it.
  const TempDir dir;
  const std::string sensor = dir.path("table_sensor.png");
  ASSERT_EQ(drawPng(table_scene + " --camera sensor", sensor), 0);
  const auto [upper, lower] = halves(mesh_truth::inkOfPNG(sensor));
  EXPECT_GT(lower, upper + upper / 4) << "ink " << upper << " in the upper half";
}

TEST(Framing, UpTurnsThePicture)
{
  // With -y up (the sensor's down) the table goes to the top.
  const TempDir dir;
  const std::string flipped = dir.path("table_flipped.png");
  ASSERT_EQ(drawPng(table_scene + " --camera sensor --up 0,1,0", flipped), 0);
  const auto [upper_f, lower_f] = halves(mesh_truth::inkOfPNG(flipped));
  EXPECT_GT(upper_f, lower_f + lower_f / 4);
}

TEST(Framing, MillimetresAsDoublesAreDrawnFromTheSensorAsTheFloats)
{
  // The scene in millimetres stored as doubles (read relative to an origin, its first point more
  // than 1000 units from zero): the sensor is still where the input's (0, 0, 0) is, and the
  // picture the same as the one of the millimetres as floats (which are not moved).
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> scene;
  ASSERT_EQ(pcl::io::loadPCDFile(table_scene, scene), 0);
  pcl::PointCloud<pcl::PointXYZ> mm = scene;
  for (auto& p : mm)
    p.getVector3fMap() *= 1000.f;
  const pcl::PCLPointCloud2 doubles = test_clouds::doubleXyzCloud(
    mm.width, mm.height, [&](std::size_t i) { return mm[i].getVector3fMap().cast<double>(); });
  const std::string mm_floats = dir.path("table_mm.pcd"),
                    mm_doubles = dir.path("table_mm_doubles.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(mm_floats, mm), 0);
  ASSERT_EQ(pcl::PCDWriter().writeBinary(mm_doubles, doubles), 0);
  const std::string from_floats = dir.path("table_mm.png"),
                    from_doubles = dir.path("table_mm_doubles.png");
  ASSERT_EQ(drawPng(mm_floats + " --camera sensor", from_floats), 0);
  ASSERT_EQ(drawPng(mm_doubles + " --camera sensor", from_doubles), 0);
  const auto [upper_a, lower_a] = halves(mesh_truth::inkOfPNG(from_floats));
  const auto [upper_b, lower_b] = halves(mesh_truth::inkOfPNG(from_doubles));
  EXPECT_GT(lower_b, upper_b + upper_b / 4);
  const double ink_a = static_cast<double>(upper_a + lower_a),
               ink_b = static_cast<double>(upper_b + lower_b);
  EXPECT_NEAR(ink_b, ink_a, 0.05 * ink_a);
}
