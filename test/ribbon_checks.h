// Invariants every ribbon set must keep, shared by the linker and decimator tests.
#pragma once

#include <gtest/gtest.h>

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

} // namespace ribbon_checks
