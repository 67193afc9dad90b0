// Output paths of the tools: checked before any work, written to fresh temporaries, and put in
// place together only when every one of them was written (docs/design.md, "Errors").
#pragma once

#include <string>
#include <vector>

namespace ribbons_app {

/**
 * Makes SIGINT, SIGTERM and SIGHUP remove the registered temporaries (the tools' and the
 * library's writers') before the process ends as the signal would end it.
 */
void installSignalCleanup();

/**
 * The outputs of one run. add() checks a path up front (extension, directory, and that it is not
 * the same file as an input or another output, by device and inode); temporaryFor() gives the
 * name a writer writes to (a fresh file made with mkstemp beside the target, never a link);
 * commit() renames every temporary over its target at the end; otherwise the destructor removes
 * the temporaries, and every file that existed before the run is left as it was. The temporaries
 * are registered for removal by a signal handler too (installSignalCleanup).
 */
class OutputFiles
{
public:
  explicit OutputFiles(std::vector<std::string> inputs)
    : inputs_(std::move(inputs))
  {
  }
  /** The files an output must not be (checked by add()). */
  void setInputs(std::vector<std::string> inputs) { inputs_ = std::move(inputs); }
  ~OutputFiles() { abandon(); }
  OutputFiles(const OutputFiles&) = delete;
  OutputFiles& operator=(const OutputFiles&) = delete;

  /** Throws Failure(unwritable_output) unless `path` ends in one of `extensions`, can be written
   * and is none of the inputs and no other output. */
  void add(const std::string& option,
           const std::string& path,
           const std::vector<std::string>& extensions);
  /** The temporary to write `path` to (made on first call). Throws Failure(unwritable_output). */
  std::string temporaryFor(const std::string& path);
  /** Puts every written temporary in place; the targets written, in order. */
  std::vector<std::string> commit();
  /** Removes the temporaries. */
  void abandon();
  /** `message` with each temporary's name replaced by its target's (for error messages). */
  std::string withTargetNames(std::string message) const;

private:
  struct Entry
  {
    std::string path, temporary;
    int slot = -1; ///< the temporary's in pcl_ribbons::registerTemporary
  };
  std::vector<std::string> inputs_;
  std::vector<Entry> entries_;
};

} // namespace ribbons_app
