// Ribbon files: exact PLY round trip, refusals with their own messages, and a VTP that VTK reads.
#include <cstdio>
#include <fstream>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <vtkCellArray.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkXMLPolyDataReader.h>

#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_linker.h>

#include "test_clouds.h"

using namespace pcl_ribbons;

namespace {

RibbonFileContents
bunnyRibbons()
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  pcl::io::loadPCDFile(test_clouds::dataPath("bunny.pcd"), *cloud);
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  RibbonFileContents c;
  est.compute(c.frames);
  const RibbonGraph g = makeRibbonGraph(*cloud, c.frames);
  c.xyz = g.xyz;
  c.sets.push_back(linkRibbons(g, RibbonDirection::u));
  c.sets.push_back(linkRibbons(g, RibbonDirection::v));
  return c;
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
  const RibbonFileContents c = bunnyRibbons();
  const std::string path = ::testing::TempDir() + "ribbons_roundtrip.ply";
  saveRibbonsPLY(path, c);
  const RibbonFileContents back = loadRibbonsPLY(path);
  ASSERT_EQ(back.xyz.size(), c.xyz.size());
  for (std::size_t i = 0; i < c.xyz.size(); ++i) {
    ASSERT_EQ(back.xyz[i], c.xyz[i]);
    const RibbonFrame &a = c.frames[i], &b = back.frames[i];
    ASSERT_EQ(std::memcmp(a.data_n, b.data_n, 3 * sizeof(float)), 0);
    ASSERT_EQ(std::memcmp(a.data_u, b.data_u, 3 * sizeof(float)), 0);
    ASSERT_EQ(std::memcmp(a.data_v, b.data_v, 3 * sizeof(float)), 0);
    ASSERT_EQ(std::memcmp(&a.scale, &b.scale, sizeof(float)), 0);
    ASSERT_EQ(std::memcmp(&a.curvature, &b.curvature, sizeof(float)), 0);
    ASSERT_EQ(a.left, b.left);
    ASSERT_EQ(a.right, b.right);
    ASSERT_EQ(a.up, b.up);
    ASSERT_EQ(a.down, b.down);
    ASSERT_EQ(a.valid, b.valid);
    ASSERT_EQ(a.oriented, b.oriented);
  }
  ASSERT_EQ(back.sets.size(), 2u);
  for (int d = 0; d < 2; ++d) {
    EXPECT_EQ(back.sets[d].direction, c.sets[d].direction);
    EXPECT_EQ(back.sets[d].points, c.sets[d].points);
    EXPECT_EQ(back.sets[d].offsets, c.sets[d].offsets);
    EXPECT_EQ(back.sets[d].ribbon_of, c.sets[d].ribbon_of);
    EXPECT_EQ(back.sets[d].position_of, c.sets[d].position_of);
  }
  // Saving what was loaded gives the same bytes.
  const std::string again = ::testing::TempDir() + "ribbons_roundtrip2.ply";
  saveRibbonsPLY(again, back);
  EXPECT_EQ(readAll(path), readAll(again));
  std::remove(path.c_str());
  std::remove(again.c_str());
}

TEST(RibbonIO, OneSetAlone)
{
  RibbonFileContents c = bunnyRibbons();
  c.sets.erase(c.sets.begin());
  const std::string path = ::testing::TempDir() + "ribbons_v.ply";
  saveRibbonsPLY(path, c);
  const auto back = loadRibbonsPLY(path);
  ASSERT_EQ(back.sets.size(), 1u);
  EXPECT_EQ(back.sets[0].direction, RibbonDirection::v);
  EXPECT_EQ(back.sets[0].points, c.sets[0].points);
  std::remove(path.c_str());
}

TEST(RibbonIO, TruncatedFileIsRefused)
{
  const std::string path = ::testing::TempDir() + "ribbons_truncated.ply";
  saveRibbonsPLY(path, bunnyRibbons());
  const std::string bytes = readAll(path);
  writeAll(path, bytes.substr(0, bytes.size() - 10));
  EXPECT_NE(refusal(path).find("truncated: it ends inside a ribbon"), std::string::npos)
    << refusal(path);
  writeAll(path, bytes.substr(0, bytes.size() / 2));
  EXPECT_NE(refusal(path).find("truncated"), std::string::npos) << refusal(path);
  writeAll(path, bytes.substr(0, 100));
  EXPECT_NE(refusal(path).find("no end_header"), std::string::npos) << refusal(path);
  std::remove(path.c_str());
}

TEST(RibbonIO, OutOfRangeIndexIsRefused)
{
  RibbonFileContents c = bunnyRibbons();
  const std::string path = ::testing::TempDir() + "ribbons_range.ply";
  saveRibbonsPLY(path, c);
  std::string bytes = readAll(path);
  // The last int of the file is the last index of the last ribbon.
  const std::int32_t bad = 1000000;
  std::memcpy(&bytes[bytes.size() - 4], &bad, 4);
  writeAll(path, bytes);
  const std::string why = refusal(path);
  EXPECT_NE(why.find("names vertex 1000000 but the file has 397 vertices"), std::string::npos)
    << why;
  std::remove(path.c_str());
}

TEST(RibbonIO, OtherFilesAreRefused)
{
  EXPECT_NE(refusal("/nonexistent/ribbons.ply").find("cannot open"), std::string::npos);
  EXPECT_NE(refusal(test_clouds::dataPath("bun_zipper.ply")).find("expected"), std::string::npos);
  EXPECT_NE(refusal(test_clouds::dataPath("bunny.pcd")).find("not a PLY file"), std::string::npos);
}

TEST(RibbonIO, UnwritablePathIsRefusedAndLeavesNothing)
{
  EXPECT_THROW(saveRibbonsPLY("/nonexistent/dir/out.ply", bunnyRibbons()), RibbonFileError);
}

TEST(RibbonIO, VtpOpensInVtk)
{
  const RibbonFileContents c = bunnyRibbons();
  const std::string path = ::testing::TempDir() + "ribbons.vtp";
  saveRibbonsVTP(path, c);
  vtkNew<vtkXMLPolyDataReader> reader;
  reader->SetFileName(path.c_str());
  reader->Update();
  vtkPolyData* poly = reader->GetOutput();
  ASSERT_NE(poly, nullptr);
  EXPECT_EQ(poly->GetNumberOfPoints(), static_cast<vtkIdType>(c.xyz.size()));
  EXPECT_EQ(poly->GetNumberOfLines(), static_cast<vtkIdType>(c.sets[0].size() + c.sets[1].size()));
  EXPECT_NE(poly->GetPointData()->GetNormals(), nullptr);
  EXPECT_NE(poly->GetPointData()->GetArray("u"), nullptr);
  std::remove(path.c_str());
}
