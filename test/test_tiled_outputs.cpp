// What tiled runs write beside the PLY (docs/design.md, "Tiles"): the .vtp, --lod and --svg,
// against one piece's, and with a full disk.
#include <algorithm>
#include <array>
#include <cstring>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <sys/stat.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <pcl/common/io.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <vtkCellArray.h>
#include <vtkCellData.h>
#include <vtkDataArray.h>
#include <vtkFieldData.h>
#include <vtkIdList.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkXMLPolyDataReader.h>

#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_render.h>

#include "mesh_truth.h"
#include "quality_clouds.h"
#include "temp_dir.h"
#include "test_clouds.h"
#include "tool_run.h"

namespace {

using namespace tool_run;

const std::string tool = PCD_TO_RIBBONS;

/** `points` points on the bunny's faces, as a binary PCD in `dir`. */
std::string
bunnyCloud(const TempDir& dir, std::size_t points)
{
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), points);
  const std::string path = dir.path("bunny" + std::to_string(points) + ".pcd");
  pcl::io::savePCDFileBinary(path, *cloud);
  return path;
}

/** The tool on `input` with `args`, expected to succeed. */
void
run(const std::string& input, const std::string& args)
{
  const ToolRun r = runCommand(tool + " " + input + " -q " + args);
  ASSERT_EQ(r.code, 0) << args << "\n" << r.err;
}

vtkSmartPointer<vtkPolyData>
readVtp(const std::string& path)
{
  vtkNew<vtkXMLPolyDataReader> reader;
  reader->SetFileName(path.c_str());
  reader->Update();
  vtkSmartPointer<vtkPolyData> p = reader->GetOutput();
  EXPECT_EQ(reader->GetErrorCode(), 0u) << path;
  return p;
}

/** A point's position, as a key. */
std::array<float, 3>
at(vtkPolyData& p, vtkIdType i)
{
  double x[3];
  p.GetPoint(i, x);
  return { float(x[0]), float(x[1]), float(x[2]) };
}

/** Whether two tuples of an array hold the same bits (NaN frames compare equal). */
bool
sameTuple(vtkDataArray& a, vtkIdType i, vtkDataArray& b, vtkIdType j)
{
  for (int c = 0; c < a.GetNumberOfComponents(); ++c) {
    const float x = float(a.GetComponent(i, c)), y = float(b.GetComponent(j, c));
    if (std::memcmp(&x, &y, sizeof x) != 0)
      return false;
  }
  return true;
}

/** The ribbons of a ribbon PLY as they lie in the file: direction and rows. */
std::vector<std::pair<int, std::vector<std::int32_t>>>
plyRibbons(const std::string& path, std::size_t* vertices = nullptr)
{
  const std::string s = read(path);
  const auto count = [&](const std::string& element) {
    const std::size_t at = s.find("element " + element + " ");
    return at == std::string::npos ? 0 : std::stoull(s.substr(at + 9 + element.size()));
  };
  const std::size_t n = count("vertex"), ribbons = count("ribbon");
  if (vertices)
    *vertices = n;
  std::size_t at = s.find("end_header\n") + 11 + n * (3 * 4 + 11 * 4 + 4 * 4 + 2);
  std::vector<std::pair<int, std::vector<std::int32_t>>> out;
  for (std::size_t k = 0; k < ribbons && at + 5 <= s.size(); ++k) {
    const int d = static_cast<unsigned char>(s[at]);
    std::int32_t len = 0;
    std::memcpy(&len, s.data() + at + 1, 4);
    at += 5;
    std::vector<std::int32_t> rows(static_cast<std::size_t>(len));
    std::memcpy(rows.data(), s.data() + at, 4 * rows.size());
    at += 4 * rows.size();
    out.emplace_back(d, std::move(rows));
  }
  return out;
}

/**
 * bun_zipper's vertices, with the mesh's vertex normals where `normals`, a row of NaN after every
 * 97th and, after every 41st, the row 7 before it again (the same point and normal): as a binary
 * PCD in `dir`.
 */
std::string
messyBunny(const TempDir& dir, bool normals)
{
  const auto bunny = test_clouds::bunnyMesh();
  const std::vector<Eigen::Vector3f> n = test_clouds::vertexNormals(bunny);
  pcl::PointCloud<pcl::PointNormal> cloud;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < bunny.cloud->size(); ++i) {
    pcl::PointNormal q;
    q.getVector3fMap() = (*bunny.cloud)[i].getVector3fMap();
    q.getNormalVector3fMap() = n[i].norm() > 0.f ? n[i].normalized() : Eigen::Vector3f::Zero();
    cloud.push_back(q);
    if (i % 97 == 96) {
      q.x = q.y = q.z = nan;
      cloud.push_back(q);
    }
    if (i % 41 == 40)
      cloud.push_back(cloud[cloud.size() - 8]);
  }
  cloud.is_dense = false;
  const std::string path = dir.path(normals ? "messy_normals.pcd" : "messy.pcd");
  if (normals)
    pcl::io::savePCDFileBinary(path, cloud);
  else {
    pcl::PointCloud<pcl::PointXYZ> xyz;
    pcl::copyPointCloud(cloud, xyz);
    pcl::io::savePCDFileBinary(path, xyz);
  }
  return path;
}

/**
 * Two VTPs of the same ribbons, one piece's and a tiled run's: every array the same, point for
 * point. One piece's points lie in its spatial order, the tiles' in row order, so they are
 * matched by position; after --lod both are the coarse points in ribbon order (`in_order`), where
 * a u- and a v-ribbon may end at one point.
 */
void
expectTheSameVtp(vtkPolyData& one, vtkPolyData& tile, bool in_order = false)
{
  ASSERT_EQ(one.GetNumberOfPoints(), tile.GetNumberOfPoints());
  ASSERT_EQ(one.GetNumberOfLines(), tile.GetNumberOfLines());
  std::vector<vtkIdType> match(static_cast<std::size_t>(tile.GetNumberOfPoints()), -1);
  std::iota(match.begin(), match.end(), vtkIdType{ 0 });
  std::map<std::array<float, 3>, vtkIdType> in_one;
  for (vtkIdType i = 0; i < one.GetNumberOfPoints() && !in_order; ++i)
    in_one[at(one, i)] = i;
  if (!in_order) {
    ASSERT_EQ(in_one.size(), static_cast<std::size_t>(one.GetNumberOfPoints()));
  }
  for (vtkIdType j = 0; j < tile.GetNumberOfPoints(); ++j) {
    const auto it = in_one.find(at(tile, j));
    if (in_order) {
      EXPECT_TRUE(at(one, j) == at(tile, j)) << "point " << j;
      continue;
    }
    ASSERT_NE(it, in_one.end()) << "point " << j;
    match[static_cast<std::size_t>(j)] = it->second;
  }
  for (const char* name : { "Normals", "u", "v", "scale" }) {
    vtkDataArray* a = one.GetPointData()->GetArray(name);
    vtkDataArray* b = tile.GetPointData()->GetArray(name);
    ASSERT_TRUE(a && b) << name;
    ASSERT_EQ(a->GetNumberOfComponents(), b->GetNumberOfComponents());
    std::size_t differ = 0;
    for (vtkIdType j = 0; j < tile.GetNumberOfPoints(); ++j)
      differ += !sameTuple(*a, match[static_cast<std::size_t>(j)], *b, j);
    EXPECT_EQ(differ, 0u) << name;
  }
  for (const char* name : { "direction", "ribbon_id", "length" }) {
    vtkDataArray* a = one.GetCellData()->GetArray(name);
    vtkDataArray* b = tile.GetCellData()->GetArray(name);
    ASSERT_TRUE(a && b) << name;
    std::size_t differ = 0;
    for (vtkIdType c = 0; c < one.GetNumberOfLines(); ++c)
      differ += a->GetComponent(c, 0) != b->GetComponent(c, 0);
    EXPECT_EQ(differ, 0u) << name;
  }
  vtkNew<vtkIdList> a, b;
  std::size_t differ = 0;
  for (vtkIdType c = 0; c < one.GetNumberOfLines(); ++c) {
    one.GetLines()->GetCellAtId(c, a);
    tile.GetLines()->GetCellAtId(c, b);
    ASSERT_EQ(a->GetNumberOfIds(), b->GetNumberOfIds()) << "line " << c;
    for (vtkIdType i = 0; i < a->GetNumberOfIds(); ++i)
      differ += a->GetId(i) != match[static_cast<std::size_t>(b->GetId(i))];
  }
  EXPECT_EQ(differ, 0u);
}

/**
 * Where a VTP's lines and cells differ from the ribbons of the PLY of the same run: each line
 * through its ribbon's points in the PLY's order of ribbons (u, then v), with its direction and
 * length. The count of what differs.
 */
std::size_t
linesOffThePly(vtkPolyData& vtp, const pcl_ribbons::RibbonFileContents& ply)
{
  std::size_t ribbons = 0;
  for (const auto& s : ply.sets)
    ribbons += s.size();
  if (static_cast<std::size_t>(vtp.GetNumberOfLines()) != ribbons)
    return ribbons + 1;
  vtkDataArray* length = vtp.GetCellData()->GetArray("length");
  vtkDataArray* direction = vtp.GetCellData()->GetArray("direction");
  if (!length || !direction)
    return ribbons + 1;
  vtkNew<vtkIdList> ids;
  vtkIdType cell = 0;
  std::size_t wrong = 0;
  for (const auto& set : ply.sets)
    for (std::size_t r = 0; r < set.size(); ++r, ++cell) {
      const pcl_ribbons::RibbonView rib = set[r];
      vtp.GetLines()->GetCellAtId(cell, ids);
      wrong += direction->GetComponent(cell, 0) != double(set.direction);
      wrong += length->GetComponent(cell, 0) != double(rib.size());
      for (std::size_t i = 0; i < rib.size(); ++i) {
        const Eigen::Vector3f& x = ply.graph.xyz[rib[i]];
        wrong += at(vtp, ids->GetId(static_cast<vtkIdType>(i))) !=
                 std::array<float, 3>{ x.x(), x.y(), x.z() };
      }
    }
  return wrong;
}

/**
 * A --lod PLY's points are a partition: every coarse point in exactly one ribbon, the u-ribbons'
 * points then the v-ribbons', each ribbon a run of rows. Its vertices.
 */
std::size_t
expectAPartition(const std::string& path)
{
  std::size_t vertices = 0;
  const auto ribbons = plyRibbons(path, &vertices);
  EXPECT_GT(vertices, 0u);
  std::vector<int> in(vertices, 0);
  std::int32_t next = 0;
  std::size_t not_runs = 0, outside = 0;
  for (const auto& [d, rows] : ribbons)
    for (const std::int32_t r : rows) {
      if (r < 0 || static_cast<std::size_t>(r) >= vertices) {
        ++outside;
        continue;
      }
      ++in[static_cast<std::size_t>(r)];
      not_runs += r != next++;
    }
  EXPECT_EQ(outside, 0u);
  EXPECT_EQ(std::count(in.begin(), in.end(), 1), static_cast<std::ptrdiff_t>(vertices));
  EXPECT_EQ(not_runs, 0u);
  return vertices;
}

/**
 * Rows whose frames differ between two --frames files: every RibbonFrame field but k1 and k2
 * (NaN in tiles), bit for bit; the count of rows too if that differs.
 */
std::size_t
framesDiffer(const std::string& a_path, const std::string& b_path)
{
  pcl::PointCloud<pcl_ribbons::RibbonFrame> a, b;
  EXPECT_EQ(pcl::io::loadPCDFile(a_path, a), 0);
  EXPECT_EQ(pcl::io::loadPCDFile(b_path, b), 0);
  std::size_t differ = a.size() != b.size() ? a.size() + b.size() : 0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) {
    const pcl_ribbons::RibbonFrame &x = a[i], &y = b[i];
    differ += std::memcmp(x.data_n, y.data_n, 3 * sizeof(float)) != 0 ||
              std::memcmp(x.data_u, y.data_u, 3 * sizeof(float)) != 0 ||
              std::memcmp(x.data_v, y.data_v, 3 * sizeof(float)) != 0 ||
              std::memcmp(&x.scale, &y.scale, 2 * sizeof(float)) != 0 || x.left != y.left ||
              x.right != y.right || x.up != y.up || x.down != y.down || x.valid != y.valid ||
              x.oriented != y.oriented;
  }
  return differ;
}

/** Paths of an SVG and the length of their polylines (pixels). */
std::pair<std::size_t, double>
svgPaths(const std::string& path)
{
  const std::string s = read(path);
  std::size_t paths = 0;
  double length = 0.0;
  for (std::size_t at = s.find(" d=\"M"); at != std::string::npos; at = s.find(" d=\"M", at + 1)) {
    ++paths;
    std::string d = s.substr(at + 5, s.find('"', at + 5) - at - 5); // "x y Lx y Lx y"
    std::replace(d.begin(), d.end(), 'L', ' ');
    std::istringstream in(d);
    double x0 = 0, y0 = 0, x = 0, y = 0;
    in >> x0 >> y0;
    for (; in >> x >> y; x0 = x, y0 = y)
      length += std::hypot(x - x0, y - y0);
  }
  return { paths, length };
}

/** An SVG rasterised by rsvg-convert: its ink. */
mesh_truth::Mask
inkOfSvg(const std::string& svg)
{
  const std::string rsvg = RSVG_CONVERT;
  EXPECT_TRUE(!rsvg.empty() && rsvg.find("NOTFOUND") == std::string::npos)
    << "rsvg-convert was not found when the build was configured (librsvg2-bin).";
  const std::string png = svg + ".png";
  EXPECT_EQ(runCommand(rsvg + " -b white " + svg + " -o " + png).code, 0);
  return mesh_truth::inkOfPNG(png);
}

} // namespace

TEST(TiledOutputs, AVtpOfManyTilesIsReadByVtkWithThePlysPointsAndRibbons)
{
  const TempDir dir;
  const std::string input = bunnyCloud(dir, 60000);
  const std::string tiles = " --tile-size 0.03 --stats " + dir.path("s.json");
  run(input, "-o " + dir.path("t.ply") + tiles);
  run(input, "-o " + dir.path("t.vtp") + tiles);
  EXPECT_GE(tilesIn(dir.path("s.json")), 8);
  const pcl_ribbons::RibbonFileContents ply = pcl_ribbons::loadRibbonsPLY(dir.path("t.ply"));
  std::size_t ribbons = 0;
  for (const auto& s : ply.sets)
    ribbons += s.size();
  const auto vtp = readVtp(dir.path("t.vtp"));
  ASSERT_EQ(static_cast<std::size_t>(vtp->GetNumberOfPoints()), ply.graph.size());
  ASSERT_EQ(static_cast<std::size_t>(vtp->GetNumberOfLines()), ribbons);
  for (const char* name : { "Normals", "u", "v", "scale" })
    ASSERT_NE(vtp->GetPointData()->GetArray(name), nullptr) << name;
  for (const char* name : { "direction", "ribbon_id", "length" })
    ASSERT_NE(vtp->GetCellData()->GetArray(name), nullptr) << name;
  EXPECT_NE(vtp->GetPointData()->GetNormals(), nullptr);
  EXPECT_EQ(linesOffThePly(*vtp, ply), 0u);
}

TEST(TiledOutputs, AVtpOfOneTileHoldsTheOnePiecesArraysPointForPoint)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  run(input, "-o " + dir.path("one.vtp"));
  run(input, "-o " + dir.path("tile.vtp") + " --tile-size 10");
  const auto one = readVtp(dir.path("one.vtp")), tile = readVtp(dir.path("tile.vtp"));
  ASSERT_GT(one->GetNumberOfPoints(), 30000);
  expectTheSameVtp(*one, *tile);
}

TEST(TiledOutputs, AVtpKeepsTheOriginOfCoordinatesFarFromZero)
{
  const TempDir dir;
  const auto near =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 20000);
  // x, y, z as doubles 5,000 km away: read relative to an origin that the VTP records.
  const Eigen::Vector3d offset(512345.678, -5123456.789, 12.3);
  const pcl::PCLPointCloud2 far =
    test_clouds::doubleXyzCloud(static_cast<std::uint32_t>(near->size()), 1, [&](std::size_t i) {
      return Eigen::Vector3d((*near)[i].getVector3fMap().cast<double>() + offset);
    });
  const Eigen::Vector3d origin =
    ((*near)[0].getVector3fMap().cast<double>() + offset).array().round();
  const std::string input = dir.path("far.pcd");
  ASSERT_EQ(pcl::PCDWriter().writeBinary(input, far), 0);
  run(input, "-o " + dir.path("t.vtp") + " --tile-size 0.05");
  const auto vtp = readVtp(dir.path("t.vtp"));
  vtkDataArray* recorded = vtp->GetFieldData()->GetArray("origin");
  ASSERT_NE(recorded, nullptr);
  ASSERT_EQ(recorded->GetNumberOfComponents(), 3);
  for (int a = 0; a < 3; ++a)
    EXPECT_EQ(recorded->GetComponent(0, a), origin[a]);
  EXPECT_GT(vtp->GetNumberOfLines(), 0);
}

TEST(TiledOutputs, AFullDiskLeavesNoVtpNorLodAndNothingInTheTemporaryDirectory)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const std::string out = dir.path("r.vtp");
  // The run's scratch files (the bins, the tiles' frames, the rows' buckets), then the file put
  // together, or with --lod the level of detail's frames (sh's ulimit counts 512-byte blocks).
  for (const std::string extra : { "", " --lod 1" })
    for (const char* limit : { "1", "600", "3000", "4500" }) {
      const ToolRun r =
        runCommand("trap '' XFSZ; ulimit -f " + std::string(limit) + "; " + tool + " " + input +
                   " -q --tile-size 0.05 --temp-dir " + dir.dir() + " -o " + out + extra);
      EXPECT_EQ(r.code, 10) << limit << extra << ": " << r.err;
      EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
      EXPECT_FALSE(exists(out));
      EXPECT_TRUE(temporaries(dir).empty()) << limit;
    }
}

TEST(TiledOutputs, LodOfOneTileWritesTheOnePiecesBytes)
{
  const TempDir dir;
  // 200,000 points and a small memory: the ribbons are decimated in several batches.
  const std::string input = bunnyCloud(dir, 200000);
  for (const char* levels : { "1", "2" }) {
    const std::string lod = std::string(" --lod ") + levels;
    run(input, "-o " + dir.path("one.ply") + lod + " --stats " + dir.path("one.json"));
    run(input,
        "-o " + dir.path("tile.ply") + lod + " --tile-size 10 --memory 0.05 --stats " +
          dir.path("tile.json"));
    const std::string one = read(dir.path("one.ply"));
    EXPECT_FALSE(one.empty());
    EXPECT_TRUE(one == read(dir.path("tile.ply"))) << "--lod " << levels;
    // The statistics are the coarse ribbons', as one piece's.
    const auto set = [](const std::string& stats, const char* name) {
      const std::size_t at = stats.find(std::string("\"") + name + "\": {");
      return at == std::string::npos ? std::string() : stats.substr(at, stats.find('}', at) - at);
    };
    const std::string a = read(dir.path("one.json")), b = read(dir.path("tile.json"));
    for (const char* name : { "u", "v" }) {
      EXPECT_FALSE(set(a, name).empty()) << name;
      EXPECT_EQ(set(a, name), set(b, name)) << name;
    }
  }
}

TEST(TiledOutputs, LodOfManyTilesIsAPartitionOfItsPointsCloseToOnePieces)
{
  const TempDir dir;
  const std::string input = bunnyCloud(dir, 200000);
  run(input, "-o " + dir.path("one.ply") + " --lod 1 --stats " + dir.path("one.json"));
  run(input,
      "-o " + dir.path("tiles.ply") + " --lod 1 --tile-size 0.04 --memory 0.05 --stats " +
        dir.path("tiles.json"));
  EXPECT_GE(tilesIn(dir.path("tiles.json")), 8);
  const std::size_t vertices = expectAPartition(dir.path("tiles.ply"));
  // The file is a ribbon PLY the tool reads back.
  EXPECT_NO_THROW(pcl_ribbons::loadRibbonsPLY(dir.path("tiles.ply")));
  const auto points = [](const std::string& stats) {
    const std::string s = read(stats);
    const std::size_t at = s.find("\"lod_points\": ");
    return at == std::string::npos ? 0.0 : std::stod(s.substr(at + 14));
  };
  const double one = points(dir.path("one.json")), tiles = points(dir.path("tiles.json"));
  EXPECT_EQ(tiles, double(vertices));
  EXPECT_NEAR(tiles / one, 1.0, 0.03) << one << " " << tiles;
  std::size_t one_vertices = 0;
  plyRibbons(dir.path("one.ply"), &one_vertices);
  EXPECT_EQ(double(one_vertices), one);
}

TEST(TiledOutputs, APictureAfterLodOfOneTileIsTheOnePieces)
{
  if (!pcl_ribbons::displayAvailable())
    GTEST_SKIP() << "no display";
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  for (const char* style : { "hatching", "cross" }) {
    const std::string s = std::string(" --lod 1 --style ") + style;
    run(input, "--png " + dir.path("one.png") + s);
    run(input, "--png " + dir.path("tile.png") + s + " --tile-size 10");
    const mesh_truth::Mask one = mesh_truth::inkOfPNG(dir.path("one.png"));
    const mesh_truth::Mask tile = mesh_truth::inkOfPNG(dir.path("tile.png"));
    std::size_t ink = 0, differ = 0;
    for (std::size_t i = 0; i < one.on.size(); ++i) {
      ink += one.on[i];
      differ += one.on[i] != tile.on[i];
    }
    EXPECT_GT(ink, 1000u);
    // The same ribbons and camera: only pixels where two strokes meet at one depth may differ.
    EXPECT_LT(static_cast<double>(differ), 1e-3 * static_cast<double>(ink)) << style;
  }
}

TEST(TiledOutputs, AnSvgOfOneTileIsTheOnePieces)
{
  // One tile, one batch: the same strokes and the same z-buffer, so the same paths in the same
  // order; with --lod too.
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  for (const char* extra :
       { "--style hatching", "--style cross", "--style silhouette", "--style shaded", "--lod 1" }) {
    const std::string s = std::string(" ") + extra;
    run(input, "--svg " + dir.path("one.svg") + s);
    run(input, "--svg " + dir.path("tile.svg") + s + " --tile-size 10");
    EXPECT_GT(svgPaths(dir.path("one.svg")).first, 500u) << extra;
    EXPECT_TRUE(read(dir.path("one.svg")) == read(dir.path("tile.svg"))) << extra;
  }
}

TEST(TiledOutputs, AnSvgOfManyTilesAndBatchesHidesLinesAcrossThemAsOnePiece)
{
  const TempDir dir;
  const std::string input = bunnyCloud(dir, 200000);
  // Tiles of 4 cm over a 15 cm bunny, and a memory budget that draws the ribbons in batches.
  const std::string tiled = " --tile-size 0.04 --memory 0.05 --stats " + dir.path("s.json");
  for (const char* style : { "cross", "silhouette" }) {
    const std::string s = std::string(" --style ") + style;
    run(input, "--svg " + dir.path("one.svg") + s);
    run(input, "--svg " + dir.path("tiles.svg") + s + tiled);
    const double iou =
      mesh_truth::iou(inkOfSvg(dir.path("one.svg")), inkOfSvg(dir.path("tiles.svg")), 2);
    EXPECT_GE(iou, 0.8) << style;
    // Lines hidden by another batch's surface are cut: as much ink as one piece's, not more.
    const double one = svgPaths(dir.path("one.svg")).second,
                 tiles = svgPaths(dir.path("tiles.svg")).second;
    EXPECT_NEAR(tiles / one, 1.0, 0.1) << style;
  }
  EXPECT_GE(tilesIn(dir.path("s.json")), 8);
}

TEST(TiledOutputs, AFullDiskLeavesNoSvgAndNothingInTheTemporaryDirectory)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const std::string svg = dir.path("p.svg");
  for (const char* limit :
       { "1", "600", "3000" }) { // the bins, the frames and strokes kept, the SVG
    const ToolRun r =
      runCommand("trap '' XFSZ; ulimit -f " + std::string(limit) + "; " + tool + " " + input +
                 " -q --tile-size 0.05 --temp-dir " + dir.dir() + " --svg " + svg);
    EXPECT_EQ(r.code, 10) << limit << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(exists(svg));
    EXPECT_TRUE(temporaries(dir).empty()) << limit;
  }
}

namespace {

/** A file system of `megabytes` at `dir` while it lives (tmpfs: where mounting is permitted). */
struct SmallDisk
{
  std::string dir;
  bool mounted = false;
  SmallDisk(const std::string& d, int megabytes)
    : dir(d)
  {
    ::mkdir(dir.c_str(), 0700);
    mounted =
      runCommand("mount -t tmpfs -o size=" + std::to_string(megabytes) + "m tmpfs " + dir).code ==
      0;
  }
  ~SmallDisk()
  {
    if (mounted)
      runCommand("umount " + dir);
    ::rmdir(dir.c_str());
  }
};

} // namespace

TEST(TiledOutputs, TheRunGivesItsScratchFilesBackAsItGoes)
{
  // The bins go once the points are nodes, the tiles' frames after the rounds, each bucket of
  // rows as it is written: bun_zipper's VTP in 5 cm tiles fits in 4 MB of temporary space, which
  // the bins, frames and buckets kept together to the end would not. Needs a tmpfs (root in a
  // container).
  const TempDir dir;
  const SmallDisk temp(dir.path("temp"), 4), out(dir.path("out"), 64);
  if (!temp.mounted || !out.mounted)
    GTEST_SKIP() << "this process cannot mount a tmpfs";
  const ToolRun r = runCommand(tool + " " + test_clouds::dataPath("bun_zipper.ply") +
                               " -q --tile-size 0.05 --temp-dir " + temp.dir + " -o " + out.dir +
                               "/r.vtp");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(exists(out.dir + "/r.vtp"));
}

TEST(TiledOutputs, AFullDiskUnderTheWritersOwnFilesLeavesNothing)
{
  // Where the temporary directory fills while the run keeps its own rows, while the writers keep
  // the level of detail's points or the picture's frames, and where the output's own disk is full
  // when the file is put together. The run gives its scratch files back before the writers start,
  // so a writer's files fill the disk first only where they outgrow the run's: the level of
  // detail's, and the picture's frames of a cloud with many rows without a point (the run keeps
  // only points). Needs a tmpfs, which only a process allowed to mount (root in a container) can
  // make.
  const TempDir dir;
  const std::string bunny = test_clouds::dataPath("bun_zipper.ply");
  const auto points = quality_clouds::randomResampling(bunny, 20000, 3);
  pcl::PointCloud<pcl::PointXYZ> holes = *points; // 20,000 points and 100,000 rows without one
  holes.resize(120000, pcl::PointXYZ(std::nanf(""), std::nanf(""), std::nanf("")));
  holes.is_dense = false;
  const std::string with_holes = dir.path("holes.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(with_holes, holes), 0);
  struct Case
  {
    int temp_mb, out_mb;
    std::string input, output;
    const char* says; ///< the stage the sentence names
  };
  for (const Case& c : { Case{ 3, 0, bunny, "-o r.vtp", "temporary file" },
                         Case{ 4, 0, bunny, "-o r.ply --lod 1", "level of detail" },
                         Case{ 6, 0, with_holes, "--svg r.svg", "picture's frames" },
                         Case{ 0, 1, bunny, "-o r.vtp", "cannot write" },
                         Case{ 0, 1, bunny, "-o r.ply --lod 1", "cannot write" } }) {
    // A size of 0: large enough (64 MB).
    const SmallDisk temp(dir.path("temp"), c.temp_mb > 0 ? c.temp_mb : 64),
      out(dir.path("out"), c.out_mb > 0 ? c.out_mb : 64);
    if (!temp.mounted || !out.mounted)
      GTEST_SKIP() << "this process cannot mount a tmpfs";
    const std::size_t name = c.output.find(' ') + 1;
    const std::string made = out.dir + "/" + c.output.substr(name, c.output.find(' ', name) - name);
    const std::string output = c.output.substr(0, name) + out.dir + "/" + c.output.substr(name);
    const ToolRun r = runCommand(tool + " " + c.input + " -q --tile-size 0.05 --temp-dir " +
                                 temp.dir + " " + output);
    EXPECT_EQ(r.code, 10) << output << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << r.err;
    EXPECT_FALSE(exists(made)) << made;
    EXPECT_EQ(runCommand("find " + temp.dir + " " + out.dir + " -mindepth 1 | grep -q .").code, 1)
      << output << ": something stayed behind";
  }
}

TEST(TiledOutputs, TheVtpLodAndSvgDoNotDependOnTheThreads)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  for (const char* threads : { "1", "2" }) {
    const std::string t = threads;
    run(input,
        "--tile-size 0.03 --memory 0.01 --threads " + t + " --lod 1 -o " +
          dir.path("t" + t + ".vtp") + " --svg " + dir.path("t" + t + ".svg"));
  }
  EXPECT_FALSE(read(dir.path("t1.vtp")).empty());
  EXPECT_TRUE(read(dir.path("t1.vtp")) == read(dir.path("t2.vtp")));
  EXPECT_TRUE(read(dir.path("t1.svg")) == read(dir.path("t2.svg")));
}

TEST(TiledOutputs, ARunAskingForAVtpLodOrSvgBeyondItsMemoryTilesItself)
{
  const TempDir dir;
  const std::string stats = dir.path("s.json");
  run(test_clouds::dataPath("bun_zipper.ply"),
      "--memory 0.01 --lod 1 -o " + dir.path("r.vtp") + " --svg " + dir.path("p.svg") +
        " --stats " + stats);
  EXPECT_NE(read(stats).find("\"automatic_tiles\": true"), std::string::npos);
  EXPECT_GT(tilesIn(stats), 1);
  EXPECT_GT(readVtp(dir.path("r.vtp"))->GetNumberOfLines(), 0);
  EXPECT_GT(svgPaths(dir.path("p.svg")).first, 0u);
}

TEST(TiledOutputs, NanAndRepeatedRowsInOneTileGiveTheOnePiecesFiles)
{
  // A row of NaN is no point, a point given in several rows is one (its later rows take its
  // frame): with and without given normals, the PLY, the --lod PLY and the VTP of one tile are
  // the one piece's.
  const TempDir dir;
  for (const bool normals : { false, true }) {
    const std::string input = messyBunny(dir, normals);
    const std::string with = normals ? " (given normals)" : "";
    for (const char* lod : { "", " --lod 1" }) {
      run(input, "-o " + dir.path("one.ply") + lod + " --frames " + dir.path("one.pcd"));
      run(input,
          "-o " + dir.path("tile.ply") + lod + " --frames " + dir.path("tile.pcd") +
            " --tile-size 10");
      EXPECT_FALSE(read(dir.path("one.ply")).empty());
      EXPECT_TRUE(read(dir.path("one.ply")) == read(dir.path("tile.ply"))) << lod << with;
      EXPECT_EQ(framesDiffer(dir.path("one.pcd"), dir.path("tile.pcd")), 0u) << lod << with;
    }
    for (const char* lod : { "", " --lod 1" }) {
      run(input, "-o " + dir.path("one.vtp") + lod);
      run(input, "-o " + dir.path("tile.vtp") + lod + " --tile-size 10");
      const auto one = readVtp(dir.path("one.vtp")), tile = readVtp(dir.path("tile.vtp"));
      ASSERT_GT(one->GetNumberOfPoints(), 15000) << lod << with;
      expectTheSameVtp(*one, *tile, *lod != 0);
    }
  }
}

TEST(TiledOutputs, AVtpOfManyTilesHoldsItsRowsPointsAndFrames)
{
  // With NaN and repeated rows, with and without given normals: the VTP's points are the rows
  // with a point of their own (finite, not an earlier row's point again), in row order; their
  // Normals, u, v and scale are those rows' frames in the --frames of the same run; its lines
  // run through the PLY's ribbons. In the frames, a NaN row has no frame and a repeated row
  // its first row's.
  const TempDir dir;
  for (const bool normals : { false, true }) {
    const std::string input = messyBunny(dir, normals);
    const std::string with = normals ? " (given normals)" : "";
    const std::string tiles = " --tile-size 0.03 --stats " + dir.path("s.json");
    run(input, "-o " + dir.path("t.vtp") + " --frames " + dir.path("f.pcd") + tiles);
    run(input, "-o " + dir.path("t.ply") + tiles);
    EXPECT_GE(tilesIn(dir.path("s.json")), 8);
    pcl::PointCloud<pcl::PointNormal> rows;
    pcl::PointCloud<pcl::PointXYZ> xyz;
    ASSERT_EQ(normals ? pcl::io::loadPCDFile(input, rows) : pcl::io::loadPCDFile(input, xyz), 0);
    if (!normals)
      pcl::copyPointCloud(xyz, rows);
    pcl::PointCloud<pcl_ribbons::RibbonFrame> f;
    ASSERT_EQ(pcl::io::loadPCDFile(dir.path("f.pcd"), f), 0);
    ASSERT_EQ(f.size(), rows.size());
    std::map<std::array<float, 3>, std::size_t> first; // a point's first row
    std::vector<std::size_t> own;
    std::size_t nan_framed = 0, copies_differ = 0, links_off = 0, given_off = 0;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const pcl_ribbons::RibbonFrame& r = f[i];
      if (!std::isfinite(rows[i].x)) { // no frame, and links to itself only
        nan_framed += r.valid || std::isfinite(r.normal_x);
        for (const int l : { r.left, r.right, r.up, r.down })
          links_off += l != static_cast<int>(i);
        continue;
      }
      for (const int l : { r.left, r.right, r.up, r.down })
        links_off += l < 0 || static_cast<std::size_t>(l) >= rows.size() ||
                     !std::isfinite(rows[static_cast<std::size_t>(l)].x);
      const std::array<float, 3> p{ rows[i].x, rows[i].y, rows[i].z };
      const auto [it, fresh] = first.emplace(p, i);
      const pcl_ribbons::RibbonFrame& q = f[it->second];
      if (fresh)
        own.push_back(i);
      else
        copies_differ += std::memcmp(q.data_n, r.data_n, 3 * sizeof(float)) != 0 ||
                         std::memcmp(q.data_u, r.data_u, 3 * sizeof(float)) != 0 ||
                         q.left != r.left || q.valid != r.valid;
      const Eigen::Vector3f given = rows[i].getNormalVector3fMap();
      if (normals && r.valid && given.norm() > 0.f)
        given_off += std::abs(r.getNormalVector3fMap().dot(given)) < 0.9999f;
    }
    EXPECT_EQ(nan_framed, 0u) << with;
    EXPECT_EQ(copies_differ, 0u) << with;
    EXPECT_EQ(links_off, 0u) << with;
    EXPECT_EQ(given_off, 0u) << with;
    const auto vtp = readVtp(dir.path("t.vtp"));
    ASSERT_EQ(static_cast<std::size_t>(vtp->GetNumberOfPoints()), own.size()) << with;
    vtkDataArray* normal = vtp->GetPointData()->GetArray("Normals");
    vtkDataArray* u = vtp->GetPointData()->GetArray("u");
    vtkDataArray* v = vtp->GetPointData()->GetArray("v");
    vtkDataArray* scale = vtp->GetPointData()->GetArray("scale");
    ASSERT_TRUE(normal && u && v && scale);
    std::size_t wrong = 0;
    const auto same = [](vtkDataArray& a, vtkIdType j, const float* x) {
      for (int c = 0; c < a.GetNumberOfComponents(); ++c) {
        const float y = float(a.GetComponent(j, c));
        if (std::memcmp(&x[c], &y, sizeof y) != 0)
          return false;
      }
      return true;
    };
    for (std::size_t j = 0; j < own.size(); ++j) {
      const auto id = static_cast<vtkIdType>(j);
      const pcl::PointNormal& p = rows[own[j]];
      const pcl_ribbons::RibbonFrame& r = f[own[j]];
      wrong += at(*vtp, id) != std::array<float, 3>{ p.x, p.y, p.z };
      wrong += !same(*normal, id, &r.normal_x) + !same(*u, id, &r.u_x) + !same(*v, id, &r.v_x) +
               !same(*scale, id, &r.scale);
    }
    EXPECT_EQ(wrong, 0u) << with;
    EXPECT_EQ(linesOffThePly(*vtp, pcl_ribbons::loadRibbonsPLY(dir.path("t.ply"))), 0u) << with;
  }
}

TEST(TiledOutputs, LodOfManyTilesWithNanAndRepeatedRowsIsAPartitionAndItsVtpThePlys)
{
  // The level of detail reads its ribbons' rows only: NaN and repeated rows are in none. Its
  // VTP holds the PLY's coarse points and ribbons, with and without given normals.
  const TempDir dir;
  for (const bool normals : { false, true }) {
    const std::string input = messyBunny(dir, normals);
    const std::string with = normals ? " (given normals)" : "";
    const std::string lod = " --lod 1 --tile-size 0.03 --memory 0.02 --stats " + dir.path("s.json");
    run(input, "-o " + dir.path("lod.ply") + lod);
    EXPECT_GE(tilesIn(dir.path("s.json")), 8);
    const std::size_t vertices = expectAPartition(dir.path("lod.ply"));
    const std::string stats = read(dir.path("s.json"));
    const std::size_t at_points = stats.find("\"lod_points\": ");
    ASSERT_NE(at_points, std::string::npos);
    EXPECT_EQ(std::stod(stats.substr(at_points + 14)), double(vertices)) << with;
    run(input, "-o " + dir.path("lod.vtp") + lod);
    const auto vtp = readVtp(dir.path("lod.vtp"));
    const pcl_ribbons::RibbonFileContents ply = pcl_ribbons::loadRibbonsPLY(dir.path("lod.ply"));
    ASSERT_EQ(static_cast<std::size_t>(vtp->GetNumberOfPoints()), vertices) << with;
    std::size_t wrong = 0;
    for (std::size_t i = 0; i < vertices; ++i) {
      const Eigen::Vector3f& x = ply.graph.xyz[static_cast<std::size_t>(ply.graph.node[i])];
      wrong += at(*vtp, static_cast<vtkIdType>(i)) != std::array<float, 3>{ x.x(), x.y(), x.z() };
    }
    EXPECT_EQ(wrong, 0u) << with;
    EXPECT_EQ(linesOffThePly(*vtp, ply), 0u) << with;
  }
}
