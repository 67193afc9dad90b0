// Stroke geometry without VTK: the width formula, dropped quads, occluders, offsets, extensions.
#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include <pcl/kdtree/kdtree_flann.h>
#include "strokes/stroke_layout.h"
#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/stroke_geometry.h>

#include "pipeline.h"
#include "quality_clouds.h"
#include "test_clouds.h"

using namespace pcl_ribbons;

namespace {

/** A graph and sets being put together; a StrokeSource where one is needed. */
struct Src
{
  std::shared_ptr<RibbonGraph> graph = std::make_shared<RibbonGraph>();
  std::vector<std::shared_ptr<const RibbonSet>> sets;
  operator StrokeSource() const { return StrokeSource(graph, sets, 1); }
};

/** Points 0..n-1 on the x axis, spacing 1, H_p = 1, linked Left/Right in a chain. */
Src
line(int n, const std::vector<Eigen::Vector3f>& normals = {})
{
  Src s;
  RibbonGraph& g = *s.graph;
  g.resizeIdentity(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    g.xyz[i] = Eigen::Vector3f(static_cast<float>(i), 0.f, 0.f);
    g.left[i] = i > 0 ? i - 1 : i;
    g.right[i] = i + 1 < n ? i + 1 : i;
    g.up[i] = g.down[i] = i;
    g.scale[i] = 1.f;
    g.valid[i] = 1;
    g.oriented[i] = 0;
    g.normal[i] = normals.empty() ? Eigen::Vector3f::UnitZ() : normals[i];
    g.u[i] = Eigen::Vector3f::UnitX();
    g.v[i] = g.normal[i].cross(g.u[i]);
    g.curvature[i] = 0.f;
  }
  return s;
}

std::shared_ptr<const RibbonSet>
uSet(std::size_t cloud, const std::vector<index_t>& ribbon)
{
  auto set = std::make_shared<RibbonSet>();
  set->reset(RibbonDirection::u, cloud);
  set->append(ribbon.data(), ribbon.size());
  return set;
}

Camera
lookingDown()
{
  Camera c;
  c.eye = Eigen::Vector3f(2.f, 0.f, 50.f);
  c.focal = Eigen::Vector3f(2.f, 0.f, 0.f);
  c.orthographic = true;
  return c;
}

} // namespace

TEST(StrokeGeometry, WidthFormula)
{
  StrokeParams p;
  p.style = StrokeStyle::hatching;
  p.wmax = 2.f;
  p.tau = 0.1f;
  const Eigen::Vector3f n = Eigen::Vector3f::UnitZ();
  const float c60 = std::cos(60.f * static_cast<float>(M_PI) / 180.f);
  const Eigen::Vector3f view(std::sqrt(1.f - c60 * c60), 0.f, -c60);
  EXPECT_NEAR(strokeWidth(p, n, view, 0.5f), 2.f * (1.f - 0.5f - 0.1f) * 0.5f, 1e-6f);
  EXPECT_NEAR(strokeWidth(p, -n, view, 0.5f), 2.f * (1.f - 0.5f - 0.1f) * 0.5f, 1e-6f); // |cos|
  EXPECT_LE(strokeWidth(p, n, -n, 1.f), 0.f); // facing the viewer: no stroke
  EXPECT_NEAR(strokeWidth(p, n, Eigen::Vector3f::UnitX(), 1.f), 2.f * 0.9f, 1e-6f); // edge on
  p.style = StrokeStyle::shaded;
  EXPECT_NEAR(strokeWidth(p, n, -n, 0.25f), 0.5f, 1e-6f); // shaded: constant
}

TEST(StrokeGeometry, QuadsWithNoWidthAreDropped)
{
  // Points 0 and 1 face the camera (W <= 0); 2, 3, 4 are tilted by 60 degrees (W > 0).
  const float s = std::sin(60.f * static_cast<float>(M_PI) / 180.f);
  const float c = std::cos(60.f * static_cast<float>(M_PI) / 180.f);
  std::vector<Eigen::Vector3f> normals{ Eigen::Vector3f::UnitZ(),
                                        Eigen::Vector3f::UnitZ(),
                                        Eigen::Vector3f(0, s, c),
                                        Eigen::Vector3f(0, s, c),
                                        Eigen::Vector3f(0, s, c) };
  Src src = line(5, normals);
  src.sets.push_back(uSet(5, { 0, 1, 2, 3, 4 }));
  StrokeParams p;
  p.style = StrokeStyle::hatching;
  p.extend_ends = false;
  StrokeGeometry g;
  buildStrokes(src, lookingDown(), p, g, 1);
  // One run (points 2..4), one strip (on the eye's side) of 3 points.
  ASSERT_EQ(g.shaded.strips(), 1u);
  EXPECT_EQ(g.shaded.positions.size(), 6u);
  for (const auto& v : g.shaded.positions)
    EXPECT_GT(v.x(), 1.5f); // nothing around points 0 and 1
  // The occluder covers the whole ribbon.
  ASSERT_EQ(g.occluders.strips(), 1u);
  EXPECT_EQ(g.occluders.positions.size(), 10u);

  p.tau = 0.99f; // nothing is wide enough any more
  buildStrokes(src, lookingDown(), p, g, 1);
  EXPECT_EQ(g.shaded.strips(), 0u);
}

TEST(StrokeGeometry, OccluderIsWiderAndBehindShadedIsOffset)
{
  Src src = line(6);
  src.sets.push_back(uSet(6, { 0, 1, 2, 3, 4, 5 }));
  StrokeParams p;
  p.style = StrokeStyle::shaded;
  p.extend_ends = false;
  p.offset = 0.1f;
  StrokeGeometry g;
  buildStrokes(src, lookingDown(), p, g, 1);
  ASSERT_EQ(g.shaded.strips(), 1u);
  ASSERT_EQ(g.occluders.strips(), 1u);
  const float occ_width = (g.occluders.positions[4] - g.occluders.positions[5]).norm();
  const float ink_width = (g.shaded.positions[4] - g.shaded.positions[5]).norm();
  EXPECT_NEAR(occ_width, p.wmax + p.occluder_extra, 1e-5f);
  EXPECT_NEAR(ink_width, p.wmax, 1e-5f);
  EXPECT_GT(occ_width, ink_width);
  // The camera looks down -z: the occluder lies occluder_depth H_p (H_p = 1) behind the surface.
  for (const auto& v : g.occluders.positions)
    EXPECT_NEAR(v.z(), -p.occluder_depth, 1e-6f);
  // One strip, at +d along the normal (z): the eye's side.
  for (const auto& v : g.shaded.positions)
    EXPECT_NEAR(v.z(), 0.1f, 1e-6f);
  // Shaded normals face the camera.
  for (const auto& nrm : g.shaded.normals)
    EXPECT_NEAR(nrm.z(), 1.f, 1e-6f);

  // The paper's layout: the occluder on the surface, two strips at +d and -d.
  p.occluder_depth = 0.f;
  p.eye_side_strip = false;
  buildStrokes(src, lookingDown(), p, g, 1);
  ASSERT_EQ(g.shaded.strips(), 2u);
  for (const auto& v : g.occluders.positions)
    EXPECT_NEAR(v.z(), 0.f, 1e-6f);
  for (std::uint32_t i = g.shaded.offsets[0]; i < g.shaded.offsets[1]; ++i)
    EXPECT_NEAR(g.shaded.positions[i].z(), 0.1f, 1e-6f);
  for (std::uint32_t i = g.shaded.offsets[1]; i < g.shaded.offsets[2]; ++i)
    EXPECT_NEAR(g.shaded.positions[i].z(), -0.1f, 1e-6f);

  // An unoriented normal pointing away from the eye: the strip is still on the eye's side.
  Src flipped = line(6, std::vector<Eigen::Vector3f>(6, -Eigen::Vector3f::UnitZ()));
  flipped.sets.push_back(uSet(6, { 0, 1, 2, 3, 4, 5 }));
  buildStrokes(flipped, lookingDown(), StrokeParams{ StrokeStyle::shaded }, g, 1);
  for (const auto& v : g.shaded.positions)
    EXPECT_GT(v.z(), 0.f);
}

TEST(StrokeGeometry, OrientedNormalsDrawOneStrip)
{
  Src src = line(4);
  src.graph->oriented.assign(4, 1);
  src.sets.push_back(uSet(4, { 0, 1, 2, 3 }));
  StrokeParams p;
  p.style = StrokeStyle::shaded;
  StrokeGeometry g;
  buildStrokes(src, lookingDown(), p, g, 1);
  EXPECT_EQ(g.shaded.strips(), 1u);
  p.one_sided_when_oriented = false;
  p.eye_side_strip = false; // the paper's two strips
  buildStrokes(src, lookingDown(), p, g, 1);
  EXPECT_EQ(g.shaded.strips(), 2u);
}

TEST(StrokeGeometry, EndsExtendOneStepWhereNextExists)
{
  Src src = line(7);
  src.sets.push_back(uSet(7, { 2, 3, 4 })); // a ribbon inside a longer chain of links
  src.sets.push_back(uSet(7, { 5, 6 }));    // a ribbon at the chain's end: only its front extends
  StrokeParams p;
  p.style = StrokeStyle::shaded;
  StrokeGeometry with, without;
  buildStrokes(src, lookingDown(), p, with, 1);
  p.extend_ends = false;
  buildStrokes(src, lookingDown(), p, without, 1);
  ASSERT_EQ(with.occluders.strips(), 2u);
  ASSERT_EQ(without.occluders.strips(), 2u);
  auto points = [](const StripMesh& m, int s) { return (m.offsets[s + 1] - m.offsets[s]) / 2; };
  EXPECT_EQ(points(without.occluders, 0), 3u);
  EXPECT_EQ(points(with.occluders, 0), 5u); // 1 and 5 added: one segment at each end
  EXPECT_EQ(points(without.occluders, 1), 2u);
  EXPECT_EQ(points(with.occluders, 1), 3u); // 4 added in front; nothing after 6
  EXPECT_NEAR(with.occluders.positions[with.occluders.offsets[1]].x(), 4.f, 1e-5f);
}

TEST(StrokeGeometry, SilhouetteQuadLiesAlongTheNormal)
{
  Src src = line(4, std::vector<Eigen::Vector3f>(4, Eigen::Vector3f::UnitY()));
  src.sets.push_back(uSet(4, { 0, 1, 2, 3 }));
  StrokeParams p;
  p.style = StrokeStyle::silhouette;
  p.tau = 0.5f;
  p.extend_ends = false;
  StrokeGeometry g;
  buildStrokes(src, lookingDown(), p, g, 1); // normals edge-on to the view: full width
  ASSERT_EQ(g.shaded.strips(), 1u);          // one shaded quad strip, not two
  const Eigen::Vector3f across = g.shaded.positions[0] - g.shaded.positions[1];
  EXPECT_NEAR(std::abs(across.normalized().y()), 1.f, 1e-5f); // along the normal
  EXPECT_NEAR(across.norm(), p.wmax * (1.f - p.tau), 1e-5f);
}

TEST(StrokeGeometry, SameGeometryForAnyThreadCount)
{
  Src src = line(200);
  auto set = std::make_shared<RibbonSet>();
  set->reset(RibbonDirection::u, 200);
  for (int r = 0; r < 40; ++r) {
    std::vector<index_t> rib;
    for (int i = 0; i < 5; ++i)
      rib.push_back(r * 5 + i);
    set->append(rib.data(), rib.size());
  }
  src.sets.push_back(set);
  StrokeParams p;
  p.style = StrokeStyle::shaded;
  StrokeGeometry a, b;
  buildStrokes(src, lookingDown(), p, a, 1);
  buildStrokes(src, lookingDown(), p, b, 2);
  EXPECT_EQ(a.shaded.positions, b.shaded.positions);
  EXPECT_EQ(a.shaded.offsets, b.shaded.offsets);
  EXPECT_EQ(a.occluders.positions, b.occluders.positions);
}

namespace {

/** A scan of part of a cylinder (axis y, radius 1) seen from +z: angles a in [lo, pi - lo]. */
pcl::PointCloud<pcl::PointXYZ>::Ptr
arc(float lo)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  const int na = 120, ny = 80;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < na; ++i) {
      const float a = lo + (static_cast<float>(M_PI) - 2.f * lo) * i / (na - 1);
      cloud->push_back(pcl::PointXYZ(std::cos(a), 0.05f * j, std::sin(a)));
    }
  return cloud;
}

/** Silhouette ink vertices within `band` of x = +-edge. */
std::size_t
inkNear(const StrokeGeometry& g, float edge, float band)
{
  std::size_t n = 0;
  for (const auto& p : g.shaded.positions)
    n += std::abs(std::abs(p.x()) - edge) < band;
  return n;
}

} // namespace

TEST(StrokeGeometry, ScanEdgesThatAreOutlinesAreDrawn)
{
  // The arc's rims at 0.4 rad: the normal there is 23 degrees from the view's plane, too far for
  // the paper's rule (tau 0.7), but the surface goes on out of sight: an occluding contour. A flat
  // patch facing the eye has edges where the data just ends: nothing to draw.
  const StrokeSource src = pipeline::strokeSource(arc(0.4f), true, true);
  Camera cam;
  cam.eye = Eigen::Vector3f(0.f, 2.f, 50.f);
  cam.focal = Eigen::Vector3f(0.f, 2.f, 0.f);
  cam.orthographic = true;
  StrokeParams style;
  style.style = StrokeStyle::silhouette;
  style.wmax = 3.f;
  style.tau = 0.7f;
  StrokeGeometry with, without;
  buildStrokes(src, cam, style, with);
  style.boundary_tilt = 1.f; // edges off
  buildStrokes(src, cam, style, without);
  const float rim = std::cos(0.4f);
  EXPECT_EQ(inkNear(without, rim, 0.05f), 0u);
  EXPECT_GT(inkNear(with, rim, 0.05f), 100u);
  EXPECT_EQ(inkNear(with, 0.f, 0.5f), 0u); // the middle faces the eye

  auto flat = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (int j = 0; j < 60; ++j)
    for (int i = 0; i < 60; ++i)
      flat->push_back(pcl::PointXYZ(0.05f * i - 1.5f, 0.05f * j, 0.f));
  StrokeGeometry plane;
  style.boundary_tilt = StrokeParams{}.boundary_tilt;
  buildStrokes(pipeline::strokeSource(flat, true, true), cam, style, plane);
  EXPECT_TRUE(plane.shaded.positions.empty());
}

namespace {

/** The centre of each point of each ink strip, on screen. */
std::vector<std::vector<Eigen::Vector3f>>
strokeCentres(const StrokeGeometry& g, const Camera& cam)
{
  const Projection project(cam, cam.width_px, cam.height_px);
  std::vector<std::vector<Eigen::Vector3f>> out;
  const StripMesh& m = g.shaded;
  for (std::size_t s = 0; s < m.strips(); ++s) {
    out.emplace_back();
    for (std::uint32_t v = m.offsets[s]; v + 1 < m.offsets[s + 1]; v += 2)
      out.back().push_back(project(0.5f * (m.positions[v] + m.positions[v + 1])));
  }
  return out;
}

struct Drawing
{
  StrokeGeometry geometry;
  Camera camera;
};

Drawing
drawAt(const StrokeSource& src, const std::vector<Eigen::Vector3f>& pts, float spacing, int threads)
{
  Drawing d;
  d.camera = Camera::fitPoints(pts);
  d.camera.width_px = d.camera.height_px = 800;
  StrokeParams style;
  style.spacing = spacing;
  buildStrokes(src, d.camera, style, d.geometry, threads);
  return d;
}

std::vector<Eigen::Vector3f>
positions(const quality_clouds::Cloud& c)
{
  std::vector<Eigen::Vector3f> p;
  for (const auto& q : c)
    p.push_back(q.getVector3fMap());
  return p;
}

/** Ink strip length on screen, pixels, summed over every strip. */
double
inkLength(const Drawing& d)
{
  double sum = 0.0;
  for (const auto& line : strokeCentres(d.geometry, d.camera))
    for (std::size_t i = 1; i < line.size(); ++i)
      sum += (line[i].head<2>() - line[i - 1].head<2>()).norm();
  return sum;
}

} // namespace

TEST(StrokeDensity, SpacingZeroOrNoPictureSizeDrawsEveryRibbon)
{
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 20000);
  const StrokeSource src = pipeline::strokeSource(cloud);
  const Drawing paper = drawAt(src, positions(*cloud), 0.f, 2);
  // A spacing without the picture's size cannot be measured: every ribbon, as with 0.
  Camera unsized = paper.camera;
  unsized.width_px = unsized.height_px = 0;
  StrokeParams style;
  style.spacing = 3.f;
  StrokeGeometry g;
  buildStrokes(src, unsized, style, g, 2);
  EXPECT_EQ(g.shaded.positions, paper.geometry.shaded.positions);
  EXPECT_EQ(g.occluders.positions, paper.geometry.occluders.positions);
}

TEST(StrokeDensity, InkOnScreenDoesNotGrowWithThePointCount)
{
  // The same surface at 30k and at 120k points: every ribbon drawn, the strokes' length on
  // screen grows with the point count (as its square root: ribbons are about H_p apart); thinned
  // to 3 px, it stays within 20%, and segments are not much shorter than the spacing on screen.
  const std::string mesh = test_clouds::dataPath("bun_zipper.ply");
  double thinned[2], all[2];
  std::size_t thinned_segments[2];
  int k = 0;
  for (const std::size_t n : { 30000u, 120000u }) {
    const auto cloud = quality_clouds::randomResampling(mesh, n);
    const StrokeSource src = pipeline::strokeSource(cloud);
    const Drawing a = drawAt(src, positions(*cloud), 0.f, 2);
    const Drawing t = drawAt(src, positions(*cloud), 3.f, 2);
    all[k] = inkLength(a);
    thinned[k] = inkLength(t);
    thinned_segments[k] = t.geometry.shaded.positions.size() / 2 - t.geometry.shaded.strips();
    EXPECT_GT(thinned[k] / static_cast<double>(thinned_segments[k]), 1.5) // not much under 3 px
      << n << " points";
    ++k;
  }
  EXPECT_GT(all[1], 1.6 * all[0]);
  EXPECT_LT(std::abs(thinned[1] / thinned[0] - 1.0), 0.2);
  EXPECT_LT(thinned[1], 0.4 * all[1]);
}

TEST(StrokeDensity, OccludersOfADenseCloudKeepAboutAPointPerSpacing)
{
  // 120k points of the bunny in 200 x 200: consecutive ribbon points lie under a pixel apart on
  // screen. With a spacing the occluders keep every few of them (segments about the spacing
  // long, as the strokes'), the same strips; without, every point.
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 120000);
  const StrokeSource src = pipeline::strokeSource(cloud);
  Camera cam = Camera::fitPoints(positions(*cloud));
  cam.width_px = cam.height_px = 200;
  StrokeParams style;
  StrokeGeometry all, thinned;
  style.spacing = 0.f;
  buildStrokes(src, cam, style, all, 2);
  style.spacing = 3.f;
  buildStrokes(src, cam, style, thinned, 2);
  const StripMesh& a = all.occluders;
  const StripMesh& t = thinned.occluders;
  ASSERT_EQ(a.strips(), t.strips());
  EXPECT_LT(t.positions.size(), a.positions.size() / 2);
  const Projection project(cam, 200, 200);
  std::vector<float> steps;
  for (std::size_t k = 0; k < t.strips(); ++k) {
    ASSERT_GE(t.offsets[k + 1] - t.offsets[k], 4u) << "strip " << k; // both ends kept
    for (std::uint32_t q = t.offsets[k] + 2; q + 1 < t.offsets[k + 1]; q += 2) {
      const Eigen::Vector3f s0 = project(0.5f * (t.positions[q - 2] + t.positions[q - 1]));
      const Eigen::Vector3f s1 = project(0.5f * (t.positions[q] + t.positions[q + 1]));
      steps.push_back((s1 - s0).head<2>().norm());
    }
  }
  std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
  const float median = steps[steps.size() / 2];
  EXPECT_GT(median, 1.5f);
  EXPECT_LT(median, 6.f);
}

TEST(StrokeDensity, TheSseWidthsDrawWhatThePortableLoopsDraw)
{
  // A view's widths and screen points have an SSE version, used where the compiler targets
  // SSE2; the portable loop serves elsewhere. Both must draw the same strokes to the bit: for
  // every style, perspective and orthographic, a view that cuts the bunny, one from inside it;
  // the widths and screen points themselves too (most of their last bits do not move a stroke).
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 20000);
  const StrokeSource two = pipeline::strokeSource(cloud, true, true);
  Camera cam = Camera::fitPoints(positions(*cloud), 35.f, 20.f); // oblique: no zero in the rotation
  cam.width_px = 400;
  cam.height_px = 300;
  Camera zoomed = cam;
  zoomed.view_angle_deg *= 0.3f;
  Camera flat = cam;
  flat.orthographic = true;
  flat.parallel_scale = 0.08f;
  Camera inside = cam;
  inside.eye = Eigen::Vector3f(-0.02f, 0.1f, 0.f);
  const auto bits = [](const StripMesh& m) {
    std::vector<float> out;
    for (const auto& v : { m.positions, m.normals })
      for (const Eigen::Vector3f& p : v)
        out.insert(out.end(), { p.x(), p.y(), p.z() });
    return out;
  };
  int compared = 0;
  for (const StrokeStyle kind : { StrokeStyle::shaded,
                                  StrokeStyle::hatching,
                                  StrokeStyle::cross_hatching,
                                  StrokeStyle::silhouette })
    for (const float tilt : { 0.2f, 1.f })
      for (const Camera& c : { cam, zoomed, flat, inside }) {
        StrokeParams style;
        style.style = kind;
        style.spacing = 3.f;
        style.boundary_tilt = tilt;
        StrokeGeometry portable, fast;
        detail::usePortableStrokeLoops(true);
        buildStrokes(two, c, style, portable, 2);
        detail::usePortableStrokeLoops(false);
        buildStrokes(two, c, style, fast, 2);
        std::vector<float> w0, w1;
        std::vector<Eigen::Vector4f> s0, s1;
        detail::usePortableStrokeLoops(true);
        detail::viewPoints(two, c, style, 2, w0, s0);
        detail::usePortableStrokeLoops(false);
        detail::viewPoints(two, c, style, 2, w1, s1);
        ASSERT_EQ(w0.size(), w1.size());
        ASSERT_EQ(s0.size(), s1.size());
        EXPECT_EQ(0, std::memcmp(w0.data(), w1.data(), w0.size() * sizeof(float)));
        EXPECT_EQ(0, std::memcmp(s0.data(), s1.data(), s0.size() * sizeof(s0[0])));
        const std::vector<float> a = bits(portable.shaded), b = bits(fast.shaded);
        ASSERT_EQ(a.size(), b.size());
        EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
        EXPECT_EQ(portable.shaded.offsets, fast.shaded.offsets);
        const std::vector<float> c0 = bits(portable.occluders), c1 = bits(fast.occluders);
        ASSERT_EQ(c0.size(), c1.size());
        EXPECT_EQ(0, std::memcmp(c0.data(), c1.data(), c0.size() * sizeof(float)));
        compared += portable.shaded.strips() > 0;
      }
  EXPECT_GE(compared, 24); // strokes drawn in most of the 32 views compared
}

TEST(StrokeDensity, ARedrawIntoTheSameGeometryDrawsWhatAFreshOneDraws)
{
  // buildStrokes keeps its working buffers in the geometry: a redraw after other views (another
  // zoom, another picture size, cross-hatching's two grids then hatching's one) draws exactly
  // what a fresh geometry does, and a copy starts without them.
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 30000);
  const StrokeSource one = pipeline::strokeSource(cloud);
  const StrokeSource two = pipeline::strokeSource(cloud, true, true);
  Camera cam = Camera::fitPoints(positions(*cloud));
  cam.width_px = cam.height_px = 400;
  Camera zoomed = cam;
  zoomed.view_angle_deg *= 0.5f;
  Camera wide = cam;
  wide.width_px = 640;
  StrokeParams style;
  style.spacing = 3.f;
  StrokeParams cross = style;
  cross.style = StrokeStyle::cross_hatching;
  StrokeGeometry warm;
  buildStrokes(two, cam, cross, warm, 2);
  buildStrokes(one, zoomed, style, warm, 2);
  buildStrokes(one, wide, style, warm, 2);
  StrokeGeometry copy = warm;
  for (const Camera& c : { cam, zoomed }) {
    buildStrokes(one, c, style, warm, 2);
    buildStrokes(one, c, style, copy, 2);
    StrokeGeometry fresh;
    buildStrokes(one, c, style, fresh, 2);
    ASSERT_GT(fresh.shaded.strips(), 50u);
    EXPECT_EQ(warm.shaded.positions, fresh.shaded.positions);
    EXPECT_EQ(warm.shaded.offsets, fresh.shaded.offsets);
    EXPECT_EQ(warm.occluders.positions, fresh.occluders.positions);
    EXPECT_EQ(copy.shaded.positions, fresh.shaded.positions);
  }
  StrokeGeometry fresh_cross;
  buildStrokes(two, zoomed, cross, warm, 2);
  buildStrokes(two, zoomed, cross, fresh_cross, 2);
  EXPECT_EQ(warm.shaded.positions, fresh_cross.shaded.positions);
  warm.scratch.release();
  buildStrokes(two, zoomed, cross, warm, 2);
  EXPECT_EQ(warm.shaded.positions, fresh_cross.shaded.positions);
}

TEST(StrokeDensity, TheSameStrokesForAnyThreadCount)
{
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 40000);
  const StrokeSource src = pipeline::strokeSource(cloud, true, true);
  const Drawing one = drawAt(src, positions(*cloud), 3.f, 1);
  const Drawing two = drawAt(src, positions(*cloud), 3.f, 2);
  const Drawing four = drawAt(src, positions(*cloud), 3.f, 4);
  ASSERT_GT(one.geometry.shaded.strips(), 100u);
  EXPECT_EQ(one.geometry.shaded.positions, two.geometry.shaded.positions);
  EXPECT_EQ(one.geometry.shaded.offsets, two.geometry.shaded.offsets);
  EXPECT_EQ(one.geometry.shaded.positions, four.geometry.shaded.positions);
  EXPECT_EQ(one.geometry.occluders.positions, two.geometry.occluders.positions);
}

TEST(StrokeDensity, AZoomedViewLeavesOutOnlyOccludersOutsideThePicture)
{
  // Zoomed in four times, most of the bunny lies outside the picture: its occluders are left
  // out, and every occluder kept reaches into the picture or near it.
  const auto cloud =
    quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 20000);
  const StrokeSource src = pipeline::strokeSource(cloud);
  Drawing d = drawAt(src, positions(*cloud), 3.f, 2);
  const std::size_t all = d.geometry.occluders.strips();
  Camera zoomed = d.camera;
  zoomed.view_angle_deg *= 0.25f;
  StrokeParams style;
  style.spacing = 3.f;
  StrokeGeometry g;
  buildStrokes(src, zoomed, style, g, 2);
  const Projection project(zoomed, 800, 800);
  for (std::size_t k = 0; k < g.occluders.strips(); ++k) {
    // Kept where its centre line, grown by its half width, reaches the picture (within a pixel).
    float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
    for (std::uint32_t q = g.occluders.offsets[k]; q < g.occluders.offsets[k + 1]; q += 2) {
      const Eigen::Vector3f& a = g.occluders.positions[q];
      const Eigen::Vector3f& b = g.occluders.positions[q + 1];
      const Eigen::Vector3f s = project(0.5f * (a + b));
      const float grow = 0.5f * (a - b).norm() * project.pixelsPerUnit(s.z()) + 1.5f;
      x0 = std::min(x0, s.x() - grow);
      x1 = std::max(x1, s.x() + grow);
      y0 = std::min(y0, s.y() - grow);
      y1 = std::max(y1, s.y() + grow);
    }
    ASSERT_TRUE(x1 >= 0.f && y1 >= 0.f && x0 <= 800.f && y0 <= 800.f)
      << "occluder " << k << ": x " << x0 << " to " << x1 << ", y " << y0 << " to " << y1;
  }
  EXPECT_LT(g.occluders.strips(), all / 2);
  EXPECT_GT(g.shaded.strips(), 50u);
}

TEST(StrokeDensity, NoSpikesOnANoisyScan)
{
  // A single-view scan with range noise about the spacing, thinned as the tools draw it: no
  // stroke segment, and no stroke's width, spans more than a few H_p of the points it lies at,
  // on screen (or, where strokes are thinned, a few of their gaps). Measured: every ribbon 7.7 /
  // 3.0; thinned (steps over 3 H_p end strokes) 5.4 / 1.8. The longest lie where the scan's
  // rays graze the bunny's underside and its points are sparse.
  const auto cloud = quality_clouds::noisySingleViewScan(test_clouds::dataPath("bun_zipper.ply"));
  const pipeline::Estimated e = pipeline::estimate(cloud);
  const StrokeSource src(e.graph, { pipeline::link(*e.graph, RibbonDirection::u) });
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(cloud);
  const Camera camera = drawAt(src, positions(*cloud), 3.f, 2).camera;
  const Projection project(camera, 800, 800);
  /** H_p on screen at a stroke point: the nearest point's. */
  auto h_px = [&](const Eigen::Vector3f& x) {
    std::vector<int> k(1);
    std::vector<float> d2(1);
    pcl::PointXYZ q;
    q.getVector3fMap() = x;
    tree.nearestKSearch(q, 1, k, d2);
    return e.graph->scale[k[0]] * project.pixelsPerUnit(project(x).z());
  };
  for (const float spacing : { 0.f, 3.f }) {
    const Drawing d = drawAt(src, positions(*cloud), spacing, 2);
    const float gap_px = 2.5f * spacing; // the thinned strokes' scale: their mean gap
    const StripMesh& m = d.geometry.shaded;
    float longest = 0.f, widest = 0.f;
    for (std::size_t s = 0; s < m.strips(); ++s)
      for (std::uint32_t v = m.offsets[s]; v + 1 < m.offsets[s + 1]; v += 2) {
        const Eigen::Vector3f x = 0.5f * (m.positions[v] + m.positions[v + 1]);
        const float scale = std::max(h_px(x), gap_px);
        const Eigen::Vector3f a = project(m.positions[v]), b = project(m.positions[v + 1]);
        widest = std::max(widest, (a - b).head<2>().norm() / scale);
        if (v + 3 < m.offsets[s + 1]) {
          const Eigen::Vector3f c = project(0.5f * (m.positions[v + 2] + m.positions[v + 3]));
          longest = std::max(longest, (c - 0.5f * (a + b)).head<2>().norm() / scale);
        }
      }
    EXPECT_GT(m.strips(), 100u) << "spacing " << spacing;
    if (spacing > 0.f) { // the tools' hatching; with 0, the paper's drawing as it is
      EXPECT_LT(longest, 6.f);
      EXPECT_LT(widest, 6.f);
    }
  }
}

namespace {

/** Mean angle (degrees) between the normals of consecutive points along the laid-out ribbons. */
double
normalRoughness(const pcl_ribbons::detail::StrokeLayout& layout)
{
  double sum = 0.0;
  std::size_t count = 0;
  for (std::size_t r = 0; r < layout.ribbons(); ++r)
    for (std::uint32_t i = layout.offsets[r] + 1; i < layout.offsets[r + 1]; ++i) {
      const float c = std::abs(layout.points[i].normal.dot(layout.points[i - 1].normal));
      sum += std::acos(std::min(1.f, c)) * 180.0 / M_PI;
      ++count;
    }
  return sum / static_cast<double>(count);
}

} // namespace

// The strokes' widths (|cos|) and their sides come from the layout's normals.

TEST(StrokeNormals, ANoisyScanIsDrawnWithSmoothedNormals)
{
  // On a scan with range noise of a spacing they are averaged over the links (the noise is
  // measured, about 9 degrees between a normal and its neighbours').
  const auto noisy = quality_clouds::noisySingleViewScan(test_clouds::dataPath("bun_zipper.ply"));
  const pipeline::Estimated e = pipeline::estimate(noisy);
  const StrokeSource src(e.graph, { pipeline::link(*e.graph, RibbonDirection::u) });
  double raw = 0.0;
  std::size_t count = 0;
  const auto& layout = src.layout();
  for (std::size_t r = 0; r < layout.ribbons(); ++r)
    for (std::uint32_t i = layout.offsets[r] + 1; i < layout.offsets[r + 1]; ++i) {
      const float c = std::abs(
        e.graph->normal[layout.points[i].index].dot(e.graph->normal[layout.points[i - 1].index]));
      raw += std::acos(std::min(1.f, c)) * 180.0 / M_PI;
      ++count;
    }
  raw /= static_cast<double>(count);
  const double drawn = normalRoughness(layout);
  EXPECT_LT(drawn, 0.75 * raw);
}

TEST(StrokeNormals, ACleanModelIsDrawnWithItsOwnNormals)
{
  // On the clean bunny they are the estimation's.
  const auto bunny = test_clouds::bunnyMesh();
  const pipeline::Estimated b = pipeline::estimate(bunny.cloud);
  const StrokeSource clean(b.graph, { pipeline::link(*b.graph, RibbonDirection::u) });
  for (const auto& p : clean.layout().points)
    ASSERT_EQ(p.normal, b.graph->normal[p.index]);
}

TEST(StrokeGeometry, ASourceRefusesAGraphOrSetThatNamesNodesItDoesNotHave)
{
  // The checks run as passes without early exits first; the error must still name the first bad
  // node, whether the index is negative or past the end.
  const auto refused = [](const Src& s) {
    try {
      const StrokeSource source = s;
    } catch (const InvalidInputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  {
    Src s = line(5);
    s.sets.push_back(uSet(5, { 0, 1, 2, 3, 4 }));
    EXPECT_EQ(refused(s), "");
  }
  {
    Src s = line(5);
    s.graph->right[3] = -2;
    EXPECT_NE(refused(s).find("node 3 of the ribbon graph links to -2, outside its 5 nodes"),
              std::string::npos)
      << refused(s);
    s.graph->right[3] = 4;
    s.graph->up[1] = 5;
    EXPECT_NE(refused(s).find("node 1 of the ribbon graph links to 5"), std::string::npos)
      << refused(s);
  }
  {
    Src s = line(5);
    s.graph->row[2] = -1;
    EXPECT_NE(refused(s).find("node 2 of the ribbon graph has no row"), std::string::npos)
      << refused(s);
    s.graph->row[2] = 2;
    std::swap(s.graph->node[3], s.graph->node[4]); // rows 3 and 4 map to each other's node
    EXPECT_NE(refused(s).find("node 3 of the ribbon graph has no row"), std::string::npos)
      << refused(s);
  }
  {
    Src s = line(5);
    auto set = std::make_shared<RibbonSet>();
    set->reset(RibbonDirection::u, 5);
    set->points = { 0, 1, 7 }; // as a file might hold it (append would index by it)
    set->offsets.push_back(3);
    s.sets.push_back(set);
    EXPECT_NE(refused(s).find("names node 7, outside the graph of 5"), std::string::npos)
      << refused(s);
  }
}
