// The command-line options both tools share, their validators, and parsing with one-line errors.
#include "app_common.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <tuple>

namespace ribbons_app {

namespace {

/** Edit distance, for "did you mean". */
std::size_t
editDistance(const std::string& a, const std::string& b)
{
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j)
    row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({ row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1) });
      diag = up;
    }
  }
  return row[b.size()];
}

/** The exit code for a value an option's validator refused. */
Exit
codeOf(const std::string& option)
{
  if (option == "-k" || option == "--radius")
    return bad_k;
  if (option == "--wmax" || option == "--tau")
    return bad_style_value;
  return usage;
}

/** A validator that accepts what `parse` accepts and says what it says otherwise. */
CLI::Validator
parsedBy(std::function<void(const std::string&)> parse, const std::string& description)
{
  return CLI::Validator(
    [parse](std::string& text) -> std::string {
      try {
        parse(text);
      } catch (const Failure& f) {
        return f.what();
      }
      return {};
    },
    description);
}

} // namespace

CLI::Validator
finiteRange(double lo, double hi, bool open_high)
{
  const std::string range =
    "[" + CLI::detail::to_string(lo) + ", " + CLI::detail::to_string(hi) + (open_high ? ")" : "]");
  return CLI::Validator(
    [=](std::string& text) -> std::string {
      double v = 0.0;
      std::size_t used = 0;
      try {
        v = std::stod(text, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != text.size() || text.empty() || !std::isfinite(v))
        return "expected a finite number in " + range + "; got \"" + text + "\"";
      if (v < lo || v > hi || (open_high && v >= hi))
        return "expected a number in " + range + "; got " + text;
      return {};
    },
    "NUMBER in " + range);
}

void
SharedOptions::add(CLI::App& app, bool viewer)
{
  viewer_ = viewer;
  PipelineOptions& po = pipeline;
  app.add_option("-k", po.k, "neighbours per point (H_p, the local spacing)")
    ->check(finiteRange(3, 1000))
    ->capture_default_str();
  app
    .add_option("--wide-k",
                po.wide_k,
                "neighbours of the frame's PCA and the link candidates when above -k "
                "(0 = the paper's single k; docs/design.md, \"The wide neighbourhood\")")
    ->check(finiteRange(0, 1000))
    ->capture_default_str();
  if (!viewer)
    app.add_option("--radius", po.radius, "use every neighbour within this distance instead of k")
      ->check(finiteRange(0, 1e30))
      ->capture_default_str();
  app.add_option("--threads", po.threads, "threads, 0 = all cores (results do not depend on it)")
    ->check(CLI::Range(0u, 1024u))
    ->capture_default_str();
  app.add_option("--seed", po.seed, "seed of the pseudo-random start orders")
    ->check(CLI::Validator(
      [](std::string& text) -> std::string {
        const bool digits =
          !text.empty() && text.size() <= 20 &&
          std::all_of(text.begin(), text.end(), [](unsigned char c) { return std::isdigit(c); });
        return digits ? std::string() : "expected a whole number from 0 to 2^64 - 1; got " + text;
      },
      "UINT64"))
    ->capture_default_str();
  app
    .add_option("--viewpoint",
                po.viewpoint,
                "orient the normals towards X,Y,Z, or towards the input's own VIEWPOINT with "
                "'sensor' (a scan's sensor), and draw one shaded strip a ribbon "
                "(default: unoriented normals, two strips)")
    ->check(parsedBy(
      [](const std::string& text) {
        if (text != "sensor")
          parseViewpoint(text);
      },
      "sensor|X,Y,Z"));
  app
    .add_option("--field",
                po.field,
                "what u-ribbons follow: the paper's aligned frames, the directions of largest "
                "curvature (v: smallest), or the input's dir_x dir_y dir_z fields "
                "(docs/design.md, \"Direction fields\")")
    ->check(CLI::IsMember({ "paper", "curvature", "input" }))
    ->capture_default_str();
  app.add_flag("--one-sided-links",
               "the paper's links: each point's nearest neighbour in its cones, not made mutual "
               "(default: mutual where they can be, for longer ribbons)");
  app
    .add_option("--remove-outliers",
                po.remove_outliers,
                "first take out the points whose mean distance to their k nearest exceeds the "
                "cloud's mean by more than this many standard deviations (PCL's "
                "StatisticalOutlierRemoval rule; 0: keep every point; 1 takes out nearly every "
                "stray but also the sparsest sixth of a randomly sampled surface, 2 three "
                "quarters of the strays and 3% of it); they get no frame, as non-finite points")
    ->check(finiteRange(0, 100))
    ->capture_default_str();
  app.add_flag("--keep-strays",
               po.keep_strays,
               "give a frame to every point, strays too: by default points far off the surface "
               "their neighbours sample (3 times their neighbours' spacing, or 4 times the "
               "cloud's median in a volume rather than on a surface) have none, as their "
               "ribbons draw wide wedges (docs/design.md, \"Input\")");
  app.add_flag("--keep-depth-steps",
               po.keep_depth_steps,
               "estimate depths quantised in steps as they are: by default, where the depths "
               "along the sensor's axis come in steps coarser than the points' spacing (a Kinect "
               "or stereo camera at range), the frames are estimated on the points moved onto "
               "their neighbourhood's plane within their step, as the terraces' own normals face "
               "the sensor (docs/design.md, \"Input\")");
  app.add_option("--style", style_name, "picture style")
    ->check(CLI::IsMember({ "shaded", "hatching", "cross", "silhouette" }))
    ->capture_default_str();
  CLI::Option* contour_flag =
    app.add_flag("--contours",
                 contours,
                 "silhouette: draw contour lines one pen wide (where n.v changes sign between "
                 "samples, at points seen edge on and along the data's edges that are outlines; "
                 "docs/design.md) instead of the paper's fins (section 5.2); the default for a "
                 "picture seen from the cloud's sensor");
  app.add_flag("--fins",
               fins,
               "silhouette: draw the paper's fins (section 5.2), even from the cloud's sensor; the "
               "default for other pictures")
    ->excludes(contour_flag);
  wmax = app
           .add_option("--wmax",
                       style.wmax,
                       "maximum stroke width, times the local spacing H_p (default 0.6; 1.5 for "
                       "shaded, 3 for silhouette)")
           ->check(finiteRange(1e-3, 20));
  tau = app.add_option("--tau", style.tau, "width threshold (default 0.1; 0.7 for silhouette)")
          ->check(finiteRange(0, 1, true));
  spacing =
    app
      .add_option("--spacing",
                  style.spacing,
                  "strokes about this many pixels apart on screen, whatever the point density "
                  "(0: every ribbon, as the paper draws them; default 3 for hatching and cross, 0 "
                  "for shaded and silhouette)")
      ->check(finiteRange(0, 1000));
  size = viewer ? "1000x800" : "800x800";
  // A window larger than the screen's frame buffer hangs the X server's software renderer.
  max_size = viewer ? 4096 : 16384;
  app.add_option("--size", size, viewer ? "window size WIDTHxHEIGHT" : "picture size WIDTHxHEIGHT")
    ->check(parsedBy([most = max_size](const std::string& text) { parseSize(text, most); },
                     "WIDTHxHEIGHT"))
    ->capture_default_str();
  app.add_option("--azimuth", azimuth, "camera azimuth about +y in degrees, 0 = from +z")
    ->check(finiteRange(-3600, 3600))
    ->capture_default_str();
  app.add_option("--elevation", elevation, "camera elevation in degrees")
    ->check(finiteRange(-90, 90))
    ->capture_default_str();
  app
    .add_option("--fit",
                fit,
                "bulk: the camera frames the bulk of the points tightly (stray points far out are "
                "left out); all: the bounding sphere of every point (earlier versions' framing)")
    ->check(CLI::IsMember({ "bulk", "all" }))
    ->capture_default_str();
  app
    .add_option("--camera",
                camera,
                "fit: look at the cloud from --azimuth/--elevation; sensor: as the scan's sensor "
                "saw it (PCL's convention: from the origin of the points' frame along +z, +y "
                "down in the picture; the PCD's VIEWPOINT is the sensor's pose in the world); "
                "default: the sensor's for an organized cloud (height > 1) or one with a "
                "VIEWPOINT other than identity, fit for the rest (the first line says which)")
    ->check(CLI::IsMember({ "fit", "sensor" }));
  app
    .add_option("--camera-file",
                camera_file,
                "draw the view of a camera file (.cam, as --save-camera or pcl_viewer save "
                "them; without --size, its window size): exit 3 if there is no such file, 4 if "
                "it is not one");
  app.add_option("--save-camera",
                 save_camera,
                 viewer ? "where the v key saves the view as a camera file (.cam, pcl_viewer's "
                          "format; with --exit, the first frame's; default ribbons_viewer.cam)"
                        : "write the picture's camera as a camera file (.cam, pcl_viewer's "
                          "format, for pcl_viewer -cam or --camera-file)");
  pen = app
          .add_option("--pen",
                      style.pen,
                      "the widest stroke in pixels on screen (the paper's rule sets each "
                      "stroke's share of it), so that sparse and dense clouds are drawn with the "
                      "same pen; 0: widths follow the local spacing H_p (default: the width of "
                      "strokes --spacing apart, 4.05 px at the defaults, for hatching and cross; "
                      "none for silhouette and shaded)")
          ->check(finiteRange(0, 1000));
  app
    .add_option("--light",
                light,
                "hatch by a light fixed to the camera, AZ,EL degrees right of and above the eye: "
                "W = Wmax (1 - max(0, n.l) - tau) with n turned towards the eye (0,0, the "
                "default, is the paper's rule, |n.v|; hatching and cross)")
    ->check(parsedBy([](const std::string& text) { parseLight(text); }, "AZ,EL"));
  app.add_option("--up", up, "the picture's up direction X,Y,Z (default +y, or the sensor's)")
    ->check(parsedBy([](const std::string& text) { parseTriple(text, "--up"); }, "X,Y,Z"));
}

CameraOptions
SharedOptions::cameraFor(float distance) const
{
  CameraOptions c;
  c.azimuth = azimuth;
  c.elevation = elevation;
  c.distance = distance;
  c.fit = fit;
  c.camera = camera;
  c.up = up;
  c.file = file;
  c.file_path = camera_file;
  return c;
}

void
SharedOptions::finish(const CLI::App& app)
{
  if (camera == "sensor" && (azimuth != 0.f || elevation != 0.f))
    throw Failure(usage,
                  "--azimuth and --elevation turn the fitted camera; --camera sensor looks from "
                  "the sensor itself.");
  if (!camera_file.empty()) {
    for (const char* o : { "--camera", "--azimuth", "--elevation", "--distance", "--up", "--fit" })
      if (app.get_option_no_throw(o) && app.count(o) > 0)
        throw Failure(usage,
                      std::string("--camera-file gives the whole view; ") + o +
                        " would change it.");
    file = std::make_shared<const CameraFile>(readCameraFile(camera_file));
    // Its window's size, where --size does not say otherwise (and the tool can make it).
    if (app.count("--size") == 0 && file->width >= 16 && file->height >= 16 &&
        file->width <= max_size && file->height <= max_size)
      size = std::to_string(file->width) + "x" + std::to_string(file->height);
  }
  pipeline.mutual_links = app.count("--one-sided-links") == 0;
  style.style = parseStyle(style_name);
  lines = contours ? SilhouetteLines::contours
                   : (fins ? SilhouetteLines::fins : SilhouetteLines::by_camera);
  if (style.style == pcl_ribbons::StrokeStyle::cross_hatching)
    pipeline.want_u = pipeline.want_v = true;
  applyStyleDefaults(style, wmax->count() > 0, tau->count() > 0, spacing->count() > 0, pen->count() > 0);
  if (!light.empty()) {
    std::tie(style.light_azimuth_deg, style.light_elevation_deg) = parseLight(light);
    if (!viewer_ && (style.style == pcl_ribbons::StrokeStyle::shaded ||
                     style.style == pcl_ribbons::StrokeStyle::silhouette))
      throw Failure(usage,
                    "--light sets the tone of hatching and cross-hatching; --style " + style_name +
                      " has none.");
  }
}

int
parseCommandLine(CLI::App& app, int argc, char** argv, const char* tool)
{
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ExtrasError& e) {
    // An unknown option: name the nearest known one.
    std::string message = e.what();
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a.size() < 2 || a[0] != '-' || app.get_option_no_throw(a.substr(0, a.find('='))))
        continue;
      std::string best;
      std::size_t best_d = 4;
      for (const CLI::Option* o : app.get_options())
        for (const std::string& name : o->get_lnames()) {
          const std::size_t d = editDistance(a.substr(0, a.find('=')), "--" + name);
          if (d < best_d) {
            best_d = d;
            best = "--" + name;
          }
        }
      message = "unknown option " + a + (best.empty() ? "" : "; did you mean " + best + "?");
      break;
    }
    std::fprintf(stderr, "%s: %s (see --help)\n", tool, printable(message).c_str());
    return usage;
  } catch (const CLI::ValidationError& e) {
    const std::string what = e.what();
    std::fprintf(stderr, "%s: %s (see --help)\n", tool, printable(what).c_str());
    return codeOf(what.substr(0, what.find(':')));
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%s: %s (see --help)\n", tool, printable(e.what()).c_str());
    return usage;
  }
  return -1;
}

} // namespace ribbons_app
