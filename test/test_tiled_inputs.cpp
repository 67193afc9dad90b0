// What a tiled run takes besides positions and k nearest (docs/design.md, "Tiles"): given
// normals (normal_x, normal_y, normal_z) and the direction field of --field input (dir_x, dir_y,
// dir_z), read with the rows, binned beside them and given to each tile's rows and halo; and a
// radius search (--radius) in a halo of three radii.
#include <cmath>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <pcl/common/io.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_ribbons/ribbon_frame.h>

#include "temp_dir.h"
#include "test_clouds.h"
#include "tool_run.h"

namespace {

using namespace tool_run;

const std::string tool = PCD_TO_RIBBONS;

/** bun_zipper's vertices with the mesh's area-weighted vertex normals (outwards), binary. */
std::string
bunnyWithNormals(const TempDir& dir)
{
  const auto bunny = test_clouds::bunnyMesh();
  const std::vector<Eigen::Vector3f> n = test_clouds::vertexNormals(bunny);
  pcl::PointCloud<pcl::PointNormal> cloud;
  for (std::size_t i = 0; i < bunny.cloud->size(); ++i) {
    pcl::PointNormal q;
    q.getVector3fMap() = (*bunny.cloud)[i].getVector3fMap();
    q.getNormalVector3fMap() = n[i].norm() > 0.f ? n[i].normalized() : Eigen::Vector3f::Zero();
    cloud.push_back(q);
  }
  const std::string path = dir.path("bunny_normals.pcd");
  pcl::io::savePCDFileBinary(path, cloud);
  return path;
}

/**
 * The same normals each turned towards the origin (as PCL's NormalEstimation does by default):
 * on a surface seen from around, their signs flip along the curve where it turns away.
 */
std::string
bunnyWithTurnedNormals(const TempDir& dir)
{
  pcl::PointCloud<pcl::PointNormal> cloud;
  pcl::io::loadPCDFile(bunnyWithNormals(dir), cloud);
  for (auto& p : cloud)
    if (p.getNormalVector3fMap().dot(-p.getVector3fMap()) < 0.f)
      p.getNormalVector3fMap() *= -1.f;
  const std::string path = dir.path("bunny_turned.pcd");
  pcl::io::savePCDFileBinary(path, cloud);
  return path;
}

pcl::PointCloud<pcl_ribbons::RibbonFrame>
framesOf(const std::string& path)
{
  pcl::PointCloud<pcl_ribbons::RibbonFrame> f;
  EXPECT_EQ(pcl::io::loadPCDFile(path, f), 0) << path;
  return f;
}

/** A cylinder whose dir_x, dir_y, dir_z run 30 degrees off its circles, binary or ASCII. */
std::string
helix(const TempDir& dir, bool binary)
{
  const auto c = test_clouds::cylinder(20000, 1.f, 2.f, 3);
  pcl::PointCloud<pcl::PointXYZ> xyz = *c;
  pcl::PointCloud<pcl_ribbons::Direction> d;
  const float a = 30.f * float(M_PI) / 180.f;
  for (const auto& p : xyz) {
    const Eigen::Vector3f circle = Eigen::Vector3f(-p.y, p.x, 0.f).normalized();
    const Eigen::Vector3f v = std::cos(a) * circle + std::sin(a) * Eigen::Vector3f::UnitZ();
    pcl_ribbons::Direction q;
    q.dir_x = v.x();
    q.dir_y = v.y();
    q.dir_z = v.z();
    d.push_back(q);
  }
  pcl::PCLPointCloud2 a2, b2, both;
  pcl::toPCLPointCloud2(xyz, a2);
  pcl::toPCLPointCloud2(d, b2);
  pcl::concatenateFields(a2, b2, both);
  const std::string path = dir.path(binary ? "helix_binary.pcd" : "helix_ascii.pcd");
  pcl::PCDWriter w;
  w.write(path, both, Eigen::Vector4f::Zero(), Eigen::Quaternionf::Identity(), binary);
  return path;
}

/** The mean angle in degrees between the u of the framed rows and the rows' dir. */
double
meanAngleToDirections(const std::string& input, const std::string& frames)
{
  const auto f = framesOf(frames);
  pcl::PointCloud<pcl_ribbons::Direction> d;
  EXPECT_EQ(pcl::io::loadPCDFile(input, d), 0);
  EXPECT_EQ(f.size(), d.size());
  double angle = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < f.size() && i < d.size(); ++i)
    if (f[i].valid) {
      const Eigen::Vector3f v = Eigen::Vector3f(d[i].dir_x, d[i].dir_y, d[i].dir_z).normalized();
      angle += std::acos(std::min(1.f, std::abs(f[i].getUVector3fMap().dot(v))));
      ++n;
    }
  EXPECT_GT(n, 0.9 * static_cast<double>(f.size()));
  return n ? angle / static_cast<double>(n) * 180.0 / M_PI : 180.0;
}

} // namespace

TEST(TiledInputs, GivenNormalsInOneTileAreTheOnePiecesBytes)
{
  const TempDir dir;
  const std::string input = bunnyWithNormals(dir);
  const std::string one = dir.path("one.ply"), tile = dir.path("tile.ply");
  ASSERT_EQ(runCommand(tool + " " + input + " -q -o " + one).code, 0);
  const ToolRun r = runCommand(tool + " " + input + " -q --tile-size 10 -o " + tile +
                               " --stats " + dir.path("s.json"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(tilesIn(dir.path("s.json")), 1);
  EXPECT_EQ(read(one), read(tile));
}

TEST(TiledInputs, GivenNormalsAreTheFramesNormalsInManyTiles)
{
  // A given normal is the frame's normal (alpha3), in a tile's core and in its halo alike: the
  // tiled frames' normals are the input's, as one piece's are.
  const TempDir dir;
  const std::string input = bunnyWithNormals(dir);
  const std::string frames = dir.path("frames.pcd"), stats = dir.path("s.json");
  const ToolRun r = runCommand(tool + " " + input + " -q --tile-size 0.03 --frames " + frames +
                               " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GE(tilesIn(stats), 8);
  std::ifstream js(stats);
  const nlohmann::json j = nlohmann::json::parse(js);
  EXPECT_TRUE(j["input_normals"]["signs_used"].get<bool>());
  pcl::PointCloud<pcl::PointNormal> given;
  ASSERT_EQ(pcl::io::loadPCDFile(input, given), 0);
  const auto f = framesOf(frames);
  ASSERT_EQ(f.size(), given.size());
  std::size_t framed = 0, same = 0;
  for (std::size_t i = 0; i < f.size(); ++i) {
    const Eigen::Vector3f n = given[i].getNormalVector3fMap();
    if (!f[i].valid || n.norm() == 0.f)
      continue;
    ++framed;
    same += f[i].getNormalVector3fMap().dot(n) > 0.9999f;
    EXPECT_TRUE(f[i].oriented) << i;
  }
  EXPECT_GT(framed, 34000u);
  EXPECT_EQ(same, framed);
  // --ignore-normals estimates them: they are then the PCA's, unoriented.
  const ToolRun ignored = runCommand(tool + " " + input + " -q --tile-size 0.03 --ignore-normals " +
                                     "--frames " + frames);
  ASSERT_EQ(ignored.code, 0) << ignored.err;
  const auto g = framesOf(frames);
  std::size_t oriented = 0;
  for (const auto& p : g)
    oriented += p.valid && p.oriented;
  EXPECT_EQ(oriented, 0u);
}

TEST(TiledInputs, ACloudWithNormalsTilesItselfAndKeepsThem)
{
  const TempDir dir;
  const std::string input = bunnyWithNormals(dir);
  const std::string stats = dir.path("s.json");
  const ToolRun r = runCommand(tool + " " + input + " --memory 0.01 -o " + dir.path("n.ply") +
                               " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GE(tilesIn(stats), 2);
  std::ifstream js(stats);
  EXPECT_TRUE(nlohmann::json::parse(js)["input_normals"]["signs_used"].get<bool>());
}

TEST(TiledInputs, FieldInputInTilesFollowsTheFilesDirections)
{
  // Binary (read a block at a time) and ASCII (loaded whole, then tiled): the frames follow the
  // file's directions in every tile, as in one piece.
  const TempDir dir;
  for (const bool binary : { true, false }) {
    const std::string input = helix(dir, binary);
    const std::string frames = dir.path("frames.pcd"), stats = dir.path("s.json");
    const ToolRun r = runCommand(tool + " " + input + " -q --field input --tile-size 0.8 " +
                                 "--frames " + frames + " --stats " + stats);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_GE(tilesIn(stats), 8) << binary;
    EXPECT_LT(meanAngleToDirections(input, frames), 5.0) << binary;
  }
}

TEST(TiledInputs, FieldInputWithoutTheFieldsIsRefusedInTilesAsInOnePiece)
{
  const TempDir dir;
  const std::string input = bunnyWithNormals(dir), frames = dir.path("f.pcd");
  const ToolRun one = runCommand(tool + " " + input + " --field input --frames " + frames);
  const ToolRun tiled =
    runCommand(tool + " " + input + " --field input --tile-size 0.03 --frames " + frames);
  EXPECT_EQ(one.code, 2) << one.err;
  EXPECT_EQ(tiled.code, 2) << tiled.err;
  EXPECT_NE(tiled.err.find("dir_x"), std::string::npos) << tiled.err;
  EXPECT_EQ(one.err, tiled.err);
  EXPECT_FALSE(exists(frames));
}

TEST(TiledInputs, ARadiusSearchInTilesGivesTheOnePiecesFrames)
{
  // --radius in tiles: a halo of three radii holds every core point's neighbours and theirs, so
  // H_p and the normal of every point are the one piece's (the normal up to the sign Alg. 1
  // carries in); one tile is the one piece's bytes.
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const std::string whole = dir.path("whole.pcd"), tiled = dir.path("tiled.pcd"),
                    stats = dir.path("s.json");
  const std::string radius = " -q --radius 0.003";
  ASSERT_EQ(runCommand(tool + " " + input + radius + " --frames " + whole + " -o " +
                       dir.path("one.ply"))
              .code,
            0);
  ToolRun r = runCommand(tool + " " + input + radius + " --tile-size 10 -o " +
                         dir.path("tile.ply"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(read(dir.path("one.ply")), read(dir.path("tile.ply")));
  r = runCommand(tool + " " + input + radius + " --tile-size 0.03 --frames " + tiled +
                 " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GE(tilesIn(stats), 8);
  const auto a = framesOf(whole), b = framesOf(tiled);
  ASSERT_EQ(a.size(), b.size());
  std::size_t framed = 0, same = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].valid, b[i].valid) << i;
    if (!a[i].valid || !b[i].valid)
      continue;
    ++framed;
    same += a[i].scale == b[i].scale &&
            std::abs(a[i].getNormalVector3fMap().dot(b[i].getNormalVector3fMap())) > 0.99999f;
  }
  EXPECT_GT(framed, 30000u);
  EXPECT_EQ(same, framed);
}

TEST(TiledInputs, ARadiusWithTooManyNeighboursIsRefusedInTilesAsInOnePiece)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply") + " --radius 1 -o ";
  const ToolRun one = runCommand(tool + " " + input + dir.path("a.ply"));
  const ToolRun tiled = runCommand(tool + " " + input + dir.path("b.ply") + " --tile-size 0.05");
  EXPECT_EQ(one.code, 8) << one.err;
  EXPECT_EQ(tiled.code, 8) << tiled.err;
  EXPECT_EQ(one.err, tiled.err);
  EXPECT_FALSE(exists(dir.path("b.ply")));
}

TEST(TiledInputs, TheGivenNormalsSignsAreJudgedOnceForTheWholeCloud)
{
  // Normals turned towards the origin on the closed bunny: one piece drops their signs. Every
  // tile takes the cloud's verdict, so no frame of any tile is oriented, though most tiles hold
  // no pair that flips.
  const TempDir dir;
  const std::string input = bunnyWithTurnedNormals(dir);
  const std::string one = dir.path("one.json"), tiled = dir.path("tiled.json"),
                    frames = dir.path("frames.pcd");
  ASSERT_EQ(runCommand(tool + " " + input + " -q --stats " + one).code, 0);
  const ToolRun r = runCommand(tool + " " + input + " -q --tile-size 0.03 --frames " + frames +
                               " --stats " + tiled);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GE(tilesIn(tiled), 8);
  std::ifstream a(one), b(tiled);
  const nlohmann::json ja = nlohmann::json::parse(a), jb = nlohmann::json::parse(b);
  EXPECT_FALSE(ja["input_normals"]["signs_used"].get<bool>());
  EXPECT_FALSE(jb["input_normals"]["signs_used"].get<bool>());
  EXPECT_GT(jb["input_normals"]["opposite_pairs"].get<double>(), 0.0);
  std::size_t framed = 0, oriented = 0;
  for (const auto& f : framesOf(frames)) {
    framed += f.valid;
    oriented += f.valid && f.oriented;
  }
  EXPECT_GT(framed, 34000u);
  EXPECT_EQ(oriented, 0u);
  // Outward normals keep their signs in every tile (GivenNormalsAreTheFramesNormalsInManyTiles).
}
