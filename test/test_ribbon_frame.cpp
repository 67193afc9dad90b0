// The RibbonFrame point type: registered fields, PCD round trip, and next_LR / next_UD.
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/ribbon_frame.h>

#include "temp_dir.h"

using pcl_ribbons::index_t;
using pcl_ribbons::RibbonFrame;

TEST(RibbonFrame, FieldNamesAreTheInterface)
{
  std::string names = pcl::getFieldsList(pcl::PointCloud<RibbonFrame>());
  EXPECT_EQ(
    names,
    "normal_x normal_y normal_z u_x u_y u_z v_x v_y v_z scale curvature k1 k2 left right up "
    "down valid oriented");
}

TEST(RibbonFrame, PcdRoundTripIsExact)
{
  pcl::PointCloud<RibbonFrame> cloud;
  for (int i = 0; i < 7; ++i) {
    RibbonFrame f;
    f.normal_x = 0.1f * i;
    f.normal_y = -0.25f;
    f.normal_z = 1.f / (i + 1);
    f.u_x = 1.f;
    f.u_y = 2.f * i;
    f.u_z = -3.f;
    f.v_x = 0.5f;
    f.v_y = -0.5f;
    f.v_z = i;
    f.scale = 0.01f * i;
    f.curvature = 0.002f;
    f.k1 = -3.5f * i;
    f.k2 = i == 3 ? std::numeric_limits<float>::quiet_NaN() : 0.25f;
    f.left = i > 0 ? i - 1 : i;
    f.right = i < 6 ? i + 1 : i;
    f.up = 100000 + i;
    f.down = -1;
    f.valid = static_cast<std::uint8_t>(i % 2);
    f.oriented = static_cast<std::uint8_t>(i % 3 == 0);
    cloud.push_back(f);
  }
  const TempDir dir;
  const std::string path = dir.path("ribbon_frame_roundtrip.pcd");
  for (const bool binary : { true, false }) {
    ASSERT_EQ(pcl::io::savePCDFile(path, cloud, binary), 0);
    pcl::PointCloud<RibbonFrame> back;
    ASSERT_EQ(pcl::io::loadPCDFile(path, back), 0);
    ASSERT_EQ(back.size(), cloud.size());
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      EXPECT_EQ(back[i].getNormalVector3fMap(), cloud[i].getNormalVector3fMap());
      EXPECT_EQ(back[i].getUVector3fMap(), cloud[i].getUVector3fMap());
      EXPECT_EQ(back[i].getVVector3fMap(), cloud[i].getVVector3fMap());
      EXPECT_EQ(back[i].scale, cloud[i].scale);
      EXPECT_EQ(back[i].curvature, cloud[i].curvature);
      EXPECT_EQ(back[i].k1, cloud[i].k1);
      if (i == 3)
        EXPECT_TRUE(std::isnan(back[i].k2));
      else
        EXPECT_EQ(back[i].k2, cloud[i].k2);
      EXPECT_EQ(back[i].left, cloud[i].left);
      EXPECT_EQ(back[i].right, cloud[i].right);
      EXPECT_EQ(back[i].up, cloud[i].up);
      EXPECT_EQ(back[i].down, cloud[i].down);
      EXPECT_EQ(back[i].valid, cloud[i].valid);
      EXPECT_EQ(back[i].oriented, cloud[i].oriented);
    }
  }
}

// Points on the x axis: 0 at x=0, 1 at x=1, 2 at x=2, 3 at x=1.1 (off to the side, y=1).
class NextAlong : public ::testing::Test
{
protected:
  std::vector<Eigen::Vector3f> xyz{ { 0, 0, 0 }, { 1, 0, 0 }, { 2, 0, 0 }, { 1.1f, 1, 0 } };
  std::vector<index_t> left{ 0, 0, 1, 3 };
  std::vector<index_t> right{ 1, 2, 2, 3 };

  /** next_LR of the graph with these positions and links. */
  index_t nextLR(index_t a, index_t b) const
  {
    pcl_ribbons::RibbonGraph g;
    g.resizeIdentity(xyz.size());
    g.xyz = xyz;
    g.left = left;
    g.right = right;
    g.up = g.down = { 0, 1, 2, 3 };
    return g.nextLR(a, b);
  }
};

TEST_F(NextAlong, FollowsTheLinkOppositeTheOneWeCameBy)
{
  EXPECT_EQ(nextLR(0, 1), 2); // Left(1) == 0 -> Right(1)
  EXPECT_EQ(nextLR(2, 1), 0); // Right(1) == 2 -> Left(1)
}

TEST_F(NextAlong, WithoutABackLinkTakesTheFarSide)
{
  // From 3 to 1: neither link of 1 is 3; Right(1) = 2 lies farther along (1 - 3) than Left(1) = 0.
  xyz[3] = { 0.f, 0.1f, 0.f };
  EXPECT_EQ(nextLR(3, 1), 2);
  xyz[3] = { 2.f, 0.1f, 0.f };
  EXPECT_EQ(nextLR(3, 1), 0);
}

TEST_F(NextAlong, StopsWhereTheOnlyWayOnTurnsBack)
{
  // At 2, Right(2) == 2 (no link) and Left(2) == 1. Coming from 3, between 1 and 2, going on to
  // 1 would turn back, so the walk stops at 2 itself; coming from beyond 2 it goes on to 1.
  xyz[3] = { 1.5f, 0.5f, 0.f };
  EXPECT_EQ(nextLR(3, 2), 2);
  xyz[3] = { 3.f, 0.f, 0.f };
  EXPECT_EQ(nextLR(3, 2), 1);
  EXPECT_EQ(nextLR(1, 2), 2); // Left(2) == 1 -> Right(2) == 2
}
