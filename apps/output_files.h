// Output paths of the tools: checked before any work, written whole, removed again on failure.
#pragma once

#include <string>
#include <vector>

namespace ribbons_app {

/** Throws Failure(unwritable_output) unless `path` ends in one of `extensions` and can be written.
 */
void checkOutputPath(const std::string& option,
                     const std::string& path,
                     const std::vector<std::string>& extensions);

/** Remembers what was written, so that a failure later removes it ("nothing half-written"). */
class WrittenFiles
{
public:
  void add(const std::string& path) { paths_.push_back(path); }
  void removeAll();
  const std::vector<std::string>& paths() const { return paths_; }

private:
  std::vector<std::string> paths_;
};

} // namespace ribbons_app
