// The PCD and PLY header checks made before PCL's readers see a file (input_check.h).
#include "input_check.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <vector>

#include "app_common.h"

namespace ribbons_app {

namespace {

[[noreturn]] void
refuse(const std::string& sentence)
{
  throw Failure(unreadable_input, sentence);
}

std::vector<std::string>
words(const std::string& line)
{
  std::istringstream in(line);
  std::vector<std::string> w;
  std::string s;
  while (in >> s)
    w.push_back(s);
  return w;
}

/** A whole unsigned decimal number, or false. */
bool
parseCount(const std::string& s, std::uint64_t& v)
{
  if (s.empty() || s.size() > 19 ||
      !std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); }))
    return false;
  v = std::stoull(s);
  return true;
}

std::string
lower(std::string s)
{
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

/** The next line of `head` from `at` (without its end of line); false at the end of head. */
bool
nextLine(std::string_view head, std::size_t& at, std::string& line)
{
  if (at >= head.size())
    return false;
  const std::size_t end = head.find('\n', at);
  if (end == std::string_view::npos)
    return false; // a header line must end: a file cut inside its header
  line.assign(head.substr(at, end - at));
  if (!line.empty() && line.back() == '\r')
    line.pop_back();
  at = end + 1;
  return true;
}

/** LZF, which binary_compressed PCDs use, expands a block at most about 100 times. */
constexpr std::uint64_t max_lzf_ratio = 128;

/** A PCD header's lines as read, up to DATA. */
struct PcdHeader
{
  std::vector<std::string> fields, sizes, types, counts;
  std::uint64_t width = 0, height = 1, points = 0;
  std::string data;
  std::uint64_t data_at = 0; ///< where the data start: just after the DATA line
};

/**
 * Reads the header's lines up to DATA, each checked on its own, then FIELDS, SIZE, TYPE, COUNT,
 * WIDTH, HEIGHT and POINTS against each other. Throws Failure.
 */
PcdHeader
readPCDHeader(std::string_view head)
{
  PcdHeader h;
  bool have_width = false, have_points = false, have_fields = false, have_size = false,
       have_type = false;
  std::size_t at = 0;
  std::string line;
  while (h.data.empty()) {
    if (!nextLine(head, at, line))
      refuse("the PCD header ends before its DATA line (or the file is not a PCD file)");
    const auto w = words(line);
    if (w.empty() || w[0][0] == '#')
      continue;
    const std::string key = w[0];
    const std::vector<std::string> values(w.begin() + 1, w.end());
    if (key == "VERSION")
      continue;
    if (key == "FIELDS" || key == "COLUMNS") {
      h.fields = values;
      have_fields = true;
    }
    else if (key == "SIZE") {
      h.sizes = values;
      have_size = true;
    }
    else if (key == "TYPE") {
      h.types = values;
      have_type = true;
    }
    else if (key == "COUNT")
      h.counts = values;
    else if (key == "WIDTH") {
      if (values.size() != 1 || !parseCount(values[0], h.width))
        refuse("the PCD header's WIDTH is not a non-negative whole number: \"" + line + "\"");
      have_width = true;
    }
    else if (key == "HEIGHT") {
      if (values.size() != 1 || !parseCount(values[0], h.height))
        refuse("the PCD header's HEIGHT is not a non-negative whole number: \"" + line + "\"");
    }
    else if (key == "POINTS") {
      if (values.size() != 1 || !parseCount(values[0], h.points))
        refuse("the PCD header's POINTS is not a non-negative whole number: \"" + line + "\"");
      have_points = true;
    }
    else if (key == "VIEWPOINT") {
      bool ok = values.size() == 7;
      for (const auto& v : values) {
        char* end = nullptr;
        const double d = std::strtod(v.c_str(), &end);
        ok = ok && end && *end == '\0' && std::isfinite(d);
      }
      if (!ok)
        refuse("the PCD header's VIEWPOINT is not seven finite numbers: \"" + line + "\"");
    }
    else if (key == "DATA") {
      if (values.size() != 1)
        refuse("the PCD header's DATA line is not DATA ascii, binary or binary_compressed");
      h.data = lower(values[0]);
      if (h.data != "ascii" && h.data != "binary" && h.data != "binary_compressed")
        refuse("the PCD header's DATA is \"" + values[0] +
               "\"; it must be ascii, binary or binary_compressed");
    }
    else
      refuse("the PCD header has an unknown line \"" + line.substr(0, 60) + "\"");
  }
  if (!have_fields || h.fields.empty())
    refuse("the PCD header has no FIELDS");
  if (!have_size || h.sizes.size() != h.fields.size())
    refuse("the PCD header's SIZE has " + std::to_string(h.sizes.size()) + " entries for " +
           std::to_string(h.fields.size()) + " FIELDS");
  if (!have_type || h.types.size() != h.fields.size())
    refuse("the PCD header's TYPE has " + std::to_string(h.types.size()) + " entries for " +
           std::to_string(h.fields.size()) + " FIELDS");
  if (!h.counts.empty() && h.counts.size() != h.fields.size())
    refuse("the PCD header's COUNT has " + std::to_string(h.counts.size()) + " entries for " +
           std::to_string(h.fields.size()) + " FIELDS");
  if (!have_width)
    h.width = h.points, h.height = 1;
  if (h.height != 0 && h.width > std::numeric_limits<std::uint64_t>::max() / h.height)
    refuse("the PCD header's WIDTH x HEIGHT overflows");
  if (!have_points)
    refuse("the PCD header has no POINTS line");
  if (h.points != h.width * h.height)
    refuse("the PCD header's POINTS (" + std::to_string(h.points) + ") is not WIDTH x HEIGHT (" +
           std::to_string(h.width) + " x " + std::to_string(h.height) + ")");
  h.data_at = at;
  return h;
}

/**
 * What the fields promise: the bytes a point takes, whether x, y and z are doubles, and in
 * `values_per_point` the values a point holds. Throws Failure on a size, type or count that is
 * none, and unless x, y and z are single floats or doubles.
 */
HeaderFacts
pcdFieldFacts(const PcdHeader& h, std::uint64_t& values_per_point)
{
  const std::vector<std::string>& fields = h.fields;
  const std::vector<std::string>& sizes = h.sizes;
  const std::vector<std::string>& types = h.types;
  const std::vector<std::string>& counts = h.counts;
  HeaderFacts facts;
  facts.points = h.points;
  values_per_point = 0;
  int xyz_seen = 0;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    std::uint64_t size = 0, count = 1;
    if (!parseCount(sizes[i], size) || (size != 1 && size != 2 && size != 4 && size != 8))
      refuse("the PCD header gives field " + fields[i] + " the SIZE \"" + sizes[i] +
             "\"; a size is 1, 2, 4 or 8 bytes");
    const std::string& t = types[i];
    if (t != "F" && t != "I" && t != "U")
      refuse("the PCD header gives field " + fields[i] + " the TYPE \"" + t +
             "\"; a type is F, I or U");
    if (t == "F" && size != 4 && size != 8)
      refuse("the PCD header gives the float field " + fields[i] + " the SIZE " + sizes[i] +
             "; a float is 4 or 8 bytes");
    if (!counts.empty() && (!parseCount(counts[i], count) || count == 0 || count > (1u << 20)))
      refuse("the PCD header gives field " + fields[i] + " the COUNT \"" + counts[i] +
             "\"; a count is a whole number from 1 to 1048576");
    facts.point_bytes += size * count;
    values_per_point += count;
    facts.has_normals = facts.has_normals || fields[i] == "normal_x";
    if (fields[i] == "x" || fields[i] == "y" || fields[i] == "z") {
      if (std::find(fields.begin(), fields.begin() + i, fields[i]) != fields.begin() + i)
        refuse("the PCD header names the field " + fields[i] + " twice");
      ++xyz_seen;
      if (t != "F" || count != 1)
        refuse("field " + fields[i] + " has the unsupported type " + t + sizes[i] +
               (count != 1 ? " x" + counts[i] : std::string()) +
               "; x, y and z must be single floats (F 4) or doubles (F 8)");
      facts.double_xyz = facts.double_xyz || size == 8;
    }
  }
  if (xyz_seen != 3)
    refuse("the PCD has no x, y and z fields: it holds no point positions");
  return facts;
}

/**
 * Refuses `tail` bytes after the data a binary file declares (`data` bytes) where they are more
 * than a page or than the data itself: readers would map or read them for nothing.
 */
void
refuseTail(std::uint64_t tail, std::uint64_t data)
{
  if (tail > 4096 && tail > data)
    refuse("the file holds " + std::to_string(tail) + " bytes after the " + std::to_string(data) +
           " bytes of data its header declares");
}

/**
 * Checks that the file's data after the header can hold what it promises: binary in full,
 * binary_compressed by its two size words, ascii at two characters a value. Throws Failure.
 */
void
checkPCDData(const PcdHeader& h,
             const HeaderFacts& facts,
             std::uint64_t values_per_point,
             std::string_view head,
             std::uint64_t file_size)
{
  const std::uint64_t points = h.points;
  const std::string& data = h.data;
  const std::uint64_t data_at = h.data_at;
  const std::uint64_t body = file_size > data_at ? file_size - data_at : 0;
  if (points > 0 && facts.point_bytes > std::numeric_limits<std::uint64_t>::max() / points)
    refuse("the PCD header's point count times its point size overflows");
  const std::uint64_t needed = points * facts.point_bytes;
  if (data == "binary") {
    if (body < needed)
      refuse("the PCD is truncated: its header promises " + std::to_string(points) + " points of " +
             std::to_string(facts.point_bytes) + " bytes (" + std::to_string(needed) +
             " bytes) but the file holds " + std::to_string(body));
    if (points > 0) // an empty cloud is refused as empty (exit 6), unread
      refuseTail(body - needed, needed);
  }
  else if (data == "binary_compressed") {
    if (points == 0)
      return;
    if (body < 8 || head.size() < data_at + 8)
      refuse("the PCD is truncated: a binary_compressed file needs its two size words");
    std::uint32_t compressed = 0, uncompressed = 0;
    std::memcpy(&compressed, head.data() + data_at, 4);
    std::memcpy(&uncompressed, head.data() + data_at + 4, 4);
    if (compressed == 0 || compressed > body - 8)
      refuse("the PCD's compressed size (" + std::to_string(compressed) +
             " bytes) does not fit the " + std::to_string(body - 8) + " bytes of data in the file");
    // LZF expands nothing by more than a byte in 32 and a little: more is not LZF's output.
    if (compressed > needed + needed / 32 + 16)
      refuse("the PCD's compressed size (" + std::to_string(compressed) + " bytes) is more than " +
             "LZF makes of " + std::to_string(needed) + " bytes");
    refuseTail(body - 8 - compressed, needed);
    if (uncompressed != needed)
      refuse("the PCD's uncompressed size (" + std::to_string(uncompressed) + " bytes) is not " +
             std::to_string(points) + " points of " + std::to_string(facts.point_bytes) + " bytes");
    if (needed > max_lzf_ratio * compressed + 4096)
      refuse("the PCD claims " + std::to_string(needed) + " bytes from " +
             std::to_string(compressed) + " compressed ones, more than LZF can expand");
  }
  else if (static_cast<long double>(points) * static_cast<long double>(values_per_point) >
           static_cast<long double>(body / 2 + 1)) {
    // ascii: each value takes at least one character and one separator.
    refuse("the PCD claims " + std::to_string(points) + " points but its " + std::to_string(body) +
           " bytes of text cannot hold them");
  }
}

} // namespace

HeaderFacts
checkPCDHeader(std::string_view head, std::uint64_t file_size)
{
  const PcdHeader h = readPCDHeader(head);
  std::uint64_t values_per_point = 0;
  const HeaderFacts facts = pcdFieldFacts(h, values_per_point);
  checkPCDData(h, facts, values_per_point, head, file_size);
  return facts;
}

namespace {

/** Bytes of a PLY scalar type, 0 if it is not one. */
std::uint64_t
plySize(const std::string& t)
{
  static const std::pair<const char*, std::uint64_t> table[] = {
    { "char", 1 },  { "uchar", 1 },   { "int8", 1 },   { "uint8", 1 },
    { "short", 2 }, { "ushort", 2 },  { "int16", 2 },  { "uint16", 2 },
    { "int", 4 },   { "uint", 4 },    { "int32", 4 },  { "uint32", 4 },
    { "float", 4 }, { "float32", 4 }, { "double", 8 }, { "float64", 8 }
  };
  for (const auto& [name, bytes] : table)
    if (t == name)
      return bytes;
  return 0;
}

} // namespace

HeaderFacts
checkPLYHeader(std::string_view head, std::uint64_t file_size)
{
  std::size_t at = 0;
  std::string line;
  if (!nextLine(head, at, line) || line != "ply")
    refuse("the file is not a PLY file: it does not start with \"ply\"");
  struct Element
  {
    std::string name;
    std::uint64_t count = 0;
    std::uint64_t min_bytes = 0; ///< the least a binary item can take
    std::uint64_t min_values = 0;
    std::vector<std::string> scalars;
  };
  std::vector<Element> elements;
  std::string format;
  bool ended = false;
  HeaderFacts facts;
  std::uint64_t cols = 0, rows = 0; // obj_info num_cols and num_rows; 0 where not given
  while (!ended) {
    if (!nextLine(head, at, line))
      refuse("the PLY header has no end_header line (or the file is cut inside it)");
    const auto w = words(line);
    if (w.empty())
      continue;
    if (w[0] == "obj_info" && w.size() >= 2 && (w[1] == "num_cols" || w[1] == "num_rows")) {
      // PCL sizes the cloud from these (width x height), so they must be the vertex count's (or
      // the range grid's: a range scan's vertices lie on a grid of that size, some cells empty).
      std::uint64_t& v = w[1] == "num_cols" ? cols : rows;
      if (w.size() != 3 || !parseCount(w[2], v) || v == 0 || v > 2147483647u) // PCL's int
        refuse("the PLY header's line \"" + line.substr(0, 60) + "\" has no positive whole number");
      continue;
    }
    if (w[0] == "comment" || w[0] == "obj_info")
      continue;
    if (w[0] == "format") {
      if (w.size() != 3 ||
          (w[1] != "ascii" && w[1] != "binary_little_endian" && w[1] != "binary_big_endian"))
        refuse("the PLY header's format line \"" + line + "\" is not ascii or binary");
      format = w[1];
    }
    else if (w[0] == "element") {
      Element e;
      if (w.size() != 3 || !parseCount(w[2], e.count))
        refuse("the PLY header's element line \"" + line + "\" has no whole-number count");
      e.name = w[1];
      elements.push_back(e);
    }
    else if (w[0] == "property") {
      if (elements.empty())
        refuse("the PLY header has a property before any element");
      Element& e = elements.back();
      if (w.size() == 5 && w[1] == "list") {
        const std::uint64_t c = plySize(w[2]), v = plySize(w[3]);
        if (c == 0 || v == 0 || w[2] == "float" || w[2] == "double" || w[2] == "float32" ||
            w[2] == "float64")
          refuse("the PLY header's list property \"" + line + "\" has an unknown type");
        e.min_bytes += c;
        e.min_values += 1;
      }
      else if (w.size() == 3 && plySize(w[1]) > 0) {
        e.min_bytes += plySize(w[1]);
        e.min_values += 1;
        e.scalars.push_back(w[2]);
        facts.has_normals =
          facts.has_normals || (e.name == "vertex" && (w[2] == "nx" || w[2] == "normal_x"));
        if (e.name == "vertex" && (w[2] == "x" || w[2] == "y" || w[2] == "z")) {
          if (std::count(e.scalars.begin(), e.scalars.end(), w[2]) > 1)
            refuse("the PLY's vertices have the property " + w[2] + " twice");
          if (w[1] != "float" && w[1] != "float32" && w[1] != "double" && w[1] != "float64")
            refuse("the PLY's vertex property " + w[2] + " has the unsupported type " + w[1] +
                   "; x, y and z must be float or double");
          facts.double_xyz = facts.double_xyz || plySize(w[1]) == 8;
        }
      }
      else
        refuse("the PLY header's property line \"" + line + "\" is not understood");
    }
    else if (w[0] == "end_header")
      ended = true;
    else
      refuse("the PLY header has an unknown line \"" + line.substr(0, 60) + "\"");
  }
  if (format.empty())
    refuse("the PLY header has no format line");
  const Element* vertex = nullptr;
  for (const auto& e : elements)
    if (e.name == "vertex")
      vertex = &e;
  if (!vertex)
    refuse("the PLY has no vertex element: it holds no points");
  for (const char* axis : { "x", "y", "z" })
    if (std::find(vertex->scalars.begin(), vertex->scalars.end(), axis) == vertex->scalars.end())
      refuse("the PLY's vertices have no " + std::string(axis) + ": they hold no point positions");
  const Element* grid = nullptr;
  for (const auto& e : elements)
    if (e.name == "range_grid")
      grid = &e;
  const std::uint64_t sized = grid ? grid->count : vertex->count;
  if ((cols > 0 || rows > 0) && static_cast<long double>(cols > 0 ? cols : 1) *
                                    static_cast<long double>(rows > 0 ? rows : 1) !=
                                  static_cast<long double>(sized))
    refuse("the PLY's obj_info num_cols " + std::to_string(cols > 0 ? cols : 1) + " x num_rows " +
           std::to_string(rows > 0 ? rows : 1) + " is not its " + std::to_string(sized) +
           (grid ? " range grid cells" : " vertices"));
  const std::uint64_t body = file_size > at ? file_size - at : 0;
  long double least = 0; // in bytes; long double so that absurd counts do not wrap
  for (const auto& e : elements)
    least += static_cast<long double>(e.count) * (format == "ascii"
                                                    ? 2.0L * static_cast<long double>(e.min_values)
                                                    : static_cast<long double>(e.min_bytes));
  if (least > static_cast<long double>(body))
    refuse("the PLY's header promises " + std::to_string(vertex->count) + " vertices" +
           (elements.size() > 1 ? " and more" : std::string()) + " but its " +
           std::to_string(body) + " bytes of data cannot hold them");
  bool lists = false; // a list's items make an element's size unknown from the header
  for (const auto& e : elements)
    lists = lists || e.min_values > e.scalars.size();
  if (format != "ascii" && !lists && vertex->count > 0)
    refuseTail(body - static_cast<std::uint64_t>(least), static_cast<std::uint64_t>(least));
  facts.points = sized; // PCL loads a range grid's PLY with a row a grid cell
  facts.point_bytes = vertex->min_bytes;
  return facts;
}

HeaderFacts
checkCloudFile(const std::string& path, const std::string& extension)
{
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw Failure(unreadable_input, "cannot read " + path + ": " + std::strerror(errno) + ".");
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::uint64_t>(std::max<std::streamoff>(0, in.tellg()));
  in.seekg(0);
  // A header is text at the start; 1 MiB holds any real one (and the words after it).
  std::string head(static_cast<std::size_t>(std::min<std::uint64_t>(size, 1u << 20)), '\0');
  in.read(&head[0], static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<std::size_t>(in.gcount()));
  try {
    return extension == ".pcd" ? checkPCDHeader(head, size) : checkPLYHeader(head, size);
  } catch (const Failure& f) {
    throw Failure(f.code, "cannot read " + path + ": " + f.what() + ".");
  }
}

} // namespace ribbons_app
