// The drawing stage alone, repeatably: buildStrokes for cross-hatching at 3 px on a ribbons PLY
// (pcd_to_ribbons -o), the full view and a 2x zoom, as ribbons_benchmark draws them. Prints the
// best of N runs (and of the layout, StrokeSource, before) and a hash of the geometry (the same
// hash: the same strokes). For instruction counts that do not depend on the machine's load:
//   valgrind --tool=callgrind --toggle-collect='pcl_ribbons::buildStrokes*'
//     build/benchmark/drawing_benchmark ribbons.ply 1 1 zoom
//
//   drawing_benchmark RIBBONS.ply [THREADS=2] [RUNS=5] [zoom | full: that view only]
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/stroke_geometry.h>

int
main(int argc, char** argv)
{
  if (argc < 2) {
    std::fprintf(stderr, "usage: drawing_benchmark RIBBONS.ply [THREADS] [RUNS] [zoom|full]\n");
    return 2;
  }
  pcl_ribbons::RibbonFileContents c = pcl_ribbons::loadRibbonsPLY(argv[1]);
  auto graph = std::make_shared<const pcl_ribbons::RibbonGraph>(std::move(c.graph));
  std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>> sets;
  for (auto& s : c.sets)
    sets.push_back(std::make_shared<const pcl_ribbons::RibbonSet>(std::move(s)));
  const int threads = argc > 2 ? std::atoi(argv[2]) : 2;
  const int runs = argc > 3 ? std::atoi(argv[3]) : 5;
  const std::string view = argc > 4 ? argv[4] : "";
  if (!view.empty() && view != "zoom" && view != "full") {
    std::fprintf(stderr, "drawing_benchmark: the view is zoom or full, not %s\n", argv[4]);
    return 2;
  }
  const bool only_zoom = view == "zoom", only_full = view == "full";
  pcl_ribbons::StrokeParams style;
  style.style = pcl_ribbons::StrokeStyle::cross_hatching;
  style.spacing = 3.f;
  // The layout (what a new source costs: the budget of the drawing counts it), best of the runs
  // (of three at most).
  double layout_s = 1e30;
  for (int i = 0; i < std::min(3, std::max(1, runs)); ++i) { // at most 3: a profile is of the views
    const auto t0 = std::chrono::steady_clock::now();
    const pcl_ribbons::StrokeSource s(graph, sets, static_cast<unsigned>(threads));
    layout_s = std::min(
      layout_s, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::printf("layout %.4f s (%.1f ms per million points)\n",
              layout_s,
              1e3 * layout_s / (static_cast<double>(graph->size()) / 1e6));
  const pcl_ribbons::StrokeSource source(graph, sets, static_cast<unsigned>(threads));
  // ribbons_benchmark's camera: the bunny, 800 x 800.
  auto cam = pcl_ribbons::Camera::fit(Eigen::Vector3f(-0.017f, 0.11f, 0.f), 0.1f, 0.f, 0.f);
  cam.width_px = cam.height_px = 800;
  if (only_zoom)
    cam.view_angle_deg *= 0.5f;
  pcl_ribbons::StrokeGeometry geometry;
  for (int zoom = only_zoom; zoom < (only_full ? 1 : 2); ++zoom) {
    double best = 1e30;
    for (int i = 0; i < runs; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      pcl_ribbons::buildStrokes(source, cam, style, geometry, static_cast<unsigned>(threads));
      best = std::min(best,
                      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    std::uint64_t h = 1469598103934665603ULL;
    auto mix = [&](const void* d, std::size_t n) {
      const auto* b = static_cast<const unsigned char*>(d);
      for (std::size_t i = 0; i < n; ++i)
        h = (h ^ b[i]) * 1099511628211ULL;
    };
    for (const pcl_ribbons::StripMesh* m : { &geometry.shaded, &geometry.occluders }) {
      mix(m->positions.data(), m->positions.size() * sizeof(m->positions[0]));
      mix(m->normals.data(), m->normals.size() * sizeof(m->normals[0]));
      mix(m->offsets.data(), m->offsets.size() * sizeof(m->offsets[0]));
    }
    std::printf("%s %.4f s (%.1f ms per million points), %zu stroke vertices, %zu occluder "
                "vertices, geometry hash %016llx\n",
                zoom ? "zoom" : "full",
                best,
                1e3 * best / (static_cast<double>(graph->size()) / 1e6),
                geometry.shaded.positions.size(),
                geometry.occluders.positions.size(),
                static_cast<unsigned long long>(h));
    cam.view_angle_deg *= 0.5f;
  }
}
