// pcd_to_ribbons' command line: its own options on the shared ones, and the checks between them.
#include "pcd_to_ribbons.h"

#include <tuple>

#include <CLI/CLI.hpp>

#include <pcl_ribbons/ribbon_render.h>

namespace ribbons_app::pcd_to_ribbons {

int
parse(int argc, char** argv, Request& q, OutputFiles& files)
{
  CLI::App app{ "pcd_to_ribbons: turns a point cloud (.pcd or .ply; a mesh's vertices count as a "
                "cloud) into ribbons (Runions, Samavati, Prusinkiewicz), and draws them.\n" };
  app.add_option("INPUT", q.input, "the cloud, .pcd or .ply")->required();
  q.shared.add(app, false);
  app
    .add_option("--lod",
                q.shared.pipeline.lod,
                "levels of reverse subdivision applied to the ribbons before drawing and writing; "
                "each set gives a cloud of its own (--frames stays at full resolution)")
    ->check(CLI::Range(0, 8))
    ->capture_default_str();
  app
    .add_option("--ribbons",
                q.ribbons,
                "which ribbons to make and write (hatching draws v, or u where there is no v; "
                "cross draws both)")
    ->check(CLI::IsMember({ "u", "v", "both" }))
    ->capture_default_str();
  app.add_flag("--ignore-normals", "ignore normal_x/y/z fields of the input (default: use them)");
  app.add_option("--distance", q.distance, "camera distance, 0 = fit the cloud")
    ->check(finiteRange(0, 1e30))
    ->capture_default_str();
  app.add_option(
    "-o,--output", q.out.ribbons, "write the ribbons: .ply (reloadable) or .vtp (ParaView)");
  app.add_option("--frames", q.out.frames, "write the input with the frame fields added, .pcd");
  app.add_option("--png", q.out.png, "write a picture, .png (needs an X display; use xvfb-run)");
  app.add_option("--svg", q.out.svg, "write the visible strokes as vector paths, .svg");
  app.add_option("--stats", q.out.stats, "write ribbon statistics, parameters and timings, .json");
  app
    .add_option("--tile-size",
                q.tile_size,
                "cut the cloud into cubic tiles this wide (in its units), estimated one after "
                "the other in bounded memory; 0 = a size from --memory (docs/design.md, "
                "\"Tiles\"); default: one piece")
    ->check(finiteRange(0, 1e30));
  app
    .add_option(
      "--memory",
      q.memory_gb,
      "GB a run may use (default: half the memory available): a run that needs more in one "
      "piece, and asks only for what tiles make (-o, --frames, --lod, --png, --svg, --stats), "
      "runs in tiles; "
      "--tile-size 0 sizes the tiles from it (a tiled run still keeps about " +
        std::to_string(static_cast<int>(tiledFloorBytes(1))) + " bytes a point)")
    ->check(finiteRange(0.01, 1e6));
  app.add_option("--temp-dir",
                 q.temp_dir,
                 "where a tiled run keeps its temporary files (default: $TMPDIR or /tmp)");
  app.add_flag("--ribbons-input",
               q.ribbons_input,
               "INPUT is a ribbons .ply written by -o (a tiled run's too): its ribbons are drawn, "
               "decimated, written and measured as they are, without estimating again");
  app.add_flag("-q,--quiet", q.quiet, "print nothing but errors");
  app.add_flag("-v,--verbose", q.verbose, "print more about each stage");
  app.footer("Exit codes: 0 done; 2 bad usage; 3 no such input (or --camera-file); 4 unreadable "
             "or corrupt input (or --camera-file); "
             "5 unknown input extension; 6 empty cloud; 7 no finite point or no frame; 8 bad -k or "
             "--radius; 9 --wmax or --tau out of range; 10 an output cannot be written; 11 no "
             "display for --png; 12 an unexpected failure; 13 not enough memory.");
  const int code = parseCommandLine(app, argc, argv, "pcd_to_ribbons");
  if (code >= 0)
    return code;
  PipelineOptions& po = q.shared.pipeline;
  po.use_normals = app.count("--ignore-normals") == 0;
  po.want_u = q.ribbons != "v";
  po.want_v = q.ribbons != "u";
  q.shared.finish(app);
  std::tie(q.width, q.height) = parseSize(q.shared.size, q.shared.max_size);
  files.setInputs(q.shared.camera_file.empty()
                    ? std::vector<std::string>{ q.input }
                    : std::vector<std::string>{ q.input, q.shared.camera_file });
  if (!q.out.ribbons.empty())
    files.add("-o", q.out.ribbons, { ".ply", ".vtp" });
  if (!q.out.frames.empty())
    files.add("--frames", q.out.frames, { ".pcd" });
  if (!q.out.png.empty())
    files.add("--png", q.out.png, { ".png" });
  if (!q.out.svg.empty())
    files.add("--svg", q.out.svg, { ".svg" });
  if (!q.out.stats.empty())
    files.add("--stats", q.out.stats, { ".json" });
  if (!q.shared.save_camera.empty()) {
    if (q.out.png.empty() && q.out.svg.empty())
      throw Failure(usage,
                    "--save-camera writes the camera a picture is drawn with: ask for --png or "
                    "--svg too.");
    files.add("--save-camera", q.shared.save_camera, { ".cam" });
  }
  if (q.ribbons_input) {
    if (!q.out.frames.empty())
      throw Failure(
        usage,
        "--frames writes the input cloud with its frames; with --ribbons-input there is "
        "no input cloud (the ribbons file holds the frames: -o writes it again).");
    if (q.tile_size >= 0.0)
      throw Failure(usage,
                    "--ribbons-input draws ribbons made already: --tile-size has nothing to "
                    "cut.");
    refuseOutliersWithRibbonsInput(q.shared.pipeline);
    requireRibbonsPly(q.input);
  }
  if (!q.out.png.empty())
    checkPictureMemory(q.width, q.height);
  std::string why;
  if (!q.out.png.empty() && !pcl_ribbons::displayAvailable(&why))
    throw Failure(no_display, "cannot write --png " + q.out.png + ": " + why);
  return -1;
}

} // namespace ribbons_app::pcd_to_ribbons
