// pcd_to_ribbons: a point cloud (.pcd or .ply) in; ribbons, frames, pictures and statistics out.
//
//   pcd_to_ribbons INPUT [-o ribbons.ply|.vtp] [--frames frames.pcd] [--png picture.png]
//                  [--svg picture.svg] [--stats stats.json] [options]
//
// Run with --help for every option, its default, and the exit codes.
#include <cstdio>
#include <fstream>
#include <iostream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <pcl/common/io.h>
#include <pcl/console/print.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_render.h>
#include <pcl_ribbons/svg_export.h>

#include "app_common.h"
#include "output_files.h"

using namespace ribbons_app;

namespace {

struct Outputs
{
  std::string ribbons, frames, png, svg, stats;
};

/** The input's fields minus those the frames carry, then the frame fields. */
pcl::PCLPointCloud2
inputWithFrames(const pcl::PCLPointCloud2& input,
                const pcl::PointCloud<pcl_ribbons::RibbonFrame>& frames)
{
  pcl::PCLPointCloud2 f;
  pcl::toPCLPointCloud2(frames, f);
  f.width = input.width;
  f.height = input.height;
  pcl::PCLPointCloud2 kept;
  kept.header = input.header;
  kept.width = input.width;
  kept.height = input.height;
  kept.is_bigendian = input.is_bigendian;
  kept.is_dense = input.is_dense;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> copies; // offset in input, bytes
  for (const auto& field : input.fields) {
    bool taken = false;
    for (const auto& ff : f.fields)
      taken = taken || ff.name == field.name;
    if (taken)
      continue;
    pcl::PCLPointField k = field;
    k.offset = kept.point_step;
    const std::uint32_t bytes =
      pcl::getFieldSize(field.datatype) * std::max<std::uint32_t>(1, field.count);
    kept.fields.push_back(k);
    copies.emplace_back(field.offset, bytes);
    kept.point_step += bytes;
  }
  const std::size_t n = static_cast<std::size_t>(input.width) * input.height;
  kept.row_step = kept.point_step * kept.width;
  kept.data.resize(n * kept.point_step);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t at = 0;
    for (const auto& [offset, bytes] : copies) {
      std::copy_n(
        &input.data[i * input.point_step + offset], bytes, &kept.data[i * kept.point_step + at]);
      at += bytes;
    }
  }
  pcl::PCLPointCloud2 out;
  if (!pcl::concatenateFields(kept, f, out))
    throw Failure(internal, "cannot combine the input fields with the frame fields.");
  out.is_dense = frames.is_dense && input.is_dense;
  return out;
}

void
writeFrames(const std::string& path, const LoadedCloud& cloud, const PipelineResult& r)
{
  const pcl::PCLPointCloud2 merged = inputWithFrames(cloud.fields, r.frames);
  const std::string tmp = path + ".tmp-pcd_to_ribbons";
  pcl::PCDWriter writer;
  if (writer.writeBinaryCompressed(tmp, merged) != 0 ||
      std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw Failure(unwritable_output, "cannot write " + path + ".");
  }
}

nlohmann::ordered_json
statsJson(const pcl_ribbons::RibbonStatistics& s)
{
  nlohmann::ordered_json j;
  j["ribbons"] = s.ribbons;
  j["mean_length"] = s.mean_length;
  j["weighted_mean_length"] = s.weighted_mean_length;
  j["singleton_fraction"] = s.singleton_fraction;
  j["step_over_h_median"] = s.step_over_h_median;
  j["step_over_h_p95"] = s.step_over_h_p95;
  j["turning_angle_deg_mean"] = s.turning_angle_deg_mean;
  return j;
}

/** The sets a picture draws: hatching one (v where there is a v-set, as the paper's Fig. 7a). */
std::vector<pcl_ribbons::RibbonSet>
drawnSets(const PipelineResult& r, pcl_ribbons::StrokeStyle style)
{
  if (style == pcl_ribbons::StrokeStyle::hatching)
    return { r.has_v ? r.v : r.u };
  std::vector<pcl_ribbons::RibbonSet> sets;
  if (r.has_u)
    sets.push_back(r.u);
  if (r.has_v)
    sets.push_back(r.v);
  return sets;
}

std::vector<pcl_ribbons::RibbonSet>
chosenSets(const PipelineResult& r)
{
  std::vector<pcl_ribbons::RibbonSet> sets;
  if (r.has_u)
    sets.push_back(r.u);
  if (r.has_v)
    sets.push_back(r.v);
  return sets;
}

double
seconds(const std::chrono::steady_clock::time_point& t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace

int
main(int argc, char** argv)
{
  CLI::App app{ "pcd_to_ribbons: turns a point cloud (.pcd or .ply; a mesh's vertices count as a "
                "cloud) into ribbons (Runions, Samavati, Prusinkiewicz), and draws them.\n" };
  std::string input;
  PipelineOptions po;
  std::string ribbons = "both", style_name = "hatching", size = "800x800";
  pcl_ribbons::StrokeParams style;
  float azimuth = 0.f, elevation = 0.f, distance = 0.f;
  bool quiet = false, verbose = false;
  Outputs out;
  app.add_option("INPUT", input, "the cloud, .pcd or .ply")->required();
  app.add_option("-k", po.k, "neighbours per point")->capture_default_str();
  app.add_option("--radius", po.radius, "use every neighbour within this distance instead of k")
    ->capture_default_str();
  app.add_option("--threads", po.threads, "threads, 0 = all cores")->capture_default_str();
  app.add_option("--seed", po.seed, "seed of the pseudo-random start orders")
    ->capture_default_str();
  app
    .add_option("--lod",
                po.lod,
                "levels of reverse subdivision (0-8) applied to the ribbons before drawing and "
                "writing; each set gives a cloud of its own (--frames stays at full resolution)")
    ->capture_default_str();
  app
    .add_option("--ribbons",
                ribbons,
                "which ribbons to make and write: u, v or both (hatching draws v, or u where "
                "there is no v; cross draws both)")
    ->check(CLI::IsMember({ "u", "v", "both" }))
    ->capture_default_str();
  app.add_flag("--ignore-normals", "ignore normal_x/y/z fields of the input (default: use them)");
  app.add_option("--viewpoint",
                 po.viewpoint,
                 "orient the normals towards X,Y,Z, or towards the input's own VIEWPOINT with "
                 "'sensor' (a scan's sensor), and draw one shaded strip a ribbon "
                 "(default: unoriented normals, two strips)");
  app.add_flag("--one-sided-links",
               "the paper's links: each point's nearest neighbour in its cones, not made mutual "
               "(default: mutual where they can be, for longer ribbons)");
  app.add_option("--style", style_name, "picture style: shaded, hatching, cross or silhouette")
    ->capture_default_str();
  auto* wmax_opt = app.add_option("--wmax",
                                  style.wmax,
                                  "maximum stroke width, times the local spacing H_p (default 0.6; "
                                  "1.5 for shaded, 3 for silhouette)");
  auto* tau_opt = app.add_option(
    "--tau", style.tau, "width threshold, 0 <= tau < 1 (default 0.1; 0.6 for silhouette)");
  app.add_option("--size", size, "picture size WIDTHxHEIGHT in pixels")->capture_default_str();
  app.add_option("--azimuth", azimuth, "camera azimuth about +y in degrees, 0 = from +z")
    ->capture_default_str();
  app.add_option("--elevation", elevation, "camera elevation in degrees")->capture_default_str();
  app.add_option("--distance", distance, "camera distance, 0 = fit the cloud")
    ->capture_default_str();
  app.add_option("-o", out.ribbons, "write the ribbons: .ply (reloadable) or .vtp (ParaView)");
  app.add_option("--frames", out.frames, "write the input with the frame fields added, .pcd");
  app.add_option("--png", out.png, "write a picture, .png (needs an X display; use xvfb-run)");
  app.add_option("--svg", out.svg, "write the visible strokes as vector paths, .svg");
  app.add_option("--stats", out.stats, "write ribbon statistics and timings, .json");
  app.add_flag("-q,--quiet", quiet, "print nothing but errors");
  app.add_flag("-v,--verbose", verbose, "print more about each stage");
  app.footer("Exit codes: 0 done; 2 bad usage; 3 no such input; 4 unreadable or corrupt input; "
             "5 unknown input extension; 6 empty cloud; 7 no finite point or no frame; 8 bad -k or "
             "--radius; 9 --wmax or --tau out of range; 10 an output cannot be written; 11 no "
             "display for --png.");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "pcd_to_ribbons: " << e.what() << " (see --help)\n";
    return usage;
  }

  WrittenFiles written;
  try {
    const auto t_start = std::chrono::steady_clock::now();
    pcl::console::setVerbosityLevel(verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
    po.use_normals = app.count("--ignore-normals") == 0;
    po.mutual_links = app.count("--one-sided-links") == 0;
    po.want_u = ribbons != "v";
    po.want_v = ribbons != "u";
    style.style = parseStyle(style_name);
    if (style.style == pcl_ribbons::StrokeStyle::cross_hatching)
      po.want_u = po.want_v = true;
    applyStyleDefaults(style, wmax_opt->count() > 0, tau_opt->count() > 0);
    checkPipelineOptions(po);
    checkStyle(style);
    const auto [width, height] = parseSize(size);
    if (!out.ribbons.empty())
      checkOutputPath("-o", out.ribbons, { ".ply", ".vtp" });
    if (!out.frames.empty())
      checkOutputPath("--frames", out.frames, { ".pcd" });
    if (!out.png.empty())
      checkOutputPath("--png", out.png, { ".png" });
    if (!out.svg.empty())
      checkOutputPath("--svg", out.svg, { ".svg" });
    if (!out.stats.empty())
      checkOutputPath("--stats", out.stats, { ".json" });
    std::string why;
    if (!out.png.empty() && !pcl_ribbons::displayAvailable(&why))
      throw Failure(no_display, "cannot write --png " + out.png + ": " + why);

    Progress progress(quiet, verbose);
    Timings t;
    progress.stage("reading " + input);
    auto t0 = std::chrono::steady_clock::now();
    const LoadedCloud cloud = loadCloud(input);
    t.load = seconds(t0);
    progress.done();
    progress.detail(std::to_string(cloud.fields.width * cloud.fields.height) + " points, " +
                    std::to_string(cloud.finite) + " finite" +
                    (cloud.has_normals ? ", with normals" : ""));

    const PipelineResult full = runPipeline(cloud, po, progress, t);
    const PipelineResult r = po.lod > 0 ? decimate(full, po.lod, po.threads, progress, t) : full;

    t0 = std::chrono::steady_clock::now();
    if (!out.ribbons.empty()) {
      progress.stage("writing " + out.ribbons);
      pcl_ribbons::RibbonFileContents contents{ r.graph.xyz, r.frames, chosenSets(r) };
      if (out.ribbons.size() > 4 && out.ribbons.compare(out.ribbons.size() - 4, 4, ".vtp") == 0)
        pcl_ribbons::saveRibbonsVTP(out.ribbons, contents);
      else
        pcl_ribbons::saveRibbonsPLY(out.ribbons, contents);
      written.add(out.ribbons);
      progress.done();
    }
    if (!out.frames.empty()) {
      progress.stage("writing " + out.frames);
      writeFrames(out.frames, cloud, full);
      written.add(out.frames);
      progress.done();
    }
    t.writing += seconds(t0);

    if (!out.png.empty() || !out.svg.empty()) {
      progress.stage("drawing");
      t0 = std::chrono::steady_clock::now();
      const pcl_ribbons::StrokeSource source =
        pcl_ribbons::makeStrokeSource(r.graph, r.frames, drawnSets(r, style.style));
      const pcl_ribbons::Camera camera = fittedCamera(r, azimuth, elevation, distance);
      if (!out.png.empty()) {
        pcl_ribbons::StrokeGeometry geometry;
        pcl_ribbons::buildStrokes(source, camera, style, geometry, static_cast<int>(po.threads));
        pcl_ribbons::RenderOptions ro;
        ro.width = width;
        ro.height = height;
        ro.lit = style.style == pcl_ribbons::StrokeStyle::shaded;
        const Eigen::Vector3f ink =
          ro.lit ? Eigen::Vector3f(0.55f, 0.6f, 0.7f) : Eigen::Vector3f::Zero();
        pcl_ribbons::savePNG(out.png, pcl_ribbons::renderImage({ { &geometry, ink } }, camera, ro));
        written.add(out.png);
      }
      if (!out.svg.empty()) {
        pcl_ribbons::SvgOptions so;
        so.width = width;
        so.height = height;
        pcl_ribbons::saveSVG(out.svg, source, camera, style, so);
        written.add(out.svg);
      }
      t.rendering = seconds(t0);
      progress.done();
    }

    const pcl_ribbons::RibbonStatistics su = r.has_u
                                               ? pcl_ribbons::computeRibbonStatistics(r.u, r.graph)
                                               : pcl_ribbons::RibbonStatistics{};
    const pcl_ribbons::RibbonStatistics sv = r.has_v
                                               ? pcl_ribbons::computeRibbonStatistics(r.v, r.graph)
                                               : pcl_ribbons::RibbonStatistics{};
    // After --lod the u- and v-ribbons lie on different clouds: they cross at no common point.
    const bool crossing = r.has_u && r.has_v && po.lod == 0;
    const double uv = crossing ? pcl_ribbons::meanUVAbsCos(r.u, r.v, r.graph) : 0.0;
    if (!out.stats.empty()) {
      nlohmann::ordered_json j;
      j["points"] = full.frames.size();
      j["valid_points"] = full.valid;
      j["threads"] = r.threads_used;
      if (r.has_u)
        j["u"] = statsJson(su);
      if (r.has_v)
        j["v"] = statsJson(sv);
      if (crossing)
        j["uv_abs_cos_mean"] = uv;
      else
        j["uv_abs_cos_mean"] = nullptr;
      j["lod"] = po.lod;
      if (po.lod > 0)
        j["lod_points"] = r.frames.size();
      nlohmann::ordered_json timings;
      timings["load"] = t.load;
      timings["estimation"] = t.estimation;
      timings["linking"] = t.linking;
      timings["decimation"] = t.decimation;
      timings["rendering"] = t.rendering;
      timings["writing"] = t.writing;
      timings["total"] = seconds(t_start);
      j["timings_s"] = timings;
      pcl_ribbons::writeFileAtomically(out.stats, j.dump(2) + "\n");
      written.add(out.stats);
    }

    if (!quiet) {
      std::printf("%s: %zu points, %zu with a frame, %d threads\n",
                  input.c_str(),
                  full.frames.size(),
                  full.valid,
                  r.threads_used);
      if (po.lod > 0)
        std::printf(
          "  after %d level(s) of reverse subdivision: %s%s%s\n",
          po.lod,
          r.has_u ? ("u-ribbons on " + std::to_string(r.u.points.size()) + " points").c_str() : "",
          r.has_u && r.has_v ? ", " : "",
          r.has_v ? ("v-ribbons on " + std::to_string(r.v.points.size()) + " points").c_str() : "");
      if (r.has_u)
        std::printf("  u: %zu ribbons, mean length %.1f, weighted mean length %.1f\n",
                    su.ribbons,
                    su.mean_length,
                    su.weighted_mean_length);
      if (r.has_v)
        std::printf("  v: %zu ribbons, mean length %.1f, weighted mean length %.1f\n",
                    sv.ribbons,
                    sv.mean_length,
                    sv.weighted_mean_length);
      std::printf("  time: read %.2f s, estimation %.2f s, linking %.2f s, decimation %.2f s, "
                  "drawing %.2f s, total %.2f s\n",
                  t.load,
                  t.estimation,
                  t.linking,
                  t.decimation,
                  t.rendering,
                  seconds(t_start));
      for (const auto& p : written.paths())
        std::printf("  wrote %s\n", p.c_str());
    }
    return ok;
  } catch (const Failure& f) {
    written.removeAll();
    std::fprintf(stderr, "pcd_to_ribbons: %s\n", f.what());
    return f.code;
  } catch (const pcl_ribbons::RibbonFileError& e) {
    written.removeAll();
    std::fprintf(stderr, "pcd_to_ribbons: %s\n", e.what());
    return unwritable_output;
  } catch (const pcl_ribbons::RenderError& e) {
    written.removeAll();
    std::fprintf(stderr, "pcd_to_ribbons: %s\n", e.what());
    return no_display;
  } catch (const std::exception& e) {
    written.removeAll();
    std::fprintf(stderr, "pcd_to_ribbons: unexpected failure: %s\n", e.what());
    return internal;
  }
}
