#include "tiled_picture.h"
#include "scratch.h"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/files.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/svg_export.h>

namespace ribbons_app {

namespace {

/** Positions kept for the camera's fit: every row up to this many, else an even sample. */
constexpr std::uint64_t camera_sample = 4u << 20;

} // namespace

struct TiledPicture::Impl
{
  TiledPictureOptions o;
  std::vector<pcl_ribbons::RibbonDirection> drawn; ///< the sets drawn, u before v

  int fd = -1; ///< the rows' frames, in row order (unlinked: it goes with the process)
  std::uint64_t rows = 0, rows_in = 0;
  const pcl_ribbons::FrameRow* map = nullptr;
  std::size_t map_bytes = 0;

  std::uint64_t stride = 1;        ///< every stride-th row is in `sample`
  pcl_ribbons::RibbonGraph sample; ///< valid rows' positions, for fittedCamera
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  float max_scale = 0.f;

  bool ready = false;
  pcl_ribbons::Camera camera;
  CameraChoice choice;
  std::unique_ptr<pcl_ribbons::PictureInParts> canvas;
  std::unique_ptr<pcl_ribbons::SvgInParts> svg;
  std::unique_ptr<Scratch> svg_strips;    ///< each batch's ink strips: keepStrips' layout
  std::vector<std::uint64_t> svg_batches; ///< where each batch's strips start in it
  pcl_ribbons::StrokeGeometry geometry;   ///< keeps the thinning's claims from batch to batch

  // The batch: its ribbons back to back, with their directions.
  std::vector<pcl_ribbons::index_t> pending;
  std::vector<std::size_t> offsets{ 0 };
  std::vector<pcl_ribbons::RibbonDirection> directions;

  ~Impl()
  {
    if (map)
      ::munmap(const_cast<pcl_ribbons::FrameRow*>(map), map_bytes);
    if (fd >= 0)
      ::close(fd);
  }

  void prepare();
  void drawBatch();
  void keepStrips(const pcl_ribbons::StripMesh& ink);
};

TiledPicture::TiledPicture(const TiledPictureOptions& options)
  : impl_(std::make_unique<Impl>())
{
  Impl& m = *impl_;
  m.o = options;
  using pcl_ribbons::RibbonDirection;
  // As one piece draws (Ribbons::drawn): hatching one set, v where there is one; else every set.
  if (m.o.style.style == pcl_ribbons::StrokeStyle::hatching)
    m.drawn = { m.o.want_v ? RibbonDirection::v : RibbonDirection::u };
  else {
    if (m.o.want_u)
      m.drawn.push_back(RibbonDirection::u);
    if (m.o.want_v)
      m.drawn.push_back(RibbonDirection::v);
  }
}

TiledPicture::~TiledPicture() = default;

void
TiledPicture::begin(std::uint64_t rows)
{
  Impl& m = *impl_;
  m.rows = rows;
  m.stride = std::max<std::uint64_t>(1, (rows + camera_sample - 1) / camera_sample);
  std::string name = m.o.work_dir + "/.pcl_ribbons_frames_XXXXXX";
  m.fd = ::mkstemp(name.data());
  if (m.fd < 0)
    throw pcl_ribbons::RibbonFileError("cannot make a scratch file for the picture in " +
                                       m.o.work_dir + ": " + std::strerror(errno) + ".");
  ::unlink(name.c_str());
}

void
TiledPicture::frames(const pcl_ribbons::FrameRow* f, std::size_t n)
{
  Impl& m = *impl_;
  const char* bytes = reinterpret_cast<const char*>(f);
  std::size_t left = n * sizeof(pcl_ribbons::FrameRow);
  while (left > 0) {
    const ssize_t w = ::write(m.fd, bytes, left);
    if (w < 0 && errno == EINTR)
      continue;
    if (w <= 0)
      throw pcl_ribbons::RibbonFileError("cannot keep the picture's frames in " + m.o.work_dir +
                                         ": " + std::strerror(w < 0 ? errno : ENOSPC) + ".");
    bytes += w;
    left -= static_cast<std::size_t>(w);
  }
  for (std::size_t i = 0; i < n; ++i, ++m.rows_in) {
    if (!f[i].valid)
      continue;
    const Eigen::Vector3f p(f[i].x, f[i].y, f[i].z);
    m.lo = m.lo.cwiseMin(p);
    m.hi = m.hi.cwiseMax(p);
    m.max_scale = std::max(m.max_scale, f[i].scale);
    if (m.rows_in % m.stride == 0) {
      m.sample.xyz.push_back(p);
      m.sample.valid.push_back(1);
    }
  }
}

/** Once every row is in: the scratch file mapped, the camera fitted, the picture begun. */
void
TiledPicture::Impl::prepare()
{
  ready = true;
  map_bytes = static_cast<std::size_t>(rows) * sizeof(pcl_ribbons::FrameRow);
  if (map_bytes > 0) {
    void* p = ::mmap(nullptr, map_bytes, PROT_READ, MAP_SHARED, fd, 0);
    if (p == MAP_FAILED)
      throw pcl_ribbons::RibbonFileError("cannot read back the picture's frames from " +
                                         o.work_dir + ": " + std::strerror(errno) + ".");
    map = static_cast<const pcl_ribbons::FrameRow*>(p);
  }
  camera = fittedCamera(
    sample, o.camera, static_cast<float>(o.width) / static_cast<float>(o.height), &choice);
  camera.width_px = o.width;
  camera.height_px = o.height;
  o.style = drawnStyle(o.style, o.lines, choice);
  sample = pcl_ribbons::RibbonGraph();
  // Every part is drawn within the depth of the cloud's box, grown by what strokes reach beyond
  // their points (a few H_p): the same range for all, so that their depths compare.
  const Eigen::Vector3f grow =
    Eigen::Vector3f::Constant(0.02f * (hi - lo).norm() + 8.f * max_scale + 1e-6f);
  const Eigen::Vector3f a = lo - grow, b = hi + grow;
  const Eigen::Vector3f dir = (camera.focal - camera.eye).normalized();
  float near = std::numeric_limits<float>::max(), far = 0.f;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3f corner(
      (c & 1) ? b.x() : a.x(), (c & 2) ? b.y() : a.y(), (c & 4) ? b.z() : a.z());
    const float depth = (corner - camera.eye).dot(dir);
    near = std::min(near, depth);
    far = std::max(far, depth);
  }
  if (!(far > 0.f))
    far = 1.f;
  pcl_ribbons::RenderOptions ro;
  ro.width = o.width;
  ro.height = o.height;
  ro.lit = o.style.style == pcl_ribbons::StrokeStyle::shaded;
  if (o.png)
    canvas = std::make_unique<pcl_ribbons::PictureInParts>(camera, ro, near, far);
  if (o.svg) {
    pcl_ribbons::SvgOptions so;
    so.width = o.width;
    so.height = o.height;
    svg = std::make_unique<pcl_ribbons::SvgInParts>(camera, o.style, so);
    svg_strips = std::make_unique<Scratch>(o.work_dir, "the SVG's strokes");
  }
}

/** A batch's ink strips at the end of the SVG's scratch file: counts, offsets, positions. */
void
TiledPicture::Impl::keepStrips(const pcl_ribbons::StripMesh& ink)
{
  svg_batches.push_back(svg_strips->size());
  const std::uint64_t counts[2] = { ink.offsets.size(), ink.positions.size() };
  svg_strips->append(counts, sizeof counts);
  svg_strips->append(ink.offsets.data(), ink.offsets.size() * sizeof(std::uint32_t));
  if (!ink.positions.empty())
    svg_strips->append(ink.positions.data(), ink.positions.size() * sizeof(Eigen::Vector3f));
}

/**
 * The batch's ribbons as a graph of their points and, around them, the points they link to (what
 * a stroke's extended ends and widths read), drawn into the picture.
 */
void
TiledPicture::Impl::drawBatch()
{
  if (pending.empty())
    return;
  using pcl_ribbons::index_t;
  // The scratch file is read in row order, and what was read is given back as the reading goes
  // on, so that a batch keeps few of its pages however its rows lie in the file.
  std::vector<index_t> nodes_rows = pending;
  std::sort(nodes_rows.begin(), nodes_rows.end());
  nodes_rows.erase(std::unique(nodes_rows.begin(), nodes_rows.end()), nodes_rows.end());
  const std::size_t ribbon_rows = nodes_rows.size();
  PageRelease release{ map, map_bytes };
  for (std::size_t i = 0; i < ribbon_rows; ++i) {
    const pcl_ribbons::FrameRow& f = map[nodes_rows[i]];
    nodes_rows.insert(nodes_rows.end(), { f.left, f.right, f.up, f.down });
    release.upTo(nodes_rows[i]);
  }
  release.all();
  std::sort(nodes_rows.begin(), nodes_rows.end());
  nodes_rows.erase(std::unique(nodes_rows.begin(), nodes_rows.end()), nodes_rows.end());
  const auto nodeOf = [&](index_t row) -> index_t {
    const auto it = std::lower_bound(nodes_rows.begin(), nodes_rows.end(), row);
    return it != nodes_rows.end() && *it == row ? static_cast<index_t>(it - nodes_rows.begin())
                                                : index_t(-1);
  };
  auto graph = std::make_shared<pcl_ribbons::RibbonGraph>();
  pcl_ribbons::RibbonGraph& g = *graph;
  const std::size_t n = nodes_rows.size();
  g.resizeIdentity(n);
  for (std::size_t i = 0; i < n; ++i) {
    const pcl_ribbons::FrameRow& f = map[nodes_rows[i]];
    nodeFromRow(g, i, f);
    const auto link = [&](index_t row) {
      const index_t k = nodeOf(row);
      return k == index_t(-1) ? static_cast<index_t>(i) : k; // beyond the halo: no link
    };
    g.left[i] = link(f.left);
    g.right[i] = link(f.right);
    g.up[i] = link(f.up);
    g.down[i] = link(f.down);
    release.upTo(nodes_rows[i]);
  }
  release.all();
  std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>> sets;
  std::vector<index_t> ribbon;
  for (const pcl_ribbons::RibbonDirection d : drawn) {
    auto set = std::make_shared<pcl_ribbons::RibbonSet>();
    set->reset(d, n);
    for (std::size_t k = 0; k + 1 < offsets.size(); ++k) {
      if (directions[k] != d)
        continue;
      ribbon.clear();
      for (std::size_t j = offsets[k]; j < offsets[k + 1]; ++j)
        ribbon.push_back(nodeOf(pending[j]));
      set->append(ribbon.data(), ribbon.size());
    }
    sets.push_back(std::move(set));
  }
  const pcl_ribbons::StrokeSource source(graph, sets, o.threads);
  pcl_ribbons::buildMoreStrokes(source, camera, o.style, geometry, o.threads);
  const Eigen::Vector3f ink = o.style.style == pcl_ribbons::StrokeStyle::shaded
                                ? Eigen::Vector3f(0.55f, 0.6f, 0.7f)
                                : Eigen::Vector3f::Zero();
  if (canvas)
    canvas->draw({ { &geometry, ink } });
  if (svg) {
    svg->occlude(geometry.occluders);
    keepStrips(geometry.shaded);
  }
  geometry.shaded.clear();
  geometry.occluders.clear();
  pending.clear();
  offsets.assign(1, 0);
  directions.clear();
}

void
TiledPicture::ribbon(pcl_ribbons::RibbonDirection direction,
                     const pcl_ribbons::index_t* rows,
                     std::size_t count)
{
  Impl& m = *impl_;
  if (!m.ready)
    m.prepare();
  if (std::find(m.drawn.begin(), m.drawn.end(), direction) == m.drawn.end() || count == 0)
    return;
  m.pending.insert(m.pending.end(), rows, rows + count);
  m.offsets.push_back(m.pending.size());
  m.directions.push_back(direction);
  if (m.pending.size() >= m.o.batch_points)
    m.drawBatch();
}

void
TiledPicture::finish()
{
  Impl& m = *impl_;
  if (!m.ready)
    m.prepare();
  m.drawBatch();
}

const pcl_ribbons::Image&
TiledPicture::image() const
{
  return impl_->canvas->image();
}

void
TiledPicture::writeSvg(const std::string& path)
{
  Impl& m = *impl_;
  pcl_ribbons::AtomicFile out(path);
  out.write(m.svg->head());
  pcl_ribbons::StripMesh ink;
  for (const std::uint64_t at : m.svg_batches) {
    std::uint64_t counts[2];
    m.svg_strips->readAt(at, counts, sizeof counts);
    ink.offsets.resize(static_cast<std::size_t>(counts[0]));
    ink.positions.resize(static_cast<std::size_t>(counts[1]));
    const std::uint64_t positions_at = at + sizeof counts + counts[0] * sizeof(std::uint32_t);
    m.svg_strips->readAt(
      at + sizeof counts, ink.offsets.data(), ink.offsets.size() * sizeof(std::uint32_t));
    m.svg_strips->readAt(
      positions_at, ink.positions.data(), ink.positions.size() * sizeof(Eigen::Vector3f));
    out.write(m.svg->paths(ink));
  }
  out.write(pcl_ribbons::SvgInParts::tail());
  out.commit();
}

const pcl_ribbons::Camera&
TiledPicture::camera() const
{
  return impl_->camera;
}

const CameraChoice&
TiledPicture::cameraChoice() const
{
  return impl_->choice;
}

bool
TiledPicture::contours() const
{
  return impl_->o.style.contours;
}

DepthSpan
TiledPicture::depthSpan() const
{
  const Impl& m = *impl_;
  DepthSpan span;
  for (std::uint64_t r = 0; r < m.rows && m.map; ++r) {
    const pcl_ribbons::FrameRow& f = m.map[r];
    if (f.valid)
      span.add(m.camera, Eigen::Vector3f(f.x, f.y, f.z));
  }
  return span;
}

} // namespace ribbons_app
