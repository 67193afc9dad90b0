// The estimation of §3.1 as one list of stages over a tile, the whole cloud being one tile
// (docs/design.md, "Stages").
#include <pcl_ribbons/detail/stage_list.h>

#include <algorithm>
#include <chrono>
#include <cstdio>

#include <pcl_ribbons/ribbon_statistics.h>

#include "stages.h"

namespace pcl_ribbons {
namespace detail {

namespace {

/** Spatial order: the finite points, each once, in spatial order; a tile gives its nodes in order
 * already. */
void
spatialOrderStage(const EstimationParams&, StageContext& c)
{
  if (c.ordered)
    return;
  c.order = spatialOrder(c.input, &c.duplicates, &c.rows.xyz, c.threads);
  c.rows.finite.assign(c.order.size(), 1);
  if (!c.input_normals.empty()) {
    c.normals.resize(c.order.size());
    for (std::size_t i = 0; i < c.order.size(); ++i)
      c.normals[i] = c.input_normals[static_cast<std::size_t>(c.order[i])];
  }
  if (!c.input_directions.empty()) {
    c.directions.resize(c.order.size());
    for (std::size_t i = 0; i < c.order.size(); ++i)
      c.directions[i] = c.input_directions[static_cast<std::size_t>(c.order[i])];
  }
  c.input = PointRows{};
  std::vector<Eigen::Vector3f>().swap(c.input_normals);
  std::vector<Eigen::Vector3f>().swap(c.input_directions);
}

/** Neighbours: the max(k, wide k) nearest (or all within the radius) of every node. */
void
neighboursStage(const EstimationParams& p, StageContext& c)
{
  if (c.search)
    c.neighbours = c.search(c);
  else {
    NeighbourQuery query{ p.searchedNeighbours(), p.k > 0 ? 0.0 : p.radius };
    query.centre = c.search_centre;
    c.neighbours = searchNeighbours(c.rows, query, c.threads);
  }
  // H_p is the mean distance to the k nearest; the PCA and the links take the whole row.
  c.scale = FrameScale{ p.k > 0 ? static_cast<std::size_t>(p.k) : 0 };
}

/** Depth steps: depth quantised in steps, found and mended (docs/design.md, "Input"). */
void
depthStepsStage(const EstimationParams& p, StageContext& c)
{
  c.depth_steps = c.scope.cloud_depth_steps
                    ? *c.scope.cloud_depth_steps
                    : depthSteps(c.rows, c.neighbours, c.scale, c.sensor_origin, c.sensor_axis);
  c.depth_steps.mended = 0;
  if (!p.mend_depth_steps || !c.depth_steps.mend())
    return;
  c.mended = mendDepthSteps(c.rows,
                            c.neighbours,
                            c.scale,
                            c.sensor_origin,
                            c.sensor_axis,
                            c.threads,
                            c.depth_steps,
                            c.scope.core);
  c.use_mended = true;
}

/** Frames: H_p, pruning and the weighted PCA of §3.1.1. */
void
framesStage(const EstimationParams&, StageContext& c)
{
  c.frames = estimateLocalFrames(
    c.framedRows(), c.neighbours, c.normals.empty() ? nullptr : &c.normals, c.threads, c.scale);
}

/** Normal signs: whether the given normals' signs mean anything. */
void
normalSignsStage(const EstimationParams&, StageContext& c)
{
  if (c.normals.empty())
    return;
  if (c.scope.given_signs_dropped < 0)
    checkGivenNormalSigns(c.rows, c.neighbours, c.scale, c.sensor_origin, c.threads, c.frames);
  else if (c.scope.given_signs_dropped > 0)
    dropGivenNormalSigns(c.frames);
}

/** Strays: strays lose their frames; a finished row keeps its tile's decision. */
void
straysStage(const EstimationParams& p, StageContext& c)
{
  c.strays = 0;
  if (!p.reject_strays)
    return;
  std::vector<std::uint8_t> judged;
  if (!c.scope.finished.empty()) {
    judged.assign(c.rows.size(), 1);
    for (const FinishedFrame& f : c.scope.finished) {
      const auto r = static_cast<std::size_t>(f.row);
      judged[r] = 0;
      c.frames.valid[r] = c.frames.valid[r] && f.valid;
    }
  }
  rejectStrays(c.neighbours,
               c.scale,
               c.threads,
               c.frames,
               judged.empty() ? nullptr : &judged,
               c.scope.cloud_median);
  const std::size_t core = c.coreRows();
  for (std::size_t r = 0; r < core; ++r)
    c.strays += c.frames.stray[r];
}

/** Two layers: two surfaces a little apart in one neighbourhood, on the core's rows (read only). */
void
twoLayersStage(const EstimationParams&, StageContext& c)
{
  c.two_layers = twoLayers(c.framedRows(), c.neighbours, c.frames, c.scope.core);
  c.mended = PointRows{}; // the moved points served the frames only
}

/** Direction field (§6 of the paper): the frames follow a direction field. */
void
fieldStage(const EstimationParams& p, StageContext& c)
{
  if (p.field == DirectionField::paper)
    return;
  if (p.field == DirectionField::input && c.directions.size() != c.rows.size())
    throwInvalidInput("the input direction field needs one direction per point.");
  estimateDirectionField(c.rows,
                         c.neighbours,
                         c.frames,
                         p.field,
                         p.field_params,
                         p.field == DirectionField::input ? &c.directions : nullptr,
                         c.threads);
}

/**
 * Alignment and links: Alg. 1 (§3.1.2) and the links of §3.1.3. Finished rows keep their frames and
 * Alg. 1 starts from them; their mutual links into this run are matched first; their free slots
 * that a core row takes mutually are claimed.
 */
void
alignmentStage(const EstimationParams& p, StageContext& c)
{
  std::vector<FixedLink> fixed;
  std::vector<std::uint8_t> preset_mutual;
  c.preset.clear();
  for (const FinishedFrame& f : c.scope.finished) {
    const auto r = static_cast<std::size_t>(f.row);
    if (!f.valid || !c.frames.valid[r]) {
      c.frames.valid[r] = c.frames.valid[r] && f.valid;
      continue;
    }
    c.frames.alpha1[r] = f.alpha1;
    c.frames.alpha2[r] = f.alpha2;
    c.frames.alpha3[r] = f.alpha3;
    c.frames.oriented[r] = f.oriented;
    c.preset.push_back(f.row);
    preset_mutual.push_back(f.mutual);
    // Its mutual links stay as they were made: into the core, matched first; elsewhere, the
    // slot is taken. A mate here that this run found a stray is no mate.
    for (int sl = 0; sl < 4; ++sl) {
      const index_t g = f.core_link[sl];
      if ((f.mutual >> sl & 1) && (g < 0 || c.frames.valid[static_cast<std::size_t>(g)]))
        fixed.push_back({ f.row, sl, g });
    }
  }
  c.links = alignFramesAndLink(c.rows, c.neighbours, c.frames, p.links, c.threads, c.preset, fixed);
  c.claimed.clear();
  const std::size_t core = c.coreRows();
  const std::vector<index_t>* slot[4] = {
    &c.links.right, &c.links.left, &c.links.up, &c.links.down
  };
  const int opposite[4] = { 1, 0, 3, 2 };
  for (std::size_t i = 0; i < c.preset.size(); ++i) {
    const auto r = static_cast<std::size_t>(c.preset[i]);
    for (int sl = 0; sl < 4; ++sl) {
      const index_t q = (*slot[sl])[r];
      if ((preset_mutual[i] >> sl & 1) || static_cast<std::size_t>(q) >= core ||
          (*slot[opposite[sl]])[static_cast<std::size_t>(q)] != static_cast<index_t>(r))
        continue;
      c.claimed.push_back({ c.preset[i], sl, q });
    }
  }
}

/** Orientation, the last stage: normals turned towards a viewpoint, as pcl::NormalEstimation does.
 */
void
orientationStage(const EstimationParams& p, StageContext& c)
{
  if (p.orientation == Orientation::none)
    return;
  const Eigen::Vector3f viewpoint =
    p.orientation == Orientation::sensor_origin ? c.sensor_origin : p.viewpoint;
  orientTowardsViewpoint(c.rows, viewpoint, c.frames, c.links);
}

} // namespace

const std::vector<NamedStage>&
estimationStages()
{
  static const std::vector<NamedStage> stages = {
    { "spatial order", spatialOrderStage },    { "neighbours", neighboursStage },
    { "depth steps", depthStepsStage },        { "frames", framesStage },
    { "normal signs", normalSignsStage },      { "strays", straysStage },
    { "two layers", twoLayersStage },          { "direction field", fieldStage },
    { "alignment and links", alignmentStage }, { "orientation", orientationStage },
  };
  return stages;
}

void
runEstimationStages(const EstimationParams& params, StageContext& ctx)
{
  ctx.timings = EstimationTimings{};
  for (const NamedStage& stage : estimationStages()) {
    const auto t0 = std::chrono::steady_clock::now();
    stage.run(params, ctx);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ctx.timings.stages.emplace_back(stage.name, s);
  }
  // The four sums of the stages that EstimationTimings has always reported.
  EstimationTimings& t = ctx.timings;
  const auto& s = t.stages;
  t.neighbours = s[0].second + s[1].second;
  t.frames = s[2].second + s[3].second + s[4].second + s[5].second + s[6].second;
  t.field = s[7].second;
  t.alignment = s[8].second + s[9].second;
  t.total = t.neighbours + t.frames + t.field + t.alignment;
}

EstimationReport
reportOf(const EstimationParams& params, const StageContext& ctx)
{
  EstimationReport r;
  r.threads_used = ctx.threads;
  const std::size_t core = ctx.coreRows();
  r.points = core;
  const LocalFrames& f = ctx.frames;
  for (std::size_t i = 0; i < core && i < f.size(); ++i) {
    r.framed += f.valid[i];
    r.linear += f.valid[i] && f.linear[i];
  }
  r.searched = static_cast<std::size_t>(params.searchedNeighbours());
  r.strays = ctx.strays;
  r.two_layer_share = ctx.two_layers.share;
  r.two_layer_separation = ctx.two_layers.separation;
  r.depth_step_share = ctx.depth_steps.share;
  r.depth_step = ctx.depth_steps.step;
  r.depth_step_roughness = ctx.depth_steps.roughness;
  r.depth_steps_mended = ctx.depth_steps.mended;
  if (f.given_pairs > 0)
    r.normals_opposite_share =
      static_cast<double>(f.given_opposite) / static_cast<double>(f.given_pairs);
  r.normal_signs_dropped = f.given_signs_dropped;
  r.timings = ctx.timings;
  return r;
}

} // namespace detail

std::vector<std::string>
estimationCautions(const EstimationReport& r, RemedyStyle style)
{
  const bool tool = style == RemedyStyle::tool;
  std::vector<std::string> out;
  char b[1024];
  if (r.strays > 0) {
    std::snprintf(b,
                  sizeof b,
                  "%zu %s far off the surface their neighbours sample (strays: dust, flying "
                  "pixels): no frame and no links (%s frames them)",
                  r.strays,
                  r.strays == 1 ? "point lies" : "points lie",
                  tool ? "--keep-strays" : "setStrayRejection(false)");
    out.emplace_back(b);
  }
  if (r.two_layer_share >= detail::two_layer_warning_share) {
    std::snprintf(b,
                  sizeof b,
                  "%.1f%% of the neighbourhoods hold two surfaces about %.1f point spacings apart "
                  "(overlapping scans not registered onto each other, or both sides of a sheet "
                  "thinner than the neighbourhood): the ribbons hop between them and come out "
                  "short; register the scans onto each other first (PCL's "
                  "IterativeClosestPoint), or make ribbons of each scan on its own",
                  100.0 * r.two_layer_share,
                  r.two_layer_separation);
    out.emplace_back(b);
  }
  if (r.depth_steps_mended > 0) {
    std::snprintf(b,
                  sizeof b,
                  "the depths come in steps of about %.1f point spacings along the sensor's axis "
                  "(a Kinect or stereo camera at range) at %.0f%% of the neighbourhoods: the "
                  "frames of %zu points were estimated on them moved onto their neighbourhood's "
                  "plane, within their step (%s estimates the steps as they are)",
                  r.depth_step,
                  100.0 * r.depth_step_share,
                  r.depth_steps_mended,
                  tool ? "--keep-depth-steps" : "setDepthStepMending(false)");
    out.emplace_back(b);
  }
  if (r.normal_signs_dropped) {
    std::snprintf(b,
                  sizeof b,
                  "the input's normals face opposite ways between %.1f%% of neighbouring points "
                  "(at random, or turned towards the viewpoint on a surface seen from around, as "
                  "PCL's NormalEstimation does): their directions are used, their signs are not "
                  "(%s estimates normals instead)",
                  100.0 * r.normals_opposite_share,
                  tool ? "--ignore-normals" : "use_input_normals = false");
    out.emplace_back(b);
  }
  // Positions rounded by floats make a lattice whose planes would be taken for scan lines.
  if (r.float_step >= float_step_warning) {
    std::snprintf(b,
                  sizeof b,
                  "the coordinates lie so far from zero that a float's step there is %.2g times "
                  "the points' median spacing: their positions were rounded to it when stored as "
                  "float, and the ribbons follow the rounding. Store them as double (read "
                  "relative to an origin), or shift the cloud near zero, before saving it",
                  r.float_step);
    out.emplace_back(b);
  }
  else if (r.linear > 0 &&
           static_cast<double>(r.linear) > linear_warning_share * static_cast<double>(r.framed)) {
    const std::string reach = r.searched > 0
                                ? "the " + std::to_string(r.searched) + " nearest reach"
                                : std::string("the radius reaches");
    std::string remedy;
    if (tool)
      remedy = r.searched > 0 ? "--wide-k " + std::to_string(2 * r.searched) +
                                  " (lines twice as far apart) or --radius"
                              : std::string("a larger --radius");
    else
      remedy = r.searched > 0 ? "a wide_k of " + std::to_string(2 * r.searched) +
                                  " (lines twice as far apart) or a radius search"
                              : std::string("a larger radius");
    std::snprintf(b,
                  sizeof b,
                  "%zu points have a neighbourhood along one line only: their normals are the "
                  "noise's. The scan lines are farther apart than %s; try %s",
                  r.linear,
                  reach.c_str(),
                  remedy.c_str());
    out.emplace_back(b);
  }
  return out;
}

} // namespace pcl_ribbons
