// pcd_to_ribbons' report: the --stats JSON and the summary on stdout.
#include "pcd_to_ribbons.h"

#include <algorithm>
#include <cstdio>

namespace ribbons_app::pcd_to_ribbons {

namespace {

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

} // namespace

nlohmann::ordered_json
parametersJson(const Request& q)
{
  const PipelineOptions& po = q.shared.pipeline;
  nlohmann::ordered_json p;
  p["k"] = po.radius > 0.0 ? 0 : po.k;
  p["wide_k"] = po.radius > 0.0 ? 0 : po.wide_k;
  p["radius"] = po.radius;
  p["seed"] = po.seed;
  p["threads"] = po.threads;
  p["ribbons"] = q.ribbons;
  p["links"] = po.mutual_links ? "mutual" : "one-sided";
  p["viewpoint"] = po.viewpoint.empty() ? nullptr : nlohmann::ordered_json(po.viewpoint);
  p["use_normals"] = po.use_normals;
  p["field"] = po.field;
  p["remove_outliers"] = po.remove_outliers;
  p["keep_strays"] = po.keep_strays;
  p["keep_depth_steps"] = po.keep_depth_steps;
  p["lod"] = po.lod;
  p["style"] = q.shared.style_name;
  p["wmax"] = q.shared.style.wmax;
  p["tau"] = q.shared.style.tau;
  p["spacing"] = q.shared.style.spacing;
  p["size"] = std::to_string(q.width) + "x" + std::to_string(q.height);
  p["azimuth"] = q.shared.azimuth;
  p["elevation"] = q.shared.elevation;
  p["distance"] = q.distance;
  p["fit"] = q.shared.fit;
  p["camera"] = q.shared.camera.empty() ? "auto" : q.shared.camera;
  p["camera_file"] =
    q.shared.camera_file.empty() ? nullptr : nlohmann::ordered_json(q.shared.camera_file);
  p["pen"] = q.shared.style.pen;
  p["light"] = { q.shared.style.light_azimuth_deg, q.shared.style.light_elevation_deg };
  p["up"] = q.shared.up.empty() ? nullptr : nlohmann::ordered_json(q.shared.up);
  return p;
}

nlohmann::ordered_json
statsHead(const Request& q, const Made& m, nlohmann::ordered_json parameters)
{
  const RibbonFigures& f = m.figures;
  nlohmann::ordered_json j;
  j["version"] = PCL_RIBBONS_VERSION;
  j["input"] = { { "path", q.input }, { "points", m.points } };
  j["parameters"] = std::move(parameters);
  j["points"] = m.points;
  j["valid_points"] = m.valid;
  j["duplicate_points"] = m.duplicates;
  j["outliers_removed"] = m.outliers;
  // Points far off the surface their neighbours sample: no frame (EstimationReport::strays).
  j["strays"] = m.cautions.strays;
  // Neighbourhoods holding two surfaces a little apart (EstimationReport::two_layer_share).
  j["two_layers"] = { { "share", m.cautions.two_layer_share },
                      { "separation", m.cautions.two_layer_separation } };
  // Depth quantised in steps along the sensor's axis (EstimationReport::depth_step_share): the
  // share of terraced neighbourhoods, their median step over H_p and roughness, the points whose
  // frames were mended.
  j["depth_steps"] = { { "share", m.cautions.depth_step_share },
                       { "step", m.cautions.depth_step },
                       { "roughness", m.cautions.depth_step_roughness },
                       { "mended", m.cautions.depth_steps_mended } };
  // Points whose frame's neighbourhood lies along one line even over the wide one (scan lines
  // farther apart than it reaches): their normals are the noise's.
  j["linear_neighbourhoods"] = m.cautions.linear;
  // A float's step at the largest coordinate over the median H_p: from 0.25 up the positions
  // were rounded to a lattice a good part of their spacing wide when stored as float.
  j["float_step_over_spacing"] = m.cautions.float_step;
  // The input normals (if any): the share of neighbouring pairs facing opposite ways, and whether
  // their signs were therefore not used (turned towards a viewpoint, or at random).
  j["input_normals"] = { { "opposite_pairs", m.cautions.normals_opposite_share },
                         { "signs_used", !m.cautions.normal_signs_dropped } };
  // What the outputs' coordinates are relative to (x, y, z stored as double far from zero keep
  // their precision as floats): the input's own are theirs plus this.
  j["origin"] = { m.origin.x(), m.origin.y(), m.origin.z() };
  j["threads"] = m.threads_used;
  if (f.has_u)
    j["u"] = statsJson(f.u);
  if (f.has_v)
    j["v"] = statsJson(f.v);
  j["uv_abs_cos_mean"] = f.crossing ? nlohmann::ordered_json(f.uv_abs_cos) : nullptr;
  j["lod"] = q.shared.pipeline.lod;
  if (q.shared.pipeline.lod > 0)
    j["lod_points"] = m.lod_points;
  return j;
}

nlohmann::ordered_json
timingsJson(const Timings& t, double statistics, double total)
{
  const double staged =
    t.load + t.estimation + t.linking + t.decimation + t.rendering + t.writing + statistics;
  nlohmann::ordered_json timings;
  timings["load"] = t.load;
  timings["estimation"] = t.estimation;
  timings["linking"] = t.linking;
  timings["decimation"] = t.decimation;
  timings["rendering"] = t.rendering;
  timings["writing"] = t.writing;
  timings["statistics"] = statistics;
  timings["other"] = std::max(0.0, total - staged);
  timings["total"] = std::max(total, staged);
  if (!t.estimation_stages.empty()) {
    // Inside "estimation", so not added into the total.
    nlohmann::ordered_json stages;
    for (const auto& stage : t.estimation_stages) {
      std::string name = stage.first; // "spatial order" -> "spatial_order"
      std::replace(name.begin(), name.end(), ' ', '_');
      stages[name] = stage.second;
    }
    timings["estimation_stages"] = stages;
  }
  return timings;
}

void
report(const Request& q, const Made& m)
{
  if (q.quiet)
    return;
  const RibbonFigures& f = m.figures;
  if (!m.camera.camera.empty()) {
    std::string line = m.camera.line();
    if (q.shared.style.style == pcl_ribbons::StrokeStyle::silhouette)
      line += m.contours ? ", silhouettes as contour lines" : ", silhouettes as fins";
    std::printf("%s\n", printable(line).c_str());
  }
  std::printf("%s: %zu points, %zu with a frame, %d threads\n",
              printable(q.input).c_str(),
              m.points,
              m.valid,
              m.threads_used);
  if (q.shared.pipeline.lod > 0)
    std::printf("  after %d level(s) of reverse subdivision: %s%s%s\n",
                q.shared.pipeline.lod,
                f.has_u ? ("u-ribbons on " + std::to_string(f.u.points) + " points").c_str() : "",
                f.has_u && f.has_v ? ", " : "",
                f.has_v ? ("v-ribbons on " + std::to_string(f.v.points) + " points").c_str() : "");
  if (f.has_u)
    std::printf("  u: %zu ribbons, mean length %.1f, weighted mean length %.1f\n",
                f.u.ribbons,
                f.u.mean_length,
                f.u.weighted_mean_length);
  if (f.has_v)
    std::printf("  v: %zu ribbons, mean length %.1f, weighted mean length %.1f\n",
                f.v.ribbons,
                f.v.mean_length,
                f.v.weighted_mean_length);
  std::printf("  time: read %.2f s, estimation %.2f s, linking %.2f s, decimation %.2f s, "
              "drawing %.2f s, total %.2f s\n",
              m.t.load,
              m.t.estimation,
              m.t.linking,
              m.t.decimation,
              m.t.rendering,
              m.total);
  if (m.outliers > 0)
    std::printf("  %zu outliers taken out (--remove-outliers): no frame\n", m.outliers);
  if (m.duplicates > 0)
    std::printf("  %zu rows repeat an earlier row's point (counted once; they take its frame)\n",
                m.duplicates);
  for (const std::string& line :
       pcl_ribbons::estimationCautions(m.cautions, pcl_ribbons::RemedyStyle::tool))
    std::printf("  %s\n", printable(line).c_str());
  if (m.origin != Eigen::Vector3d::Zero())
    std::printf("  coordinates relative to the origin %.17g %.17g %.17g (the input's are far from "
                "zero, stored as double: add it back for them)\n",
                m.origin.x(),
                m.origin.y(),
                m.origin.z());
  for (const auto& p : m.written)
    std::printf("  wrote %s\n", printable(p).c_str());
}

nlohmann::ordered_json
cameraJson(const pcl_ribbons::Camera& camera,
           const Eigen::Vector3d& origin,
           const Request& q,
           const Made& m)
{
  const auto point = [&](const Eigen::Vector3f& p) {
    const Eigen::Vector3d q = p.cast<double>() + origin;
    return nlohmann::ordered_json::array({ q.x(), q.y(), q.z() });
  };
  const Eigen::Vector3f& up = camera.up;
  nlohmann::ordered_json j;
  j["eye"] = point(camera.eye);
  j["focal"] = point(camera.focal);
  j["up"] = nlohmann::ordered_json::array({ up.x(), up.y(), up.z() });
  j["view_angle_deg"] = camera.view_angle_deg;
  j["orthographic"] = camera.orthographic;
  j["size"] = nlohmann::ordered_json::array({ camera.width_px, camera.height_px });
  j["chosen"] = m.camera.camera;
  j["why"] = m.camera.why;
  if (q.shared.style.style == pcl_ribbons::StrokeStyle::silhouette)
    j["silhouettes"] = m.contours ? "contours" : "fins";
  return j;
}

} // namespace ribbons_app::pcd_to_ribbons
