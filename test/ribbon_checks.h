// Invariants every ribbon set must keep, shared by the linker and decimator tests.
#pragma once

#include <gtest/gtest.h>

#include <cstring>

#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_graph.h>

namespace ribbon_checks {

/** Every valid point in exactly one ribbon, invalid points in none, maps consistent. */
inline void
expectPartition(const pcl_ribbons::RibbonSet& set, const pcl_ribbons::RibbonGraph& g)
{
  std::vector<int> seen(g.size(), 0);
  for (std::size_t r = 0; r < set.size(); ++r) {
    const auto rib = set[r];
    ASSERT_GT(rib.size(), 0u);
    for (std::size_t i = 0; i < rib.size(); ++i) {
      const auto p = rib[i];
      ASSERT_GE(p, 0);
      ASSERT_LT(static_cast<std::size_t>(p), g.size());
      ++seen[p];
      ASSERT_EQ(set.ribbon_of[p], static_cast<int>(r));
      ASSERT_EQ(set.position_of[p], static_cast<int>(i));
    }
  }
  for (std::size_t p = 0; p < g.size(); ++p) {
    ASSERT_EQ(seen[p], g.valid[p] ? 1 : 0) << "point " << p;
    if (!g.valid[p]) {
      ASSERT_EQ(set.ribbon_of[p], -1);
    }
  }
}

/** Consecutive points are linked: one is a Left/Right (u) or Up/Down (v) of the other. */
inline void
expectLinkedSteps(const pcl_ribbons::RibbonSet& set, const pcl_ribbons::RibbonGraph& g)
{
  const auto& a = g.first(set.direction);
  const auto& b = g.second(set.direction);
  for (std::size_t r = 0; r < set.size(); ++r) {
    const auto rib = set[r];
    for (std::size_t i = 0; i + 1 < rib.size(); ++i) {
      const auto p = rib[i], q = rib[i + 1];
      ASSERT_TRUE(a[p] == q || b[p] == q || a[q] == p || b[q] == p)
        << "ribbon " << r << " steps from " << p << " to " << q << " without a link";
    }
  }
}

/**
 * The same frame to the bit (NaN where there is none): normal, u, v, H_p, curvature, the four
 * links, valid and oriented, what a ribbons PLY holds (not k1, k2). Fatal on the first difference:
 * call it in ASSERT_NO_FATAL_FAILURE.
 */
inline void
expectSameFrame(const pcl_ribbons::RibbonFrame& a, const pcl_ribbons::RibbonFrame& b)
{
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

} // namespace ribbon_checks
