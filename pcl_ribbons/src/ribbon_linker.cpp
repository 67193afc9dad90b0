#include <pcl_ribbons/ribbon_linker.h>

#include <algorithm>
#include <optional>
#include <stdexcept>
#include <string>

#include <pcl_ribbons/estimation_stages.h>

namespace pcl_ribbons {

void
RibbonSet::reset(RibbonDirection dir, std::size_t cloud_size)
{
  direction = dir;
  points.clear();
  offsets.assign(1, 0);
  ribbon_of.assign(cloud_size, -1);
  position_of.assign(cloud_size, -1);
}

void
RibbonSet::append(const index_t* first, std::size_t length)
{
  const auto id = static_cast<index_t>(size());
  for (std::size_t i = 0; i < length; ++i) {
    ribbon_of[first[i]] = id;
    position_of[first[i]] = static_cast<index_t>(i);
  }
  points.insert(points.end(), first, first + length);
  offsets.push_back(points.size());
}

void
RibbonSet::indexPoints(std::size_t cloud_size)
{
  ribbon_of.assign(cloud_size, -1);
  position_of.assign(cloud_size, -1);
  for (std::size_t r = 0; r < size(); ++r)
    for (std::size_t i = offsets[r]; i < offsets[r + 1]; ++i) {
      ribbon_of[points[i]] = static_cast<index_t>(r);
      position_of[points[i]] = static_cast<index_t>(i - offsets[r]);
    }
}

void
RibbonGraph::resize(std::size_t n)
{
  xyz.resize(n);
  left.resize(n);
  right.resize(n);
  up.resize(n);
  down.resize(n);
  scale.resize(n);
  valid.resize(n);
}

index_t
RibbonGraph::next(RibbonDirection d, index_t a, index_t b) const
{
  return nextAlong(first(d), second(d), xyz, a, b);
}

RibbonGraph
makeRibbonGraph(std::vector<Eigen::Vector3f> xyz, const pcl::PointCloud<RibbonFrame>& frames)
{
  if (xyz.size() != frames.size())
    throw std::invalid_argument("the cloud has " + std::to_string(xyz.size()) +
                                " points but the frames have " + std::to_string(frames.size()) +
                                " rows");
  RibbonGraph g;
  const std::size_t n = frames.size();
  g.xyz = std::move(xyz);
  g.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const RibbonFrame& f = frames[i];
    for (const index_t l : { f.left, f.right, f.up, f.down })
      if (l < 0 || static_cast<std::size_t>(l) >= n)
        throw std::invalid_argument("frame row " + std::to_string(i) + " links to point " +
                                    std::to_string(l) + ", outside the cloud of " +
                                    std::to_string(n));
    const bool valid = f.valid && g.xyz[i].allFinite();
    g.valid[i] = valid ? 1 : 0;
    const auto self = static_cast<index_t>(i);
    g.left[i] = valid ? f.left : self;
    g.right[i] = valid ? f.right : self;
    g.up[i] = valid ? f.up : self;
    g.down[i] = valid ? f.down : self;
    g.scale[i] = f.scale;
  }
  return g;
}

namespace {

/**
 * Ribbons while they grow: each is a path in a graph of degree at most 2 (two neighbour slots a
 * point), and each end knows the other end, so joining two ribbons is one new edge and a cycle is
 * caught in O(1).
 */
class PathForest
{
public:
  explicit PathForest(std::size_t n)
    : nbr_(2 * n, -1)
    , other_end_(n, -1)
    , used_(n, 0)
  {
  }

  bool used(index_t p) const { return used_[p] != 0; }
  /** An end of some ribbon (a single point is both ends). */
  bool isEnd(index_t p) const { return used_[p] && nbr_[2 * p + 1] < 0; }
  index_t otherEnd(index_t end) const { return other_end_[end]; }

  void start(index_t p)
  {
    used_[p] = 1;
    other_end_[p] = p;
  }

  /** Adds q (in no ribbon) after the end e; returns q, the new end. */
  index_t extend(index_t e, index_t q)
  {
    const index_t far = other_end_[e];
    connect(e, q);
    used_[q] = 1;
    other_end_[q] = far;
    other_end_[far] = q;
    return q;
  }

  /** Joins the ribbons ending at a and b; refused (false) where they are one ribbon already. */
  bool join(index_t a, index_t b)
  {
    const index_t fa = other_end_[a], fb = other_end_[b];
    if (fa == b || a == b)
      return false;
    connect(a, b);
    other_end_[fa] = fb;
    other_end_[fb] = fa;
    return true;
  }

  index_t neighbour(index_t p, int slot) const { return nbr_[2 * p + slot]; }

private:
  void connect(index_t a, index_t b)
  {
    nbr_[2 * a + (nbr_[2 * a] < 0 ? 0 : 1)] = b;
    nbr_[2 * b + (nbr_[2 * b] < 0 ? 0 : 1)] = a;
  }

  std::vector<index_t> nbr_;
  std::vector<index_t> other_end_;
  std::vector<std::uint8_t> used_;
};

/** Where one growth of Alg. 2 ended: its end point, and the used point it ran into (or -1). */
struct GrowthEnd
{
  index_t end;
  index_t blocked_by;
};

/** For each point, the points that name it as a link along the direction (reverse links). */
struct ReverseLinks
{
  std::vector<std::size_t> offsets;
  std::vector<index_t> from;

  ReverseLinks(const RibbonGraph& g, RibbonDirection dir)
    : offsets(g.size() + 1, 0)
  {
    const auto& a = g.first(dir);
    const auto& b = g.second(dir);
    for (std::size_t x = 0; x < g.size(); ++x)
      for (const index_t t : { a[x], b[x] })
        if (t != static_cast<index_t>(x))
          ++offsets[t + 1];
    for (std::size_t i = 1; i < offsets.size(); ++i)
      offsets[i] += offsets[i - 1];
    from.resize(offsets.back());
    std::vector<std::size_t> fill(offsets.begin(), offsets.end() - 1);
    for (std::size_t x = 0; x < g.size(); ++x)
      for (const index_t t : { a[x], b[x] })
        if (t != static_cast<index_t>(x))
          from[fill[t]++] = static_cast<index_t>(x);
  }
};

/**
 * Where next_LR is blocked by a used point, a point that names cur as its Left or Right (so the
 * step is still a link), lies ahead (beyond cur, seen from prev) and is in no ribbon; -1 if none.
 */
index_t
aheadByReverseLink(const RibbonGraph& g,
                   const ReverseLinks& rev,
                   index_t prev,
                   index_t cur,
                   const PathForest& forest)
{
  const Eigen::Vector3f step = g.xyz[cur] - g.xyz[prev];
  index_t best = -1;
  float best_cos = 0.5f; // within 60 degrees of straight on
  for (std::size_t j = rev.offsets[cur]; j < rev.offsets[cur + 1]; ++j) {
    const index_t x = rev.from[j];
    if (forest.used(x) || !g.valid[x])
      continue;
    const Eigen::Vector3f d = g.xyz[x] - g.xyz[cur];
    const float c = d.dot(step) / (d.norm() * step.norm());
    if (c > best_cos || (c == best_cos && best >= 0 && x < best)) {
      best = x;
      best_cos = c;
    }
  }
  return best;
}

/** Alg. 2 lines 2-6 (or 7-11): grow from p through `towards` and then next_LR until blocked. */
GrowthEnd
grow(const RibbonGraph& g,
     RibbonDirection dir,
     const ReverseLinks* rev,
     index_t p,
     index_t towards,
     PathForest& forest)
{
  index_t prev = p, cur = p, q = towards;
  while (q != cur) {
    if (forest.used(q) || !g.valid[q]) {
      const bool joinable = forest.used(q) && forest.isEnd(q);
      const index_t around =
        rev && cur != prev && !joinable ? aheadByReverseLink(g, *rev, prev, cur, forest) : -1;
      if (around < 0)
        return { cur, g.valid[q] ? q : -1 };
      q = around;
    }
    forest.extend(cur, q);
    prev = cur;
    cur = q;
    q = g.next(dir, prev, cur);
  }
  return { cur, -1 };
}

/** §3.2.2: joins the ribbon end e to the ribbon it ran into, where that point is an end. */
void
linkAt(const GrowthEnd& g, PathForest& forest)
{
  if (g.blocked_by >= 0 && forest.isEnd(g.blocked_by) && forest.isEnd(g.end))
    forest.join(g.end, g.blocked_by);
}

/** Writes the finished paths as ribbons, each ordered from its Left (Up) end to its Right (Down).
 */
RibbonSet
flatten(const RibbonGraph& g, RibbonDirection dir, const PathForest& forest)
{
  const std::size_t n = g.size();
  RibbonSet set;
  set.reset(dir, n);
  std::vector<std::uint8_t> done(n, 0);
  std::vector<index_t> ribbon;
  const auto& second = g.second(dir);
  for (std::size_t s = 0; s < n; ++s) {
    const auto start = static_cast<index_t>(s);
    if (done[s] || !forest.used(start) || !forest.isEnd(start))
      continue;
    ribbon.clear();
    index_t prev = -1, cur = start;
    while (cur >= 0) {
      ribbon.push_back(cur);
      done[cur] = 1;
      const index_t a = forest.neighbour(cur, 0), b = forest.neighbour(cur, 1);
      const index_t nxt = a != prev ? a : b;
      prev = cur;
      cur = nxt == prev ? -1 : nxt;
      if (cur >= 0 && done[cur])
        break;
    }
    int forward = 0;
    for (std::size_t i = 0; i + 1 < ribbon.size(); ++i)
      forward +=
        second[ribbon[i]] == ribbon[i + 1] ? 1 : (second[ribbon[i + 1]] == ribbon[i] ? -1 : 0);
    if (forward < 0)
      std::reverse(ribbon.begin(), ribbon.end());
    set.append(ribbon.data(), ribbon.size());
  }
  return set;
}

} // namespace

namespace {

/** Alg. 2 and §3.2.2 on a graph whose points are all valid and in spatial order. */
RibbonSet
linkOrdered(const RibbonGraph& g, RibbonDirection dir, const LinkerParams& params)
{
  const std::size_t n = g.size();
  PathForest forest(n);
  const auto& first = g.first(dir);
  const auto& second = g.second(dir);

  const std::optional<ReverseLinks> reverse =
    params.reverse_link_detours ? std::optional<ReverseLinks>(std::in_place, g, dir) : std::nullopt;
  const ReverseLinks* rev = reverse ? &*reverse : nullptr;
  for (const index_t p : seededPermutation(n, params.seed)) {
    if (!g.valid[p] || forest.used(p))
      continue;
    forest.start(p);
    const GrowthEnd front = grow(g, dir, rev, p, first[p], forest);
    const GrowthEnd back = grow(g, dir, rev, p, second[p], forest);
    linkAt(front, forest);
    linkAt(back, forest);
  }
  return flatten(g, dir, forest);
}

} // namespace

OrderedGraph
orderSpatially(const RibbonGraph& g, int threads)
{
  threads = resolveThreadCount(threads);
  // The finite points, as RibbonEstimation orders them: its kept graph and this one are the same.
  PointRows rows;
  rows.xyz = g.xyz;
  rows.finite.resize(g.size());
  for (std::size_t i = 0; i < g.size(); ++i)
    rows.finite[i] = g.xyz[i].allFinite() ? 1 : 0;
  OrderedGraph o;
  o.cloud_size = g.size();
  o.order = spatialOrder(rows);
  const std::size_t m = o.order.size();
  std::vector<index_t> local(g.size(), -1);
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(m); ++i)
    local[o.order[i]] = static_cast<index_t>(i);
  RibbonGraph& l = o.graph;
  l.resize(m);
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(m); ++i) {
    const index_t p = o.order[i];
    const auto self = static_cast<index_t>(i);
    auto map = [&](index_t q) { return local[q] >= 0 ? local[q] : self; };
    l.xyz[i] = g.xyz[p];
    l.left[i] = map(g.left[p]);
    l.right[i] = map(g.right[p]);
    l.up[i] = map(g.up[p]);
    l.down[i] = map(g.down[p]);
    l.scale[i] = g.scale[p];
    l.valid[i] = g.valid[p];
  }
  return o;
}

RibbonSet
linkRibbons(const OrderedGraph& o, RibbonDirection direction, const LinkerParams& params)
{
  RibbonSet set = linkOrdered(o.graph, direction, params);
  for (auto& p : set.points)
    p = o.order[p];
  set.indexPoints(o.cloud_size);
  return set;
}

RibbonSet
linkRibbons(const RibbonGraph& graph, RibbonDirection direction, const LinkerParams& params)
{
  return linkRibbons(orderSpatially(graph), direction, params);
}

void
RibbonLinker::compute(RibbonSet& u, RibbonSet& v) const
{
  const int threads = resolveThreadCount(static_cast<int>(threads_));
  OrderedGraph made;
  if (ordered_.order.empty())
    made = orderSpatially(graph_, threads);
  const OrderedGraph& ordered = ordered_.order.empty() ? made : ordered_;
#pragma omp parallel sections num_threads(std::min(threads, 2))
  {
#pragma omp section
    u = linkRibbons(ordered, RibbonDirection::u, params_);
#pragma omp section
    v = linkRibbons(ordered, RibbonDirection::v, params_);
  }
}

} // namespace pcl_ribbons
