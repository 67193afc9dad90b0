// The tiles round after round (docs/design.md, "Tiles"): each tile runs the estimation's stage
// list over its core and halo, sends its records, and a round's records are applied in tile order.
#include "tiled_run.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <numeric>
#include <stdexcept>

#include <pcl_ribbons/detail/large_buffers.h>

#include "estimation/stages.h"

namespace pcl_ribbons {
namespace tiles {

/**
 * 3. The search's centre (the whole cloud's, as one piece's), each tile's first node and its
 * reach to come: for the rounds and the outlier pass.
 */
void
TiledRun::prepareLookups()
{
  centre_ = 0.5f * (lo_.cast<float>() + hi_.cast<float>());
  firsts_.resize(tiles_.size());
  for (std::size_t t = 0; t < tiles_.size(); ++t)
    firsts_[t] = tiles_[t].first;
  reach_of_.assign(tiles_.size(), -1.0);
}

/** 3. The files, buckets, schedule and per-tile lookups the rounds use. */
void
TiledRun::prepareRounds()
{
  prepareLookups();
  frames_file_ = std::make_unique<ScratchFile>(params_.work_dir);
  out_file_ = std::make_unique<ScratchFile>(params_.work_dir);
  buckets_ = (result_.rows + bucket_rows - 1) / bucket_rows;
  out_ = std::make_unique<Spill<OutRecord>>(
    *out_file_, buckets_, std::clamp<std::size_t>((64u << 20) / buckets_, 8192, 1u << 20));
  schedule_.resize(tiles_.size());
  std::iota(schedule_.begin(), schedule_.end(), 0);
  for (Tile& t : tiles_) {
    const auto c = Grid::coordOf(t.cell);
    t.round = 8 * t.round + static_cast<int>((c[0] & 1) | (c[1] & 1) << 1 | (c[2] & 1) << 2);
  }
  std::stable_sort(schedule_.begin(), schedule_.end(), [&](std::size_t a, std::size_t b) {
    return tiles_[a].round < tiles_[b].round;
  });
  sensor_origin_ = source_.sensorOrigin();
  sensor_axis_ = source_.sensorAxis().normalized();
}

/** One tile's work: its rows' records and its claims on done tiles' slots, as bytes (what a
 * process sends the others under MPI). */
void
TiledRun::computeTile(std::size_t ti, std::vector<char>& bytes)
{
  const Tile& tile = tiles_[ti];
  const std::size_t core = tile.count;
  Halo halo;
  detail::StageContext ctx;
  ctx.ordered = true;
  ctx.threads = threads_;
  ctx.sensor_origin = sensor_origin_;
  ctx.sensor_axis = sensor_axis_;
  ctx.rows.xyz.assign(whole_.xyz.begin() + tile.first, whole_.xyz.begin() + tile.first + core);
  ctx.rows.finite.assign(core, 1);
  if (!one_tile_) {
    ctx.scope.core = core;
    ctx.scope.given_signs_dropped = given_signs_dropped_;
    ctx.scope.cloud_median = cloud_median_;
    ctx.scope.cloud_depth_steps = &depth_steps_;
    ctx.search_centre = &centre_;
    ctx.search = [&](detail::StageContext& c) {
      detail::NeighbourTable table = haloSearch(ti, c, halo);
      if (node_vectors_)
        givenVectors(tile, halo.nodes, c);
      return table;
    };
  }
  else if (node_vectors_)
    givenVectors(tile, {}, ctx);
  detail::runEstimationStages(est_, ctx);
  std::vector<Claim> claims;
  for (const detail::ClaimedSlot& c : ctx.claimed)
    claims.push_back({ halo.nodes[static_cast<std::size_t>(c.row) - core],
                       c.slot,
                       static_cast<index_t>(tile.first + static_cast<std::size_t>(c.by)) });
  ctx.neighbours = detail::NeighbourTable{};
  appendRecords(ti, ctx, halo, claims, bytes);
}

/** A node's given normal (NaN where it has none). */
Eigen::Vector3f
TiledRun::givenNormal(std::size_t node) const
{
  VectorRecord v;
  node_vectors_->readAt(std::uint64_t(node) * sizeof(VectorRecord), &v, sizeof v);
  return Eigen::Vector3f(v.normal[0], v.normal[1], v.normal[2]);
}

/**
 * The given normals and directions of the tile's rows: its core's nodes, then the halo's, as
 * the rows of `ctx` are.
 */
void
TiledRun::givenVectors(const Tile& tile,
                       const std::vector<index_t>& halo,
                       detail::StageContext& ctx) const
{
  const std::size_t core = tile.count;
  std::vector<VectorRecord> v(core + halo.size());
  node_vectors_->readAt(
    std::uint64_t(tile.first) * sizeof(VectorRecord), v.data(), core * sizeof(VectorRecord));
  for (std::size_t h = 0; h < halo.size();) { // a run of consecutive nodes in one read
    std::size_t e = h + 1;
    while (e < halo.size() && halo[e] == halo[e - 1] + 1)
      ++e;
    node_vectors_->readAt(std::uint64_t(halo[h]) * sizeof(VectorRecord),
                          &v[core + h],
                          (e - h) * sizeof(VectorRecord));
    h = e;
  }
  if (v.size() != ctx.rows.size())
    throw std::logic_error("computeTiledRibbons: a tile's rows and its halo's nodes differ.");
  if (take_normals_) {
    ctx.normals.resize(v.size());
    for (std::size_t r = 0; r < v.size(); ++r)
      ctx.normals[r] = Eigen::Vector3f(v[r].normal[0], v[r].normal[1], v[r].normal[2]);
  }
  if (take_directions_) {
    ctx.directions.resize(v.size());
    for (std::size_t r = 0; r < v.size(); ++r)
      ctx.directions[r] =
        Eigen::Vector3f(v[r].direction[0], v[r].direction[1], v[r].direction[2]);
  }
}

/** The tile's header, its core's records, its claims and its two-layer separations. */
void
TiledRun::appendRecords(std::size_t ti,
                        const detail::StageContext& ctx,
                        const Halo& halo,
                        const std::vector<Claim>& claims,
                        std::vector<char>& bytes) const
{
  const Tile& tile = tiles_[ti];
  const std::size_t core = tile.count;
  const detail::LocalFrames& frames = ctx.frames;
  const detail::Links& links = ctx.links;
  const detail::TwoLayers& layers = ctx.two_layers;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  auto nodeOf = [&](index_t r) {
    return static_cast<std::size_t>(r) < core ? static_cast<index_t>(tile.first + r)
                                              : halo.nodes[static_cast<std::size_t>(r) - core];
  };
  TileHeader head;
  head.tile = ti;
  head.records = core;
  head.claims = claims.size();
  head.inexact = halo.inexact;
  head.halo = halo.nodes.size();
  head.widenings = halo.widenings;
  head.linear = 0;
  head.strays = ctx.strays;
  for (std::size_t r = 0; r < core; ++r)
    head.linear += frames.valid[r] && frames.linear[r];
  head.two_sampled = layers.sampled;
  head.two_layers = layers.apart.size();
  head.depth_mended = ctx.depth_steps.mended;
  head.depth_share = ctx.depth_steps.share;
  head.depth_step = ctx.depth_steps.step;
  head.depth_roughness = ctx.depth_steps.roughness;
  const std::size_t at = bytes.size();
  bytes.resize(at + sizeof head + core * sizeof(TileRecord) + claims.size() * sizeof(Claim) +
               layers.apart.size() * sizeof(float));
  std::memcpy(bytes.data() + at, &head, sizeof head);
  auto* rec = reinterpret_cast<TileRecord*>(bytes.data() + at + sizeof head);
  const std::vector<index_t>* slot[4] = { &links.right, &links.left, &links.up, &links.down };
  const int opposite[4] = { 1, 0, 3, 2 };
  for (std::size_t r = 0; r < core; ++r) {
    TileRecord t{};
    FrameRecord& fr = t.frame;
    const bool valid = frames.valid[r] != 0;
    for (int c = 0; c < 3; ++c) {
      fr.a1[c] = valid ? frames.alpha1[r][c] : nan;
      fr.a2[c] = valid ? frames.alpha2[r][c] : nan;
      fr.a3[c] = valid ? frames.alpha3[r][c] : nan;
    }
    t.scale = valid ? frames.scale[r] : nan;
    t.curvature = valid ? frames.curvature[r] : nan;
    fr.valid = valid;
    fr.oriented = valid ? frames.oriented[r] : 0;
    fr.mutual = 0;
    for (int sl = 0; sl < 4; ++sl) {
      const index_t q = (*slot[sl])[r];
      fr.link[sl] = valid ? nodeOf(q) : static_cast<index_t>(tile.first + r);
      if (valid && q != static_cast<index_t>(r) &&
          (*slot[opposite[sl]])[static_cast<std::size_t>(q)] == static_cast<index_t>(r))
        fr.mutual |= static_cast<std::uint8_t>(1 << sl);
    }
    std::memcpy(rec + r, &t, sizeof t);
  }
  detail::copyBytes(bytes.data() + at + sizeof head + core * sizeof(TileRecord),
              claims.data(),
              claims.size() * sizeof(Claim));
  detail::copyBytes(bytes.data() + at + sizeof head + core * sizeof(TileRecord) +
                claims.size() * sizeof(Claim),
              layers.apart.data(),
              layers.apart.size() * sizeof(float));
}

/**
 * The rank that does each tile of the round schedule_[first, last): the fullest first, each to
 * the rank with the fewest points of the round so far (the lowest of equals), so that no rank
 * waits long for another. Every rank finds the same; which rank does a tile never changes its
 * records.
 */
std::vector<int>
TiledRun::roundOwners(std::size_t first, std::size_t last) const
{
  const int ranks = params_.exchange ? params_.exchange->size() : 1;
  std::vector<int> owner(last - first, 0);
  if (ranks == 1)
    return owner;
  std::vector<std::size_t> by_points(last - first);
  std::iota(by_points.begin(), by_points.end(), 0);
  std::stable_sort(by_points.begin(), by_points.end(), [&](std::size_t a, std::size_t b) {
    return tiles_[schedule_[first + a]].count > tiles_[schedule_[first + b]].count;
  });
  std::vector<std::size_t> load(static_cast<std::size_t>(ranks), 0);
  for (const std::size_t j : by_points) {
    const auto least = std::min_element(load.begin(), load.end());
    owner[j] = static_cast<int>(least - load.begin());
    *least += tiles_[schedule_[first + j]].count;
  }
  return owner;
}

/** The tiles round after round; a round's tiles shared over the processes of `exchange`. */
void
TiledRun::estimateTiles()
{
  keeps_output_ = !params_.exchange || params_.exchange->rank() == 0;
  keeps_graph_ = keeps_output_ || (linksVElsewhere() && params_.exchange->rank() == 1);
  if (keeps_graph_) {
    for (std::vector<index_t>* l : { &whole_.left, &whole_.right, &whole_.up, &whole_.down })
      resizeLarge(*l, n_);
    resizeLarge(whole_.valid, n_);
    resizeLarge(whole_.scale, n_);
  }
  for (std::size_t first = 0; first < schedule_.size();) {
    std::size_t last = first;
    while (last < schedule_.size() &&
           tiles_[schedule_[last]].round == tiles_[schedule_[first]].round)
      ++last;
    std::vector<char> mine;
    const int rank = params_.exchange ? params_.exchange->rank() : 0;
    const std::vector<int> owner = roundOwners(first, last);
    for (std::size_t j = first; j < last; ++j)
      if (owner[j - first] == rank)
        computeTile(schedule_[j], mine);
    applyRound(params_.exchange ? params_.exchange->allGather(mine) : mine);
    first = last;
  }
  out_->flushAll();
  // The done tiles' frames and the given vectors are read by later tiles only.
  frames_file_.reset();
  node_vectors_.reset();
  const detail::TwoLayers layers =
    detail::twoLayersOf(std::move(two_apart_), static_cast<std::size_t>(two_sampled_));
  result_.estimation.two_layer_share = layers.share;
  result_.estimation.two_layer_separation = layers.separation;
}

/**
 * The records of a round's tiles, all of them, in tile order: the frames file, the whole cloud's
 * arrays and the output's buckets; then the claims, in tile order (the first claim of a slot
 * wins). The same whether the tiles were done here or spread over processes.
 */
void
TiledRun::applyRound(const std::vector<char>& bytes)
{
  std::vector<std::pair<std::size_t, std::size_t>> parts; // tile, offset of its header
  for (std::size_t at = 0; at < bytes.size();) {
    TileHeader head;
    std::memcpy(&head, bytes.data() + at, sizeof head);
    parts.emplace_back(head.tile, at);
    at += sizeof head + head.records * sizeof(TileRecord) + head.claims * sizeof(Claim) +
          head.two_layers * sizeof(float);
  }
  std::sort(parts.begin(), parts.end());
  for (const auto& [ti, at] : parts) {
    TileHeader head;
    std::memcpy(&head, bytes.data() + at, sizeof head);
    applyRecords(ti, head, bytes.data() + at);
  }
  for (const auto& [ti, at] : parts) {
    TileHeader head;
    std::memcpy(&head, bytes.data() + at, sizeof head);
    applyClaims(head, bytes.data() + at);
  }
}

/** One tile's records (`at`: its header) into the frames file, the whole cloud and the buckets. */
void
TiledRun::applyRecords(std::size_t ti, const TileHeader& head, const char* at)
{
  std::vector<TileRecord> recs;
  std::vector<FrameRecord> frec;
  const Tile& tile = tiles_[ti];
  result_.inexact_points += head.inexact;
  result_.halo_points += head.halo;
  result_.halo_widenings += head.widenings;
  result_.estimation.linear += head.linear;
  result_.estimation.strays += head.strays;
  result_.estimation.depth_steps_mended += head.depth_mended;
  result_.estimation.depth_step_share = head.depth_share;
  result_.estimation.depth_step = head.depth_step;
  result_.estimation.depth_step_roughness = head.depth_roughness;
  two_sampled_ += head.two_sampled;
  const std::size_t apart_at =
    sizeof head + head.records * sizeof(TileRecord) + head.claims * sizeof(Claim);
  const std::size_t before = two_apart_.size();
  two_apart_.resize(before + head.two_layers);
  detail::copyBytes(two_apart_.data() + before, at + (apart_at), head.two_layers * sizeof(float));
  recs.resize(head.records);
  detail::copyBytes(recs.data(), at + sizeof head, head.records * sizeof(TileRecord));
  frec.resize(head.records);
  for (std::size_t r = 0; r < head.records; ++r) {
    const TileRecord& t = recs[r];
    const FrameRecord& fr = t.frame;
    frec[r] = fr;
    const std::size_t node = tile.first + r;
    // The node's copies_: rows that repeat its point.
    const auto copy_begin = std::lower_bound(
      copies_.begin(), copies_.end(), std::make_pair(static_cast<std::uint32_t>(node), 0u));
    auto copy_end = copy_begin;
    while (copy_end != copies_.end() && copy_end->first == node)
      ++copy_end;
    result_.valid += fr.valid * (1 + static_cast<std::uint64_t>(copy_end - copy_begin));
    result_.estimation.framed += fr.valid;
    if (!keeps_graph_)
      continue;
    whole_.right[node] = fr.link[0];
    whole_.left[node] = fr.link[1];
    whole_.up[node] = fr.link[2];
    whole_.down[node] = fr.link[3];
    whole_.valid[node] = fr.valid;
    whole_.scale[node] = t.scale;
    if (!keeps_output_)
      continue;
    OutRecord o{};
    o.row = static_cast<std::uint32_t>(row_of_[node]);
    o.node = static_cast<std::uint32_t>(node);
    for (int c = 0; c < 3; ++c) {
      o.normal[c] = fr.a3[c];
      o.u[c] = fr.a1[c];
      o.v[c] = fr.a2[c];
    }
    o.scale = t.scale;
    o.curvature = t.curvature;
    o.valid = fr.valid;
    o.oriented = fr.oriented;
    out_->add(o.row / bucket_rows, o);
    for (auto c = copy_begin; c != copy_end; ++c) {
      OutRecord copy = o;
      copy.row = c->second;
      out_->add(copy.row / bucket_rows, copy);
    }
  }
  frames_file_->writeAt(std::uint64_t(tile.first) * sizeof(FrameRecord),
                        frec.data(),
                        frec.size() * sizeof(FrameRecord));
  report_("estimating tiles", double(++tiles_done_) / double(tiles_.size()));
}

/** One tile's claims (`at`: its header): a done point's free slot that the tile's point took. */
void
TiledRun::applyClaims(const TileHeader& head, const char* at)
{
  std::vector<index_t>* whole_slot[4] = { &whole_.right, &whole_.left, &whole_.up, &whole_.down };
  std::vector<Claim> claims(head.claims);
  detail::copyBytes(claims.data(),
              at + sizeof head + head.records * sizeof(TileRecord),
              head.claims * sizeof(Claim));
  for (const Claim& c : claims) {
    const std::uint64_t pos = std::uint64_t(c.p) * sizeof(FrameRecord);
    FrameRecord f;
    frames_file_->readAt(pos, &f, sizeof f);
    if (f.mutual >> c.slot & 1)
      continue; // claimed in this round by a tile before
    f.link[c.slot] = c.q;
    f.mutual |= static_cast<std::uint8_t>(1 << c.slot);
    frames_file_->writeAt(pos, &f, sizeof f);
    if (keeps_graph_)
      (*whole_slot[c.slot])[static_cast<std::size_t>(c.p)] = c.q;
    ++result_.claimed_links;
  }
}

} // namespace tiles
} // namespace pcl_ribbons
