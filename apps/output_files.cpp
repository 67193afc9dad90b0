#include "output_files.h"

#include <algorithm>
#include <cstdio>

#include <sys/stat.h>
#include <unistd.h>

#include "app_common.h"

namespace ribbons_app {

void
checkOutputPath(const std::string& option,
                const std::string& path,
                const std::vector<std::string>& extensions)
{
  std::string lower = path;
  std::transform(
    lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  bool known = false;
  std::string list;
  for (const auto& e : extensions) {
    known = known ||
            (lower.size() > e.size() && lower.compare(lower.size() - e.size(), e.size(), e) == 0);
    list += (list.empty() ? "" : " or ") + e;
  }
  if (!known)
    throw Failure(unwritable_output,
                  option + " " + path + ": the file name must end in " + list + ".");
  struct stat st;
  if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode))
    throw Failure(unwritable_output, option + " " + path + " is a directory, not a file.");
  const auto slash = path.find_last_of('/');
  const std::string dir =
    slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
    throw Failure(unwritable_output,
                  "cannot write " + path + ": the directory " + dir + " does not exist.");
  if (::access(dir.c_str(), W_OK) != 0)
    throw Failure(unwritable_output,
                  "cannot write " + path + ": the directory " + dir + " is not writable.");
}

void
WrittenFiles::removeAll()
{
  for (const auto& p : paths_)
    std::remove(p.c_str());
  paths_.clear();
}

} // namespace ribbons_app
