#include <pcl_ribbons/ribbon_decimator.h>

#include <cmath>
#include <stdexcept>

#include <pcl_ribbons/estimation_stages.h>
#include <pcl_ribbons/large_buffers.h>

namespace pcl_ribbons {

DecimationRule
decimationRule(std::size_t length, std::size_t* coarse_length)
{
  DecimationRule rule = DecimationRule::unchanged;
  std::size_t kept = length;
  if (length % 2 == 0 && length >= min_reversible_length) {
    rule = DecimationRule::even;
    kept = length / 2 + 1;
  }
  else if (length % 2 == 1 && length >= min_reversible_length + 1) {
    rule = DecimationRule::odd_last_kept;
    kept = (length - 1) / 2 + 1 + 1;
  }
  if (coarse_length)
    *coarse_length = kept;
  return rule;
}

void
RibbonDecimator::setInput(std::vector<Eigen::Vector3f> xyz,
                          pcl::PointCloud<RibbonFrame> frames,
                          RibbonSet ribbons)
{
  if (xyz.size() != frames.size())
    throw std::invalid_argument("RibbonDecimator: positions and frames differ in size");
  input_ = DecimationLevel{};
  input_.xyz = std::move(xyz);
  input_.frames = std::move(frames);
  input_.ribbons = std::move(ribbons);
}

std::vector<DecimationLevel>
RibbonDecimator::compute() const
{
  std::vector<DecimationLevel> out;
  const DecimationLevel* finer = &input_;
  for (int l = 0; l < levels_; ++l) {
    out.push_back(decimateOnce(*finer, static_cast<int>(threads_)));
    finer = &out.back();
  }
  return out;
}

namespace {

/** Attributes of one ribbon, signs made consistent point to point along it. */
struct RibbonAttributes
{
  std::vector<Eigen::Vector3f> xyz, normal, u, v;
  std::vector<float> scale;
};

void
gather(const DecimationLevel& level, const index_t* pts, std::size_t len, RibbonAttributes& a)
{
  a.xyz.resize(len);
  a.normal.resize(len);
  a.u.resize(len);
  a.v.resize(len);
  a.scale.resize(len);
  for (std::size_t i = 0; i < len; ++i) {
    const RibbonFrame& f = level.frames[pts[i]];
    a.xyz[i] = level.xyz[pts[i]];
    a.normal[i] = f.getNormalVector3fMap();
    a.u[i] = f.getUVector3fMap();
    a.v[i] = f.getVVector3fMap();
    a.scale[i] = f.scale;
    if (i > 0) {
      if (a.normal[i].dot(a.normal[i - 1]) < 0.f)
        a.normal[i] = -a.normal[i];
      if (a.u[i].dot(a.u[i - 1]) < 0.f)
        a.u[i] = -a.u[i];
      if (a.v[i].dot(a.v[i - 1]) < 0.f)
        a.v[i] = -a.v[i];
    }
  }
}

/** The coarse version of one attribute into c (details into d): reversed or copied by the rule. */
template<typename T>
void
coarse(const std::vector<T>& f, DecimationRule rule, std::vector<T>& c, std::vector<T>& d)
{
  d.clear();
  if (rule == DecimationRule::unchanged) {
    c = f;
    return;
  }
  const std::size_t n = rule == DecimationRule::even ? f.size() : f.size() - 1;
  chaikinReverse(f.data(), n, c, d);
  if (rule == DecimationRule::odd_last_kept)
    c.push_back(f.back());
}

/** What one thread reuses from ribbon to ribbon. */
struct Scratch
{
  RibbonAttributes fine, coarse;
  std::vector<Eigen::Vector3f> details, unused3;
  std::vector<float> unused1;
};

/** A frame from interpolated vectors: unit normal, u made tangent, v = n x u sign-matched. */
RibbonFrame
orthonormalFrame(const Eigen::Vector3f& n_in,
                 const Eigen::Vector3f& u_in,
                 const Eigen::Vector3f& v_in,
                 float scale,
                 std::uint8_t oriented)
{
  RibbonFrame f;
  Eigen::Vector3f n = n_in.normalized();
  Eigen::Vector3f u = u_in - u_in.dot(n) * n;
  if (u.norm() < 1e-6f)
    u = n.unitOrthogonal();
  u.normalize();
  Eigen::Vector3f v = n.cross(u);
  if (v.dot(v_in) < 0.f)
    v = -v;
  f.getNormalVector3fMap() = n;
  f.getUVector3fMap() = u;
  f.getVVector3fMap() = v;
  f.scale = std::abs(scale);
  f.curvature = 0.f;
  f.valid = 1;
  f.oriented = oriented;
  return f;
}

} // namespace

DecimationLevel
decimateOnce(const DecimationLevel& finer, int threads)
{
  threads = resolveThreadCount(threads);
  const RibbonSet& set = finer.ribbons;
  const std::size_t count = set.size();
  DecimationLevel out;
  out.rules.resize(count);
  std::vector<std::size_t> point_at(count + 1, 0);
  out.detail_offsets.assign(count + 1, 0);
  for (std::size_t r = 0; r < count; ++r) {
    std::size_t kept = 0;
    out.rules[r] = decimationRule(set[r].size(), &kept);
    point_at[r + 1] = point_at[r] + kept;
    out.detail_offsets[r + 1] =
      out.detail_offsets[r] +
      (out.rules[r] == DecimationRule::unchanged
         ? 0
         : kept - 2 - (out.rules[r] == DecimationRule::odd_last_kept ? 1 : 0));
  }
  const std::size_t m = point_at[count];
  resizeLarge(out.xyz, m);
  reserveLarge(out.frames.points, m);
  out.frames.resize(m);
  out.frames.width = static_cast<std::uint32_t>(m);
  out.frames.height = 1;
  out.frames.is_dense = true;
  resizeLarge(out.details, out.detail_offsets[count]);
  std::vector<index_t> points;
  resizeLarge(points, m);

  Scratch scratch;
#pragma omp parallel for num_threads(threads) schedule(dynamic, 64) firstprivate(scratch)
  for (std::ptrdiff_t rs = 0; rs < static_cast<std::ptrdiff_t>(count); ++rs) {
    const auto r = static_cast<std::size_t>(rs);
    const RibbonView rib = set[r];
    const DecimationRule rule = out.rules[r];
    RibbonAttributes& a = scratch.fine;
    RibbonAttributes& k = scratch.coarse;
    gather(finer, rib.begin(), rib.size(), a);
    coarse(a.xyz, rule, k.xyz, scratch.details);
    coarse(a.normal, rule, k.normal, scratch.unused3);
    coarse(a.u, rule, k.u, scratch.unused3);
    coarse(a.v, rule, k.v, scratch.unused3);
    coarse(a.scale, rule, k.scale, scratch.unused1);
    const auto& xyz = k.xyz;
    const auto& n = k.normal;
    const auto& u = k.u;
    const auto& v = k.v;
    const auto& h = k.scale;
    const auto& details = scratch.details;
    const std::uint8_t oriented = finer.frames[rib[0]].oriented;
    const std::size_t base = point_at[r];
    for (std::size_t i = 0; i < xyz.size(); ++i) {
      out.xyz[base + i] = xyz[i];
      RibbonFrame f = orthonormalFrame(n[i], u[i], v[i], h[i], oriented);
      const auto self = static_cast<index_t>(base + i);
      const index_t prev = i > 0 ? self - 1 : self;
      const index_t next = i + 1 < xyz.size() ? self + 1 : self;
      const bool along_u = set.direction == RibbonDirection::u;
      f.left = along_u ? prev : self;
      f.right = along_u ? next : self;
      f.up = along_u ? self : prev;
      f.down = along_u ? self : next;
      out.frames[base + i] = f;
      points[base + i] = self;
    }
    std::copy(details.begin(), details.end(), out.details.begin() + out.detail_offsets[r]);
  }
  out.ribbons.reset(set.direction, m);
  for (std::size_t r = 0; r < count; ++r)
    out.ribbons.append(points.data() + point_at[r], point_at[r + 1] - point_at[r]);
  return out;
}

std::vector<std::vector<Eigen::Vector3f>>
DecimationLevel::reconstructRibbons() const
{
  std::vector<std::vector<Eigen::Vector3f>> fine(ribbons.size());
  for (std::size_t r = 0; r < ribbons.size(); ++r) {
    const RibbonView rib = ribbons[r];
    std::vector<Eigen::Vector3f> c(rib.size());
    for (std::size_t i = 0; i < rib.size(); ++i)
      c[i] = xyz[rib[i]];
    const std::vector<Eigen::Vector3f> d(details.begin() + detail_offsets[r],
                                         details.begin() + detail_offsets[r + 1]);
    switch (rules[r]) {
      case DecimationRule::unchanged:
        fine[r] = c;
        break;
      case DecimationRule::even:
        fine[r] = chaikinReconstruct(c, d);
        break;
      case DecimationRule::odd_last_kept: {
        const Eigen::Vector3f last = c.back();
        c.pop_back();
        fine[r] = chaikinReconstruct(c, d);
        fine[r].push_back(last);
        break;
      }
    }
  }
  return fine;
}

RibbonGraph
levelGraph(const DecimationLevel& level)
{
  return makeRibbonGraph(level.xyz, level.frames);
}

} // namespace pcl_ribbons
