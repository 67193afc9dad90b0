// pcd_to_ribbons on the whole cloud in memory: reads, estimates, links, decimates, draws, writes.
#include "pcd_to_ribbons.h"
#include "picture.h"

#include <optional>

#include <pcl_ribbons/files.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_render.h>
#include <pcl_ribbons/svg_export.h>

namespace ribbons_app::pcd_to_ribbons {

Made
run(const Request& q, OutputFiles& files)
{
  const auto t_start = std::chrono::steady_clock::now();
  Made m;
  Timings& t = m.t;
  Progress progress(q.quiet, q.verbose);
  progress.stage("reading " + q.input);
  auto t0 = std::chrono::steady_clock::now();
  LoadedCloud cloud;
  PipelineResult full;
  const PipelineOptions& po = q.shared.pipeline;
  if (q.ribbons_input) {
    full = loadRibbons(q.input, po);
    t.load = seconds(t0);
    progress.done();
  }
  else {
    cloud = loadCloud(q.input);
    t.load = seconds(t0);
    progress.done();
    progress.detail(std::to_string(cloud.fields.width * cloud.fields.height) + " points, " +
                    std::to_string(cloud.finite) + " finite" +
                    (cloud.has_normals ? ", with normals" : ""));
    full = runPipeline(cloud, po, progress, t);
  }
  const Ribbons r = po.lod > 0 ? decimate(full.full, po.lod, po.threads, progress, t) : full.full;
  m.points = q.ribbons_input ? full.full.graph->rows() : full.frames.size();
  m.valid = full.valid;
  m.duplicates = full.duplicates;
  m.cautions = full.cautions;
  m.outliers = full.outliers;
  m.threads_used = full.threads_used;
  m.origin = full.origin;
  m.lod_points = r.graph->size();

  t0 = std::chrono::steady_clock::now();
  if (!q.out.ribbons.empty()) {
    progress.stage("writing " + q.out.ribbons);
    if (endsWith(q.out.ribbons, ".vtp") || endsWith(q.out.ribbons, ".VTP"))
      pcl_ribbons::saveRibbonsVTP(files.temporaryFor(q.out.ribbons),
                                  *r.graph,
                                  r.sets(),
                                  po.lod == 0 ? inputColours(cloud) : std::vector<std::uint8_t>{},
                                  full.origin);
    else
      pcl_ribbons::saveRibbonsPLY(
        files.temporaryFor(q.out.ribbons), *r.graph, r.sets(), full.origin);
    progress.done();
  }
  if (!q.out.frames.empty()) {
    progress.stage("writing " + q.out.frames);
    writeFrames(files.temporaryFor(q.out.frames), cloud, full);
    progress.done();
  }
  t.writing += seconds(t0);

  std::optional<pcl_ribbons::Camera> drawn; // the pictures' camera, for the stats
  if (!q.out.png.empty() || !q.out.svg.empty()) {
    progress.stage("drawing");
    t0 = std::chrono::steady_clock::now();
    const pcl_ribbons::StrokeSource source(r.graph, r.drawn(q.shared.style.style), po.threads);
    CameraOptions options = q.shared.cameraFor(q.distance);
    options.origin = full.origin;
    if (!q.ribbons_input)
      options.sensor = sensorFacts(cloud);
    CameraChoice choice;
    pcl_ribbons::Camera camera = fittedCamera(
      *r.graph, options, static_cast<float>(q.width) / static_cast<float>(q.height), &choice);
    const pcl_ribbons::StrokeParams style = drawnStyle(q.shared.style, q.shared.lines, choice);
    m.contours = style.contours;
    camera.width_px = q.width;
    camera.height_px = q.height;
    drawn = camera;
    m.camera = choice;
    if (!q.shared.save_camera.empty())
      pcl_ribbons::writeFileAtomically(
        files.temporaryFor(q.shared.save_camera),
        cameraFileText(cameraFileOf(camera, *r.graph, options, q.width, q.height)));
    if (!q.out.png.empty())
      pcl_ribbons::savePNG(files.temporaryFor(q.out.png),
                           renderPicture(source, camera, style, po.threads));
    if (!q.out.svg.empty()) {
      pcl_ribbons::SvgOptions so;
      so.width = q.width;
      so.height = q.height;
      pcl_ribbons::saveSVG(files.temporaryFor(q.out.svg), source, camera, style, so);
    }
    t.rendering = seconds(t0);
    progress.done();
  }

  t0 = std::chrono::steady_clock::now();
  m.figures = figures(r, po.threads);
  if (!q.out.stats.empty()) {
    nlohmann::ordered_json j = statsHead(q, m, parametersJson(q));
    if (drawn)
      j["camera"] = cameraJson(*drawn, full.origin, q, m);
    j["timings_s"] = timingsJson(t, seconds(t0), seconds(t_start));
    pcl_ribbons::writeFileAtomically(files.temporaryFor(q.out.stats), j.dump(2) + "\n");
  }
  m.written = files.commit();
  m.total = seconds(t_start);
  return m;
}

} // namespace ribbons_app::pcd_to_ribbons
