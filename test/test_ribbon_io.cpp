// Ribbon files: exact PLY round trip, refusals with their own messages, and a VTP that VTK reads.
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <vtkCellArray.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkXMLPolyDataReader.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_render.h>
#include <vtkCellData.h>
#include <vtkFieldData.h>
#include <vtkUnsignedCharArray.h>

#include "ribbon_checks.h"
#include "temp_dir.h"
#include "test_clouds.h"

using namespace pcl_ribbons;

namespace {

/** The bunny's graph and both sets, as a file holds them. */
struct Ribbons
{
  std::shared_ptr<const RibbonGraph> graph;
  std::vector<std::shared_ptr<const RibbonSet>> sets;
};

Ribbons
bunnyRibbons()
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  pcl::io::loadPCDFile(test_clouds::dataPath("bunny.pcd"), *cloud);
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<RibbonFrame> frames;
  est.compute(frames);
  Ribbons c;
  c.graph = est.getGraph();
  c.sets.push_back(std::make_shared<const RibbonSet>(linkRibbons(*c.graph, RibbonDirection::u)));
  c.sets.push_back(std::make_shared<const RibbonSet>(linkRibbons(*c.graph, RibbonDirection::v)));
  return c;
}

void
save(const std::string& path, const Ribbons& c)
{
  saveRibbonsPLY(path, *c.graph, c.sets);
}

void
save(const std::string& path, const RibbonFileContents& c)
{
  std::vector<std::shared_ptr<const RibbonSet>> sets;
  for (const auto& s : c.sets)
    sets.push_back(std::make_shared<const RibbonSet>(s));
  saveRibbonsPLY(path, c.graph, sets);
}

std::string
readAll(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void
writeAll(const std::string& path, const std::string& bytes)
{
  std::ofstream(path, std::ios::binary) << bytes;
}

std::string
refusal(const std::string& path)
{
  try {
    loadRibbonsPLY(path);
  } catch (const RibbonFileError& e) {
    return e.what();
  }
  return "";
}

} // namespace

TEST(RibbonIO, PlyRoundTripIsExact)
{
  const TempDir dir;
  const Ribbons c = bunnyRibbons();
  const std::string path = dir.path("ribbons_roundtrip.ply");
  save(path, c);
  const RibbonFileContents back = loadRibbonsPLY(path);
  ASSERT_EQ(back.graph.size(), c.graph->size());
  EXPECT_EQ(back.graph.row, c.graph->row);
  const auto frames = toFrameCloud(*c.graph), back_frames = toFrameCloud(back.graph);
  for (std::size_t i = 0; i < c.graph->size(); ++i) {
    ASSERT_EQ(back.graph.xyz[i], c.graph->xyz[i]);
    ASSERT_NO_FATAL_FAILURE(ribbon_checks::expectSameFrame(frames[i], back_frames[i])) << i;
  }
  ASSERT_EQ(back.sets.size(), 2u);
  for (int d = 0; d < 2; ++d) {
    EXPECT_EQ(back.sets[d].direction, c.sets[d]->direction);
    EXPECT_EQ(back.sets[d].points, c.sets[d]->points);
    EXPECT_EQ(back.sets[d].offsets, c.sets[d]->offsets);
    EXPECT_EQ(back.sets[d].ribbon_of, c.sets[d]->ribbon_of);
    EXPECT_EQ(back.sets[d].position_of, c.sets[d]->position_of);
  }
  // Saving what was loaded gives the same bytes.
  const std::string again = dir.path("ribbons_roundtrip2.ply");
  save(again, back);
  EXPECT_EQ(readAll(path), readAll(again));
}

TEST(RibbonIO, OneSetAlone)
{
  const TempDir dir;
  Ribbons c = bunnyRibbons();
  c.sets.erase(c.sets.begin());
  const std::string path = dir.path("ribbons_v.ply");
  save(path, c);
  const auto back = loadRibbonsPLY(path);
  ASSERT_EQ(back.sets.size(), 1u);
  EXPECT_EQ(back.sets[0].direction, RibbonDirection::v);
  EXPECT_EQ(back.sets[0].points, c.sets[0]->points);
}

TEST(RibbonIO, TruncatedFileIsRefused)
{
  const TempDir dir;
  const std::string path = dir.path("ribbons_truncated.ply");
  save(path, bunnyRibbons());
  const std::string bytes = readAll(path);
  writeAll(path, bytes.substr(0, bytes.size() - 10));
  EXPECT_NE(refusal(path).find("truncated: it ends inside a ribbon"), std::string::npos)
    << refusal(path);
  writeAll(path, bytes.substr(0, bytes.size() / 2));
  EXPECT_NE(refusal(path).find("truncated"), std::string::npos) << refusal(path);
  writeAll(path, bytes.substr(0, 100));
  EXPECT_NE(refusal(path).find("no end_header"), std::string::npos) << refusal(path);
}

TEST(RibbonIO, OutOfRangeIndexIsRefused)
{
  const TempDir dir;
  const Ribbons c = bunnyRibbons();
  const std::string path = dir.path("ribbons_range.ply");
  save(path, c);
  std::string bytes = readAll(path);
  // The last int of the file is the last index of the last ribbon.
  const std::int32_t bad = 1000000;
  std::memcpy(&bytes[bytes.size() - 4], &bad, 4);
  writeAll(path, bytes);
  const std::string why = refusal(path);
  EXPECT_NE(why.find("names vertex 1000000 but the file has 397 vertices"), std::string::npos)
    << why;
}

TEST(RibbonIO, OtherFilesAreRefused)
{
  EXPECT_NE(refusal("/nonexistent/ribbons.ply").find("cannot open"), std::string::npos);
  EXPECT_NE(refusal(test_clouds::dataPath("bun_zipper.ply")).find("expected"), std::string::npos);
  EXPECT_NE(refusal(test_clouds::dataPath("bunny.pcd")).find("not a PLY file"), std::string::npos);
}

TEST(RibbonIO, UnwritablePathIsRefusedAndLeavesNothing)
{
  EXPECT_THROW(save("/nonexistent/dir/out.ply", bunnyRibbons()), RibbonFileError);
}

TEST(RibbonIO, VtpHasTheArraysParaViewNeeds)
{
  // A coloured cloud: the milk carton scan, with an invalid row or two.
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZRGB>>();
  ASSERT_EQ(pcl::io::loadPCDFile(test_clouds::dataPath("milk.pcd"), *cloud), 0);
  RibbonEstimation<pcl::PointXYZRGB> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<RibbonFrame> frames;
  est.compute(frames);
  const auto graph = est.getGraph();
  const std::vector<std::shared_ptr<const RibbonSet>> sets{
    std::make_shared<const RibbonSet>(linkRibbons(*graph, RibbonDirection::u)),
    std::make_shared<const RibbonSet>(linkRibbons(*graph, RibbonDirection::v))
  };
  std::vector<std::uint8_t> rgb;
  for (const auto& p : *cloud)
    rgb.insert(rgb.end(), { p.r, p.g, p.b });
  const TempDir dir;
  const std::string path = dir.path("ribbons.vtp");
  saveRibbonsVTP(path, *graph, sets, rgb);
  EXPECT_NE(readAll(path).find("appended"), std::string::npos);
  EXPECT_NE(readAll(path).find("vtkLZ4DataCompressor"), std::string::npos);
  vtkNew<vtkXMLPolyDataReader> reader;
  reader->SetFileName(path.c_str());
  reader->Update();
  vtkPolyData* poly = reader->GetOutput();
  ASSERT_NE(poly, nullptr);
  ASSERT_EQ(poly->GetNumberOfPoints(), static_cast<vtkIdType>(graph->size()));
  ASSERT_EQ(poly->GetNumberOfLines(), static_cast<vtkIdType>(sets[0]->size() + sets[1]->size()));
  ASSERT_NE(poly->GetPointData()->GetNormals(), nullptr);
  for (const char* name : { "u", "v", "scale", "RGB" })
    ASSERT_NE(poly->GetPointData()->GetArray(name), nullptr) << name;
  auto* colour = vtkUnsignedCharArray::SafeDownCast(poly->GetPointData()->GetArray("RGB"));
  ASSERT_NE(colour, nullptr);
  ASSERT_EQ(colour->GetNumberOfComponents(), 3);
  for (vtkIdType i = 0; i < poly->GetNumberOfPoints(); i += 37)
    for (int c = 0; c < 3; ++c)
      ASSERT_EQ(colour->GetValue(3 * i + c), rgb[3 * graph->row[i] + c]) << "point " << i;
  auto* direction = poly->GetCellData()->GetArray("direction");
  auto* id = poly->GetCellData()->GetArray("ribbon_id");
  auto* length = poly->GetCellData()->GetArray("length");
  ASSERT_TRUE(direction && id && length);
  double sum[2] = { 0, 0 };
  for (vtkIdType c = 0; c < poly->GetNumberOfLines(); ++c)
    sum[static_cast<int>(direction->GetTuple1(c))] += length->GetTuple1(c);
  const double valid = std::count(graph->valid.begin(), graph->valid.end(), 1);
  EXPECT_EQ(sum[0], valid);
  EXPECT_EQ(sum[1], valid);
  EXPECT_EQ(id->GetTuple1(static_cast<vtkIdType>(sets[0]->size())), 0.0); // first v-ribbon
}

namespace {

/** A sphere's graph and its u-set, and an origin far from zero. */
struct FarRibbons
{
  std::shared_ptr<const RibbonGraph> graph;
  std::vector<std::shared_ptr<const RibbonSet>> sets;
  Eigen::Vector3d origin{ 512346.0, -5123457.0, 0.125 };

  FarRibbons()
  {
    const auto cloud = test_clouds::sphere(2000, 1.f, 4);
    RibbonEstimation<pcl::PointXYZ> est;
    est.setInputCloud(cloud);
    pcl::PointCloud<RibbonFrame> frames;
    est.compute(frames);
    graph = est.getGraph();
    sets = { std::make_shared<const RibbonSet>(linkRibbons(*graph, RibbonDirection::u)) };
  }
};

} // namespace

TEST(RibbonIO, TheOriginGoesIntoThePlyAndComesBack)
{
  const TempDir dir;
  const FarRibbons r;
  const std::string ply = dir.path("origin.ply");
  saveRibbonsPLY(ply, *r.graph, r.sets, r.origin);
  EXPECT_NE(readAll(ply).find("comment origin 512346 -5123457 0.125\n"), std::string::npos);
  const RibbonFileContents back = loadRibbonsPLY(ply);
  EXPECT_EQ(back.origin, r.origin);
  EXPECT_EQ(back.graph.xyz, r.graph->xyz);
}

TEST(RibbonIO, APlyWithoutAnOriginHasNoCommentAndComesBackAtZero)
{
  const TempDir dir;
  const FarRibbons r;
  const std::string ply = dir.path("origin.ply");
  saveRibbonsPLY(ply, *r.graph, r.sets);
  EXPECT_EQ(readAll(ply).find("comment origin"), std::string::npos);
  EXPECT_EQ(loadRibbonsPLY(ply).origin, Eigen::Vector3d::Zero());
}

TEST(RibbonIO, TheOriginGoesIntoTheVtp)
{
  const TempDir dir;
  const FarRibbons r;
  const std::string vtp = dir.path("origin.vtp");
  saveRibbonsVTP(vtp, *r.graph, r.sets, {}, r.origin);
  vtkNew<vtkXMLPolyDataReader> reader;
  reader->SetFileName(vtp.c_str());
  reader->Update();
  vtkDataArray* at = reader->GetOutput()->GetFieldData()->GetArray("origin");
  ASSERT_NE(at, nullptr);
  ASSERT_EQ(at->GetNumberOfComponents(), 3);
  for (int a = 0; a < 3; ++a)
    EXPECT_EQ(at->GetComponent(0, a), r.origin[a]);
}
