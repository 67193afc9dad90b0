// What a tiled run takes besides positions and k nearest (docs/design.md, "Tiles"): given
// normals (normal_x, normal_y, normal_z) and the direction field of --field input (dir_x, dir_y,
// dir_z), read with the rows, binned beside them and given to each tile's rows and halo; a
// radius search (--radius) in a halo of three radii; and --remove-outliers, a pass of its own
// over the tiles before the frames.
#include <cmath>
#include <fstream>
#include <random>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <pcl/common/io.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_io.h>

#include "quality_clouds.h"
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

/**
 * `points` points on the bunny's faces and, after every points / outliers of them, one more up
 * to 2 cm off the surface, as a binary PCD.
 */
std::string
bunnyWithOutliers(const TempDir& dir, std::size_t points, std::size_t outliers)
{
  const auto surface =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), points);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> off(-0.02f, 0.02f);
  pcl::PointCloud<pcl::PointXYZ> cloud;
  const std::size_t stride = points / outliers;
  for (std::size_t i = 0; i < surface->size(); ++i) {
    cloud.push_back((*surface)[i]);
    if (i % stride == stride - 1) {
      pcl::PointXYZ q = (*surface)[i];
      q.x += off(rng);
      q.y += off(rng);
      q.z += off(rng);
      cloud.push_back(q);
    }
  }
  const std::string path = dir.path("outliers" + std::to_string(points) + ".pcd");
  pcl::io::savePCDFileBinary(path, cloud);
  return path;
}

/** The rows a run took out: finite in the input, without a point in the run's ribbons PLY. */
std::set<std::size_t>
removedRows(const std::string& input, const std::string& ply)
{
  pcl::PointCloud<pcl::PointXYZ> in;
  EXPECT_EQ(pcl::io::loadPCDFile(input, in), 0);
  const pcl_ribbons::RibbonFileContents r = pcl_ribbons::loadRibbonsPLY(ply);
  EXPECT_EQ(in.size(), r.graph.rows());
  std::set<std::size_t> removed;
  for (std::size_t i = 0; i < in.size() && i < r.graph.rows(); ++i)
    if (std::isfinite(in[i].x) && r.graph.node[i] < 0)
      removed.insert(i);
  return removed;
}

nlohmann::json
statsOf(const std::string& path)
{
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

} // namespace

TEST(TiledInputs, GivenNormalsInOneTileAreTheOnePiecesBytes)
{
  // As a PCD (normal_x, normal_y, normal_z) and as a binary PLY (nx, ny, nz, as PCL, Open3D and
  // scanners write them).
  const TempDir dir;
  const std::string pcd = bunnyWithNormals(dir), ply = dir.path("bunny_normals.ply");
  pcl::PointCloud<pcl::PointNormal> cloud;
  ASSERT_EQ(pcl::io::loadPCDFile(pcd, cloud), 0);
  ASSERT_EQ(pcl::io::savePLYFileBinary(ply, cloud), 0);
  for (const std::string& input : { pcd, ply }) {
    SCOPED_TRACE(input);
    const std::string one = dir.path("one.ply"), tile = dir.path("tile.ply");
    ASSERT_EQ(runCommand(tool + " " + input + " -q -o " + one).code, 0);
    const ToolRun r = runCommand(tool + " " + input + " -q --tile-size 10 -o " + tile +
                                 " --stats " + dir.path("s.json"));
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(tilesIn(dir.path("s.json")), 1);
    EXPECT_EQ(read(one), read(tile));
  }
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

TEST(TiledInputs, OutliersRemovedInOneTileAreTheOnePiecesBytes)
{
  const TempDir dir;
  const std::string input = bunnyWithOutliers(dir, 40000, 200);
  const std::string one = dir.path("one.ply"), tile = dir.path("tile.ply");
  ASSERT_EQ(runCommand(tool + " " + input + " -q --remove-outliers 2 -o " + one + " --stats " +
                       dir.path("one.json"))
              .code,
            0);
  const ToolRun r = runCommand(tool + " " + input + " -q --remove-outliers 2 --tile-size 10 -o " +
                               tile + " --stats " + dir.path("tile.json"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(tilesIn(dir.path("tile.json")), 1);
  EXPECT_TRUE(read(one) == read(tile));
  const auto removed = statsOf(dir.path("one.json"))["outliers_removed"].get<std::size_t>();
  EXPECT_GT(removed, 150u);
  EXPECT_EQ(statsOf(dir.path("tile.json"))["outliers_removed"].get<std::size_t>(), removed);
}

TEST(TiledInputs, OutliersRemovedInManyTilesAreTheOnePieces)
{
  // Each point's mean distance to its k nearest is the one piece's to the bit (the halo makes
  // them exact, the search is centred alike); the cloud's mean and deviation are summed tile by
  // tile, in another order than one piece's, which could move the limit by a rounding: only a
  // point whose mean lies within that rounding of the limit could be judged otherwise.
  const TempDir dir;
  const std::string input = bunnyWithOutliers(dir, 300000, 600);
  const std::string whole = dir.path("whole.pcd"), tiled = dir.path("tiled.pcd");
  const std::string rule = " -q --remove-outliers 2 --frames ";
  ASSERT_EQ(runCommand(tool + " " + input + rule + whole + " -o " + dir.path("one.ply") +
                       " --stats " + dir.path("one.json"))
              .code,
            0);
  const ToolRun r = runCommand(tool + " " + input + rule + tiled + " -o " + dir.path("tiled.ply") +
                               " --tile-size 0.03 --stats " + dir.path("tiled.json"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GE(tilesIn(dir.path("tiled.json")), 8);
  const auto a = framesOf(whole), b = framesOf(tiled);
  const std::set<std::size_t> one_removed = removedRows(input, dir.path("one.ply"));
  const std::set<std::size_t> tiles_removed = removedRows(input, dir.path("tiled.ply"));
  EXPECT_GT(one_removed.size(), 500u);
  EXPECT_TRUE(one_removed == tiles_removed)
    << one_removed.size() << " rows in one piece, " << tiles_removed.size() << " in tiles";
  EXPECT_EQ(statsOf(dir.path("tiled.json"))["outliers_removed"].get<std::size_t>(),
            tiles_removed.size());
  EXPECT_EQ(statsOf(dir.path("one.json"))["outliers_removed"].get<std::size_t>(),
            one_removed.size());
  // A removed row has no frame and no links; no point was its neighbour: the frames' H_p are
  // the one piece's.
  std::size_t framed = 0, same = 0, linked = 0;
  for (std::size_t i = 0; i < b.size() && i < a.size(); ++i) {
    if (tiles_removed.count(i)) {
      EXPECT_FALSE(b[i].valid) << i;
      continue;
    }
    for (const int l : { b[i].left, b[i].right, b[i].up, b[i].down })
      linked += tiles_removed.count(static_cast<std::size_t>(l));
    if (a[i].valid && b[i].valid) {
      ++framed;
      same += a[i].scale == b[i].scale;
    }
  }
  EXPECT_EQ(linked, 0u);
  EXPECT_GT(framed, 250000u);
  EXPECT_EQ(same, framed);
}

TEST(TiledInputs, ARunRemovingOutliersBeyondItsMemoryTilesItself)
{
  const TempDir dir;
  const std::string input = bunnyWithOutliers(dir, 40000, 200);
  const std::string stats = dir.path("s.json");
  const ToolRun r = runCommand(tool + " " + input + " --memory 0.01 --remove-outliers 2 -o " +
                               dir.path("r.ply") + " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json j = statsOf(stats);
  EXPECT_TRUE(j["parameters"]["automatic_tiles"].get<bool>());
  EXPECT_GE(tilesIn(stats), 2);
  EXPECT_GT(j["outliers_removed"].get<std::size_t>(), 150u);
}
