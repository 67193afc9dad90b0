// ribbons_benchmark: times each stage of pcl_ribbons against PCL's own NormalEstimationOMP on the
// same cloud, same k and same thread count, in one process.
//
//   ribbons_benchmark --points 1000000 --threads 2 [--k 12] [--mesh FILE.ply] [--seed S]
//
// The cloud is sampled uniformly from the faces of a triangle mesh (bun_zipper.ply by default),
// area-weighted, in random order, as real unorganized clouds come. The last line is
// `ratio_vs_pcl_normals X`: frames, links and both ribbon sets (RibbonEstimation and
// RibbonLinker) over NormalEstimationOMP's time at the same k and threads.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include <pcl/PolygonMesh.h>
#include <pcl/conversions.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/io/ply_io.h>

#include "estimation/stages.h"
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/stroke_geometry.h>

#include "quality_clouds.h"

namespace {

struct Options
{
  int points = 1000000;
  int threads = 2;
  int k = 12;
  int wide_k = pcl_ribbons::RibbonEstimation<pcl::PointXYZ>::default_wide_k;
  unsigned seed = 1;
  std::string mesh = PCL_RIBBONS_BENCHMARK_MESH;
  bool quality = true;
  bool speed = true;
  /** Only the estimation, the warm k-NN, the linking and PCL at the searched k (no drawing). */
  bool core = false;
};

[[noreturn]] void
usage(const char* why)
{
  std::fprintf(
    stderr,
    "ribbons_benchmark: %s\n"
    "usage: ribbons_benchmark [--points N] [--threads T] [--k K] [--wide-k W] [--seed S] "
    "[--mesh FILE.ply] [--quality-only | --speed-only | --core-only]\n",
    why);
  std::exit(2);
}

Options
parse(int argc, char** argv)
{
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quality-only" || a == "--speed-only") {
      (a == "--quality-only" ? o.speed : o.quality) = false;
      continue;
    }
    if (a == "--core-only") {
      o.quality = false;
      o.core = true;
      continue;
    }
    if (i + 1 >= argc)
      usage(("option " + a + " needs a value").c_str());
    const char* v = argv[++i];
    if (a == "--points")
      o.points = std::atoi(v);
    else if (a == "--threads")
      o.threads = std::atoi(v);
    else if (a == "--k")
      o.k = std::atoi(v);
    else if (a == "--wide-k")
      o.wide_k = std::atoi(v);
    else if (a == "--seed")
      o.seed = static_cast<unsigned>(std::atol(v));
    else if (a == "--mesh")
      o.mesh = v;
    else
      usage(("unknown option " + a).c_str());
  }
  if (o.points < 10 || o.threads < 1 || o.k < 3 || o.wide_k < 0)
    usage("need --points >= 10, --threads >= 1, --k >= 3 and --wide-k >= 0");
  return o;
}

/** Uniform, area-weighted samples of a triangle mesh's faces, in random order. */
pcl::PointCloud<pcl::PointXYZ>::Ptr
sampleMesh(const std::string& path, int n, unsigned seed)
{
  const auto cloud = quality_clouds::randomResampling(path, static_cast<std::size_t>(n), seed);
  if (cloud->empty()) {
    std::fprintf(stderr, "ribbons_benchmark: cannot read a triangle mesh from %s\n", path.c_str());
    std::exit(1);
  }
  return cloud;
}

double
secondsSince(std::chrono::steady_clock::time_point t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace

/** The linker issue's table: the plain reading of the paper against our defaults. */
void
qualityTable(const std::string& mesh)
{
  struct Row
  {
    const char* name;
    quality_clouds::Cloud::Ptr cloud;
  };
  const Row rows[] = { { "jittered_grid", quality_clouds::jitteredGrid() },
                       { "tube_4to1_density", quality_clouds::nonUniformTube() },
                       { "single_view_scan", quality_clouds::singleViewScan(mesh) },
                       { "random_36k", quality_clouds::randomResampling(mesh, 36000) },
                       { "poisson_disk", quality_clouds::poissonDiskResampling(mesh, 17000) },
                       { "noisy_scan", quality_clouds::noisySingleViewScan(mesh) },
                       { "line_scan", quality_clouds::lineScan(mesh) } };
  std::printf("%-18s %-22s %8s %12s %10s %10s\n",
              "cloud",
              "method",
              "wml",
              "turning_deg",
              "singletons",
              "uv_abs_cos");
  for (const Row& row : rows)
    for (const auto& method : { quality_clouds::plainMethod(),
                                quality_clouds::narrowMethod(),
                                quality_clouds::oneSidedMethod(),
                                quality_clouds::defaultMethod() }) {
      const auto q = quality_clouds::measure(row.cloud, method);
      std::printf("%-18s %-22s %8.1f %12.1f %10.3f %10.3f\n",
                  row.name,
                  method.name,
                  q.weighted_mean_length,
                  q.turning_angle_deg,
                  q.singleton_fraction,
                  q.uv_abs_cos);
    }
}

namespace {

/** Points per second per thread: what a stage does on one core. */
double
rate(const Options& opt, double s)
{
  return s > 0.0 ? opt.points / s / opt.threads : 0.0;
}

/** The estimation as the tools run it, each stage's time; returns its whole time. */
double
timeEstimation(const Options& opt,
               const pcl::PointCloud<pcl::PointXYZ>::Ptr& cloud,
               pcl_ribbons::RibbonEstimation<pcl::PointXYZ>& est)
{
  est.setInputCloud(cloud);
  est.setKSearch(opt.k);
  pcl_ribbons::EstimationParams p = est.getParams();
  p.wide_k = opt.wide_k;
  p.threads = opt.threads;
  est.setParams(p);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  const auto t_ribbons = std::chrono::steady_clock::now();
  // As the tool does, counted in the time.
  pcl_ribbons::reserveFrameCloud(frames, cloud->size(), static_cast<unsigned>(opt.threads));
  est.compute(frames);
  const double ribbons_s = secondsSince(t_ribbons);
  const auto& t = est.getReport().timings;
  std::printf(
    "estimation_neighbours_s %.3f (%.0f points/s/thread)\n", t.neighbours, rate(opt, t.neighbours));
  std::printf("estimation_frames_s %.3f (%.0f points/s/thread)\n", t.frames, rate(opt, t.frames));
  std::printf("estimation_alignment_links_s %.3f (%.0f points/s/thread)\n",
              t.alignment,
              rate(opt, t.alignment));
  std::printf(
    "estimation_total_s %.3f (threads used %d)\n", ribbons_s, est.getReport().threads_used);
  for (const auto& stage : t.stages) {
    std::string name = stage.first;
    std::replace(name.begin(), name.end(), ' ', '_');
    std::printf("stage_%s_s %.3f\n", name.c_str(), stage.second);
  }
  return ribbons_s;
}

/**
 * The k-NN search alone, on the rows in spatial order as the estimation runs it: the grid (the
 * default) against nanoflann's kd-tree, the same table (docs/design.md, "k-NN").
 */
void
timeKnn(const Options& opt, const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  pcl_ribbons::detail::PointRows all;
  for (const auto& p : cloud) {
    all.xyz.push_back(p.getVector3fMap());
    all.finite.push_back(1);
  }
  pcl_ribbons::detail::PointRows rows;
  for (const auto r : pcl_ribbons::detail::spatialOrder(all)) {
    rows.xyz.push_back(all.xyz[r]);
    rows.finite.push_back(1);
  }
  const int k = std::max(opt.k, opt.wide_k);
  double best[2] = { 1e30, 1e30 };
  bool same = true;
  for (int rep = 0; rep < 3; ++rep) {
    std::vector<pcl_ribbons::index_t> first;
    for (const auto method :
         { pcl_ribbons::detail::KnnMethod::grid, pcl_ribbons::detail::KnnMethod::kd_tree }) {
      const auto t0 = std::chrono::steady_clock::now();
      const auto table = pcl_ribbons::detail::searchNeighbours(
        rows, pcl_ribbons::detail::NeighbourQuery{ k, 0.0, method }, opt.threads);
      double& b = best[method == pcl_ribbons::detail::KnnMethod::grid ? 0 : 1];
      b = std::min(b, secondsSince(t0));
      if (first.empty())
        first.assign(table.indices.begin(), table.indices.end());
      else
        same = same &&
               std::equal(first.begin(), first.end(), table.indices.begin(), table.indices.end());
    }
  }
  std::printf("knn_grid_s %.3f (least of 3; %.0f points/s/thread)\n", best[0], rate(opt, best[0]));
  std::printf("knn_kd_tree_s %.3f (least of 3; %.0f points/s/thread; %s table)\n",
              best[1],
              rate(opt, best[1]),
              same ? "the same" : "A DIFFERENT");
}

/** The curvature direction field (estimate and smooth): its stage of a second estimation. */
void
timeField(const Options& opt, const pcl::PointCloud<pcl::PointXYZ>::Ptr& cloud, double ribbons_s)
{
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> curved;
  curved.setInputCloud(cloud);
  curved.setKSearch(opt.k);
  pcl_ribbons::EstimationParams p = curved.getParams();
  p.wide_k = opt.wide_k;
  p.threads = opt.threads;
  p.field = pcl_ribbons::DirectionField::curvature;
  curved.setParams(p);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> curved_frames;
  pcl_ribbons::reserveFrameCloud(curved_frames, cloud->size());
  curved.compute(curved_frames);
  const double field_s = curved.getReport().timings.field;
  std::printf("field_curvature_s %.3f (%.1f%% of estimation; %.0f points/s/thread)\n",
              field_s,
              100.0 * field_s / ribbons_s,
              rate(opt, field_s));
}

/**
 * Both ribbon sets, and a fingerprint of them in the rows of the RibbonFrame cloud (an
 * optimisation that keeps the ribbons keeps it); returns the linking's time.
 */
double
timeLinker(const Options& opt,
           const std::shared_ptr<const pcl_ribbons::RibbonGraph>& graph,
           double ribbons_s,
           std::shared_ptr<pcl_ribbons::RibbonSet>& u,
           std::shared_ptr<pcl_ribbons::RibbonSet>& v)
{
  const auto t_link = std::chrono::steady_clock::now();
  pcl_ribbons::RibbonLinker linker;
  linker.setInputGraph(graph);
  linker.setNumberOfThreads(opt.threads);
  u = std::make_shared<pcl_ribbons::RibbonSet>();
  v = std::make_shared<pcl_ribbons::RibbonSet>();
  linker.compute(*u, *v);
  const double link_s = secondsSince(t_link);
  const auto su = pcl_ribbons::computeRibbonStatistics(*u, *graph);
  std::uint64_t fingerprint = 1469598103934665603ULL;
  for (const pcl_ribbons::RibbonSet* set : { u.get(), v.get() }) {
    for (const auto p : set->points)
      fingerprint = (fingerprint ^ static_cast<std::uint32_t>(graph->row[p])) * 1099511628211ULL;
    for (const auto o : set->offsets)
      fingerprint = (fingerprint ^ o) * 1099511628211ULL;
  }
  std::printf("linker_both_sets_s %.3f (%.1f%% of estimation; %zu u-ribbons, weighted mean length "
              "%.1f; %.0f points/s/thread)\n",
              link_s,
              100.0 * link_s / ribbons_s,
              u->size(),
              su.weighted_mean_length,
              rate(opt, link_s));
  std::printf("linker_sets_fingerprint %016llx\n", static_cast<unsigned long long>(fingerprint));
  return link_s;
}

/**
 * One set (u) on one thread and on the run's threads, at least four, as a set grows ahead from
 * three on (docs/design.md, "Linking in parallel"): the time of each, what the threads did,
 * and whether the ribbons are the same. Four threads on fewer cores show the cost, not the gain.
 */
void
timeOneSetOnThreads(const Options& opt, const pcl_ribbons::RibbonGraph& graph)
{
  using pcl_ribbons::detail::LinkingCounts;
  const auto run = [&](pcl_ribbons::thread_count threads, LinkingCounts& counts, double& s) {
    const auto t = std::chrono::steady_clock::now();
    auto set = pcl_ribbons::detail::linkRibbonsOnLinks(
      graph, pcl_ribbons::RibbonDirection::u, {}, threads, &counts);
    s = secondsSince(t);
    return set;
  };
  LinkingCounts one_counts, many_counts;
  double one_s = 0.0, many_s = 0.0;
  const auto one = run(1, one_counts, one_s);
  const int threads = std::max(opt.threads, 4);
  const auto many = run(static_cast<pcl_ribbons::thread_count>(threads), many_counts, many_s);
  std::printf("linker_u_one_thread_s %.3f\n", one_s);
  std::printf(
    "linker_u_threads_s %.3f (%d threads, %.2fx; %zu of %zu blocks grown ahead, %zu ribbons "
    "replayed, %zu grown again; %s)\n",
    many_s,
    threads,
    one_s / many_s,
    many_counts.blocks_ahead,
    many_counts.blocks,
    many_counts.ribbons_replayed,
    many_counts.ribbons_regrown,
    one.points == many.points && one.offsets == many.offsets ? "the same ribbons"
                                                             : "DIFFERENT RIBBONS");
}

/** One level of reverse subdivision of the v-ribbons. */
void
timeDecimation(const Options& opt,
               const std::shared_ptr<const pcl_ribbons::RibbonGraph>& graph,
               const std::shared_ptr<const pcl_ribbons::RibbonSet>& v,
               double ribbons_s)
{
  pcl_ribbons::RibbonDecimator decimator;
  decimator.setInput(graph, v);
  decimator.setNumberOfThreads(opt.threads);
  const auto t_lod = std::chrono::steady_clock::now();
  const auto level = decimator.computeCoarsest();
  const double lod_s = secondsSince(t_lod);
  std::printf("decimation_one_level_s %.3f (%.1f%% of estimation; %zu -> %zu points)\n",
              lod_s,
              100.0 * lod_s / ribbons_s,
              graph->size(),
              level.graph.size());
}

/**
 * Stroke geometry for a moving camera (cross-hatching, buffers warm after the first view); then
 * the drawing stage as the tools run it: the stroke layout, then strokes thinned to 3 px at
 * 800 x 800, for hatching (v-ribbons) and cross-hatching (both sets), and a rebuild after a zoom,
 * the least of three runs each.
 */
void
timeDrawing(const Options& opt,
            const std::shared_ptr<const pcl_ribbons::RibbonGraph>& graph,
            const std::shared_ptr<const pcl_ribbons::RibbonSet>& u,
            const std::shared_ptr<const pcl_ribbons::RibbonSet>& v,
            double ribbons_s)
{
  const pcl_ribbons::StrokeSource strokes(graph, { u, v }, opt.threads);
  pcl_ribbons::StrokeParams style;
  style.style = pcl_ribbons::StrokeStyle::cross_hatching;
  pcl_ribbons::StrokeGeometry geometry;
  double rebuild_s = 0.0;
  const int views = 6;
  for (int i = 0; i <= views; ++i) {
    const auto cam =
      pcl_ribbons::Camera::fit(Eigen::Vector3f(-0.017f, 0.11f, 0.f), 0.1f, 60.f * i, 15.f);
    const auto t0 = std::chrono::steady_clock::now();
    pcl_ribbons::buildStrokes(strokes, cam, style, geometry, opt.threads);
    if (i > 0)
      rebuild_s += secondsSince(t0);
  }
  std::printf("strokes_rebuild_s %.3f (cross-hatching, mean of %d views, %zu ink vertices)\n",
              rebuild_s / views,
              views,
              geometry.shaded.positions.size());
  for (const bool cross : { false, true }) {
    style.style =
      cross ? pcl_ribbons::StrokeStyle::cross_hatching : pcl_ribbons::StrokeStyle::hatching;
    style.spacing = 3.f;
    const char* name = cross ? "cross" : "hatching";
    double drawing_s = 1e30, zoom_s = 1e30;
    for (int run = 0; run < 3; ++run) {
      const auto t0 = std::chrono::steady_clock::now();
      const pcl_ribbons::StrokeSource source(
        graph,
        cross ? std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>>{ u, v }
              : std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>>{ v },
        opt.threads);
      auto cam = pcl_ribbons::Camera::fit(Eigen::Vector3f(-0.017f, 0.11f, 0.f), 0.1f, 0.f, 0.f);
      cam.width_px = cam.height_px = 800;
      pcl_ribbons::buildStrokes(source, cam, style, geometry, opt.threads);
      drawing_s = std::min(drawing_s, secondsSince(t0));
      cam.view_angle_deg *= 0.5f; // zoom in twice
      const auto t1 = std::chrono::steady_clock::now();
      pcl_ribbons::buildStrokes(source, cam, style, geometry, opt.threads);
      zoom_s = std::min(zoom_s, secondsSince(t1));
    }
    std::printf("drawing_%s_spacing3_s %.3f (%.1f%% of estimation)\n",
                name,
                drawing_s,
                100.0 * drawing_s / ribbons_s);
    std::printf("drawing_%s_zoom_rebuild_s %.3f (%.1f ms per million points)\n",
                name,
                zoom_s,
                1e3 * zoom_s / (static_cast<double>(graph->size()) / 1e6));
  }
}

/**
 * PCL's normals at our wide neighbourhood too (the same neighbours searched), then at k: the last
 * line counts frames, links and both sets against PCL at k.
 */
void
timePclNormals(const Options& opt,
               const pcl::PointCloud<pcl::PointXYZ>::Ptr& cloud,
               double ours_s,
               bool searched_only)
{
  const auto pclNormals = [&](int k) {
    pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(opt.threads);
    ne.setInputCloud(cloud);
    ne.setKSearch(k);
    pcl::PointCloud<pcl::Normal> normals;
    const auto t0 = std::chrono::steady_clock::now();
    ne.compute(normals);
    return secondsSince(t0);
  };
  const int searched = std::max(opt.k, opt.wide_k);
  if (searched > opt.k) {
    const double wide_s = pclNormals(searched);
    std::printf("pcl_normal_estimation_omp_k%d_s %.3f\n", searched, wide_s);
    std::printf("ratio_vs_pcl_normals_k%d %.3f\n", searched, ours_s / wide_s);
    if (searched_only)
      return;
  }
  const double pcl_s = pclNormals(opt.k);
  std::printf("pcl_normal_estimation_omp_s %.3f\n", pcl_s);
  std::printf("ratio_vs_pcl_normals %.3f\n", ours_s / pcl_s);
}

} // namespace

int
main(int argc, char** argv)
{
  const Options opt = parse(argc, argv);
  if (opt.quality)
    qualityTable(opt.mesh);
  if (!opt.speed)
    return 0;
  const auto cloud = sampleMesh(opt.mesh, opt.points, opt.seed);
  std::printf("cloud %d points sampled from %s, k %d, wide k %d, threads %d\n",
              opt.points,
              opt.mesh.c_str(),
              opt.k,
              opt.wide_k,
              opt.threads);
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  const double ribbons_s = timeEstimation(opt, cloud, est);
  timeKnn(opt, *cloud);
  const auto graph = est.getGraph();
  if (!opt.core)
    timeField(opt, cloud, ribbons_s);
  std::shared_ptr<pcl_ribbons::RibbonSet> u, v;
  const double link_s = timeLinker(opt, graph, ribbons_s, u, v);
  timeOneSetOnThreads(opt, *graph);
  if (!opt.core) {
    timeDecimation(opt, graph, v, ribbons_s);
    timeDrawing(opt, graph, u, v, ribbons_s);
  }
  timePclNormals(opt, cloud, ribbons_s + link_s, opt.core);
  return 0;
}
