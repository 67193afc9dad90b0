// The tools own their input: every header is checked completely before PCL's readers see the
// file, and no size is believed that the file's length cannot back (docs/design.md, "Input").
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace ribbons_app {

/** What a checked header promises. */
struct HeaderFacts
{
  std::uint64_t points = 0;      ///< points (PCD: WIDTH x HEIGHT; PLY: vertices)
  std::uint64_t point_bytes = 0; ///< bytes a point takes once loaded (PCL's point_step)
  bool double_xyz = false;       ///< x, y, z stored as double (converted to float on load)
  bool has_normals = false;      ///< normal_x (PLY: nx too) among the point's fields
};

/**
 * Checks a PCD header: `head` is the start of the file (at least the header and, for
 * binary_compressed, the two size words after it, where the file has them), `file_size` its
 * length. Throws Failure(unreadable_input) with one sentence naming the field.
 */
HeaderFacts checkPCDHeader(std::string_view head, std::uint64_t file_size);

/** The same for a PLY header. */
HeaderFacts checkPLYHeader(std::string_view head, std::uint64_t file_size);

/** Reads the start of `path` and checks it by its extension (.pcd or .ply). Throws Failure. */
HeaderFacts checkCloudFile(const std::string& path, const std::string& extension);

} // namespace ribbons_app
