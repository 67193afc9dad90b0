// SVG export: valid XML, one path per visible stroke, hidden parts cut, and agreement with the PNG.
#include <sstream>

#include <gtest/gtest.h>
#include <tinyxml2.h>

#include <pcl_ribbons/ribbon_render.h>
#include <pcl_ribbons/svg_export.h>

#include "pipeline.h"
#include "test_clouds.h"

using namespace pcl_ribbons;

namespace {

/** Every path's points, parsed back from the document; fails the test on malformed XML. */
std::vector<std::vector<Eigen::Vector2f>>
parsePaths(const std::string& svg)
{
  tinyxml2::XMLDocument doc;
  EXPECT_EQ(doc.Parse(svg.c_str()), tinyxml2::XML_SUCCESS) << doc.ErrorStr();
  const tinyxml2::XMLElement* root = doc.FirstChildElement("svg");
  EXPECT_NE(root, nullptr);
  std::vector<std::vector<Eigen::Vector2f>> paths;
  if (!root)
    return paths;
  const tinyxml2::XMLElement* g = root->FirstChildElement("g");
  for (const tinyxml2::XMLElement* p = g ? g->FirstChildElement("path") : nullptr; p;
       p = p->NextSiblingElement("path")) {
    EXPECT_GT(p->FloatAttribute("stroke-width"), 0.f);
    std::string d = p->Attribute("d");
    for (char& c : d)
      if (c == 'M' || c == 'L')
        c = ' ';
    std::istringstream in(d);
    std::vector<Eigen::Vector2f> pts;
    float x, y;
    while (in >> x >> y)
      pts.emplace_back(x, y);
    paths.push_back(pts);
  }
  return paths;
}

/** Three rows of ten points, spacing 1, ribbons along x; normals +z. */
StrokeSource
threeRows()
{
  auto graph = std::make_shared<RibbonGraph>();
  RibbonGraph& g = *graph;
  const int nx = 10, ny = 3;
  g.resizeIdentity(nx * ny);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int p = j * nx + i;
      g.xyz[p] = Eigen::Vector3f(static_cast<float>(i), 2.f * j, 0.f);
      g.left[p] = i > 0 ? p - 1 : p;
      g.right[p] = i + 1 < nx ? p + 1 : p;
      g.up[p] = g.down[p] = p;
      g.scale[p] = 1.f;
      g.valid[p] = 1;
      g.oriented[p] = 0;
      g.normal[p] = Eigen::Vector3f::UnitZ();
      g.u[p] = Eigen::Vector3f::UnitX();
      g.v[p] = Eigen::Vector3f::UnitY();
      g.curvature[p] = 0.f;
    }
  auto set = std::make_shared<RibbonSet>();
  set->reset(RibbonDirection::u, g.size());
  for (int j = 0; j < ny; ++j) {
    std::vector<index_t> rib;
    for (int i = 0; i < nx; ++i)
      rib.push_back(j * nx + i);
    set->append(rib.data(), rib.size());
  }
  return StrokeSource(graph, { set });
}

} // namespace

TEST(Svg, OnePathPerVisibleStroke)
{
  const StrokeSource src = threeRows();
  const Camera cam = Camera::fit(Eigen::Vector3f(4.5f, 2.f, 0.f), 6.f, 0.f, 30.f);
  StrokeParams style;
  style.style = StrokeStyle::shaded;
  SvgOptions o;
  o.width = o.height = 300;
  const auto paths = parsePaths(strokesToSVG(src, cam, style, o));
  ASSERT_EQ(paths.size(), 3u);
  // Ten ribbon points: nine segments, each drawn as two halves (each tested for visibility).
  for (const auto& p : paths)
    EXPECT_EQ(p.size(), 19u);

  style.style = StrokeStyle::hatching;
  style.tau = 0.99f; // nothing wide enough: no path at all
  EXPECT_TRUE(parsePaths(strokesToSVG(src, cam, style, o)).empty());
}

TEST(Svg, TheFarSideOfASphereIsCutAway)
{
  const StrokeSource src = pipeline::strokeSource(test_clouds::sphere(20000, 1.f, 5));
  const Camera cam = Camera::fit(Eigen::Vector3f::Zero(), 1.f);
  StrokeParams style;
  style.style = StrokeStyle::shaded; // every point has a width: only occlusion removes any
  SvgOptions o;
  o.width = o.height = 500;
  std::size_t drawn = 0;
  for (const auto& p : parsePaths(strokesToSVG(src, cam, style, o)))
    drawn += p.size();
  o.depth_tolerance = 1e9f; // nothing hidden
  std::size_t total = 0;
  for (const auto& p : parsePaths(strokesToSVG(src, cam, style, o)))
    total += p.size();
  // The camera sees a little less than half the sphere from 3.9 radii away.
  EXPECT_GT(drawn, 0.3 * total);
  EXPECT_LT(drawn, 0.55 * total);
}

namespace {

/**
 * A hatched sphere drawn as a PNG and as an SVG keeping strokes at least `min_width_px` wide
 * (400 x 400): the SVG's path points, and those with no ink in the PNG within 2 px.
 */
void
svgPointsWithoutInk(float min_width_px, std::size_t& points, std::size_t& without_ink)
{
  std::string why;
  ASSERT_TRUE(displayAvailable(&why)) << why << " This test needs one: run it under xvfb-run.";
  const StrokeSource src = pipeline::strokeSource(test_clouds::sphere(20000, 1.f, 5));
  const Camera cam = Camera::fit(Eigen::Vector3f::Zero(), 1.f, 30.f, 20.f);
  StrokeParams style;
  style.style = StrokeStyle::hatching;
  StrokeGeometry g;
  buildStrokes(src, cam, style, g);
  RenderOptions ro;
  ro.width = ro.height = 400;
  const Image png = renderImage({ { &g, Eigen::Vector3f::Zero() } }, cam, ro);
  SvgOptions so;
  so.width = so.height = 400;
  so.min_width_px = min_width_px;
  const auto paths = parsePaths(strokesToSVG(src, cam, style, so));
  ASSERT_GT(paths.size(), 100u);
  points = 0;
  without_ink = 0;
  for (const auto& path : paths)
    for (const auto& q : path) {
      ++points;
      bool inked = false;
      for (int dy = -2; dy <= 2 && !inked; ++dy)
        for (int dx = -2; dx <= 2 && !inked; ++dx) {
          const int x = static_cast<int>(q.x()) + dx, y = static_cast<int>(q.y()) + dy;
          if (x >= 0 && y >= 0 && x < png.width && y < png.height)
            inked = png.pixel(x, y)[0] < 200;
        }
      without_ink += !inked;
    }
}

} // namespace

TEST(Svg, NoPathWhereThePngHasNoInk)
{
  // Where the SVG draws a stroke at least a pixel wide, the PNG has ink there.
  std::size_t points = 0, without_ink = 0;
  ASSERT_NO_FATAL_FAILURE(svgPointsWithoutInk(1.f, points, without_ink));
  EXPECT_EQ(without_ink, 0u) << "of " << points;
}

TEST(Svg, ThinnerStrokesAreKeptAndLieNearlyAllOnInk)
{
  // Thinner strokes are kept too (as the PNG draws them), but a quad a fraction of a pixel wide
  // covers few pixel centres, so the PNG may show nothing within 2 px of some of their points.
  std::size_t points = 0, without_ink = 0;
  ASSERT_NO_FATAL_FAILURE(svgPointsWithoutInk(0.f, points, without_ink));
  EXPECT_LT(without_ink, 0.03 * points); // measured 1.7%
}
