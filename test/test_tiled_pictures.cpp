// Pictures from tiles (docs/design.md, "Pictures from tiles"): pcd_to_ribbons --png of a tiled
// run against one piece's on a resampled bunny in many tiles, drawn a batch of ribbons at a time.
#include <fstream>
#include <iterator>
#include <string>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/ribbon_render.h>

#include "mesh_truth.h"
#include "quality_clouds.h"
#include "temp_dir.h"
#include "test_clouds.h"
#include "tool_run.h"

namespace {

using namespace tool_run;

const std::string tool = PCD_TO_RIBBONS;

/** 200,000 points on the bunny's faces, as a binary PCD in `dir` (made once a test). */
std::string
bunnyCloud(const TempDir& dir)
{
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 200000);
  const std::string path = dir.path("bunny200k.pcd");
  pcl::io::savePCDFileBinary(path, *cloud);
  return path;
}

/** The tool's PNG of `input` with `args`: its ink. */
mesh_truth::Mask
inkOf(const TempDir& dir, const std::string& input, const std::string& args)
{
  const std::string png = dir.path("picture.png");
  std::remove(png.c_str());
  const ToolRun r = runCommand(tool + " " + input + " -q --png " + png + " " + args);
  EXPECT_EQ(r.code, 0) << args << "\n" << r.err;
  return mesh_truth::inkOfPNG(png);
}

} // namespace

TEST(TiledPictures, InkOfManyTilesAndBatchesIsTheOnePiecesWithinTheSpreadOfSeeds)
{
  if (!pcl_ribbons::displayAvailable())
    GTEST_SKIP() << "no display";
  const TempDir dir;
  const std::string input = bunnyCloud(dir);
  // Tiles of 4 cm over a 15 cm bunny, and a memory budget that draws the ribbons in batches.
  const std::string tiled = " --tile-size 0.04 --memory 0.05 --stats " + dir.path("s.json");
  for (const char* style : { "cross", "silhouette", "shaded" }) {
    const std::string s = std::string("--style ") + style;
    const double iou = mesh_truth::iou(inkOf(dir, input, s), inkOf(dir, input, s + tiled), 2);
    EXPECT_GE(iou, 0.8) << style;
  }
  EXPECT_GE(tilesIn(dir.path("s.json")), 8);
  // Hatching follows single ribbons, which tiles change as another seed does: the tiled picture
  // is as near the one piece's as that of another seed.
  const mesh_truth::Mask one = inkOf(dir, input, "");
  const double seeds = mesh_truth::iou(one, inkOf(dir, input, "--seed 3"), 2);
  const double tiles = mesh_truth::iou(one, inkOf(dir, input, tiled), 2);
  EXPECT_GE(tiles, seeds - 0.03) << "seeds " << seeds;
  EXPECT_GT(seeds, 0.6);
}

TEST(TiledPictures, OneTileDrawsTheOnePiecesPicture)
{
  if (!pcl_ribbons::displayAvailable())
    GTEST_SKIP() << "no display";
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const mesh_truth::Mask one = inkOf(dir, input, "--stats " + dir.path("one.json"));
  const mesh_truth::Mask tile = inkOf(dir, input, "--tile-size 10 --stats " + dir.path("t.json"));
  std::size_t ink = 0, differ = 0;
  for (std::size_t i = 0; i < one.on.size(); ++i) {
    ink += one.on[i];
    differ += one.on[i] != tile.on[i];
  }
  // The same ribbons and camera: only pixels where two strokes meet at one depth may differ.
  EXPECT_LT(static_cast<double>(differ), 1e-3 * static_cast<double>(ink));
  // The stats' camera: the same eye, focal point, up and angle.
  const auto camera = [](const std::string& stats) {
    const std::size_t at = stats.find("\"camera\": {");
    return at == std::string::npos ? std::string() : stats.substr(at, stats.find('}', at) - at);
  };
  const std::string a = camera(read(dir.path("one.json")));
  EXPECT_FALSE(a.empty());
  EXPECT_EQ(a, camera(read(dir.path("t.json"))));
  // The drawing's time is the stats' rendering, as one piece's, not folded into the writing.
  const auto rendering = [](const std::string& stats) {
    const std::size_t at = stats.find("\"rendering\": ");
    return at == std::string::npos ? -1.0 : std::stod(stats.substr(at + 13));
  };
  EXPECT_GT(rendering(read(dir.path("one.json"))), 0.0);
  EXPECT_GT(rendering(read(dir.path("t.json"))), 0.0);
}

TEST(TiledPictures, AFullDiskLeavesNoPictureAndNothingInTheTemporaryDirectory)
{
  if (!pcl_ribbons::displayAvailable())
    GTEST_SKIP() << "no display";
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const std::string png = dir.path("p.png");
  for (const char* limit : { "1", "600", "3000" }) { // the bins, the frames kept, the picture
    const ToolRun r =
      runCommand("trap '' XFSZ; ulimit -f " + std::string(limit) + "; " + tool + " " + input +
                 " -q --tile-size 0.05 --temp-dir " + dir.dir() + " --png " + png);
    EXPECT_EQ(r.code, 10) << limit << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(exists(png));
    EXPECT_TRUE(temporaries(dir).empty()) << limit;
  }
}

TEST(TiledPictures, ThePictureDoesNotDependOnTheThreads)
{
  if (!pcl_ribbons::displayAvailable())
    GTEST_SKIP() << "no display";
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  for (const char* threads : { "1", "2" }) {
    const ToolRun r =
      runCommand(tool + " " + input + " -q --tile-size 0.03 --memory 0.01 --png " +
                 dir.path(std::string("t") + threads + ".png") + " --threads " + threads);
    ASSERT_EQ(r.code, 0) << r.err;
  }
  EXPECT_EQ(read(dir.path("t1.png")), read(dir.path("t2.png")));
}

TEST(TiledPictures, TheSavedCameraIsTheOnePiecesAndRedrawsThePicture)
{
  // --save-camera from tiles: the camera the picture was drawn with, its clipping range over
  // every valid row. One tile: the one piece's file, byte for byte. Many tiles: drawn again
  // with --camera-file, the same picture.
  if (!pcl_ribbons::displayAvailable())
    GTEST_SKIP() << "no display";
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  ToolRun r = runCommand(tool + " " + input + " -q --png " + dir.path("one.png") +
                         " --save-camera " + dir.path("one.cam"));
  ASSERT_EQ(r.code, 0) << r.err;
  r = runCommand(tool + " " + input + " -q --tile-size 10 --svg " + dir.path("tile.svg") +
                 " --save-camera " + dir.path("tile.cam"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(read(dir.path("one.cam")), read(dir.path("tile.cam")));
  const std::string tiles = " -q --tile-size 0.03 --azimuth 40 --png ";
  r = runCommand(tool + " " + input + tiles + dir.path("a.png") + " --save-camera " +
                 dir.path("a.cam"));
  ASSERT_EQ(r.code, 0) << r.err;
  r = runCommand(tool + " " + input + " -q --tile-size 0.03 --png " + dir.path("b.png") +
                 " --camera-file " + dir.path("a.cam"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(read(dir.path("a.cam")).empty());
  EXPECT_EQ(read(dir.path("a.png")), read(dir.path("b.png")));
}
