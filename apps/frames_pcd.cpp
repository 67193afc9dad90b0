// pcd_to_ribbons --frames: the input cloud with the frame fields added, written as a binary PCD.
#include "pcd_to_ribbons.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <sstream>

#include <pcl/common/io.h>
#include <pcl/conversions.h>

#include <pcl_ribbons/files.h>

namespace ribbons_app::pcd_to_ribbons {

namespace {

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

} // namespace

/**
 * The input with the frames, VIEWPOINT kept, as a binary PCD: the cloud's fields packed point by
 * point without the padding between them, written in blocks of about 8 MB as they are packed,
 * whole or not at all (PCL's file writer maps the file and dies by SIGBUS on a full disk). Not
 * compressed: chosen as measured: docs/tuning.md.
 */
void
writeFrames(const std::string& path, const LoadedCloud& cloud, const PipelineResult& r)
{
  const pcl::PCLPointCloud2 merged = inputWithFrames(cloud.fields, r.frames);
  std::vector<pcl::PCLPointField> fields = merged.fields;
  std::sort(
    fields.begin(), fields.end(), [](const auto& a, const auto& b) { return a.offset < b.offset; });
  std::ostringstream h;
  h << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS";
  for (const auto& f : fields)
    h << " " << f.name;
  h << "\nSIZE";
  for (const auto& f : fields)
    h << " " << pcl::getFieldSize(f.datatype);
  h << "\nTYPE";
  for (const auto& f : fields)
    h << " " << pcl::getFieldType(f.datatype);
  h << "\nCOUNT";
  for (const auto& f : fields)
    h << " " << std::max<std::uint32_t>(1, f.count);
  const Eigen::Quaternionf& q = cloud.sensor_orientation;
  // The input's x, y, z are kept as they are (not less the origin), and so is its viewpoint.
  const Eigen::Vector3f sensor = (cloud.sensor_origin.cast<double>() + cloud.origin).cast<float>();
  h.precision(std::numeric_limits<float>::max_digits10); // the viewpoint to the bit
  h << "\nWIDTH " << merged.width << "\nHEIGHT " << merged.height << "\nVIEWPOINT " << sensor.x()
    << " " << sensor.y() << " " << sensor.z() << " " << q.w() << " " << q.x() << " " << q.y() << " "
    << q.z() << "\nPOINTS " << static_cast<std::size_t>(merged.width) * merged.height
    << "\nDATA binary\n";
  pcl_ribbons::AtomicFile file(path);
  file.write(h.str());
  std::vector<std::pair<std::size_t, std::size_t>> copies; // offset, bytes
  std::size_t packed = 0;
  for (const auto& f : fields) {
    const std::size_t bytes = pcl::getFieldSize(f.datatype) * std::max<std::uint32_t>(1, f.count);
    copies.emplace_back(f.offset, bytes);
    packed += bytes;
  }
  const std::size_t points = static_cast<std::size_t>(merged.width) * merged.height;
  const std::size_t per_block = std::max<std::size_t>(1, (std::size_t{ 8 } << 20) / packed);
  std::vector<std::uint8_t> block(per_block * packed);
  for (std::size_t first = 0; first < points; first += per_block) {
    const std::size_t last = std::min(points, first + per_block);
    std::uint8_t* out = block.data();
    for (std::size_t i = first; i < last; ++i) {
      const std::uint8_t* row = merged.data.data() + i * merged.point_step;
      for (const auto& [offset, bytes] : copies) {
        std::memcpy(out, row + offset, bytes);
        out += bytes;
      }
    }
    file.write(block.data(), static_cast<std::size_t>(out - block.data()));
  }
  file.commit();
}

} // namespace ribbons_app::pcd_to_ribbons
