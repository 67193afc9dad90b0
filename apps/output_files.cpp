// The outputs of a run: checked, written to temporaries, put in place together (output_files.h).
#include "output_files.h"

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>

#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <pcl_ribbons/files.h>

#include "app_common.h"

namespace ribbons_app {

namespace {

std::string
directoryOf(const std::string& path)
{
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
}

bool
sameFile(const std::string& a, const std::string& b)
{
  struct stat sa, sb;
  return ::stat(a.c_str(), &sa) == 0 && ::stat(b.c_str(), &sb) == 0 && sa.st_dev == sb.st_dev &&
         sa.st_ino == sb.st_ino;
}

} // namespace

void
OutputFiles::add(const std::string& option,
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
  // Outputs are renamed into place, which would replace a FIFO or a device node: refused.
  if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
    throw Failure(unwritable_output,
                  option + " " + path + " is " + kindOfFile(st.st_mode) +
                    ", not a regular file: refusing to replace it.");
  const std::string dir = directoryOf(path);
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
    throw Failure(unwritable_output,
                  "cannot write " + path + ": the directory " + dir + " does not exist.");
  if (::access(dir.c_str(), W_OK) != 0)
    throw Failure(unwritable_output,
                  "cannot write " + path + ": the directory " + dir + " is not writable.");
  for (const auto& in : inputs_)
    if (sameFile(in, path))
      throw Failure(unwritable_output,
                    option + " " + path + " is the input " + in +
                      ": refusing to write over it (choose another output name).");
  for (const auto& e : entries_)
    if (e.path == path || sameFile(e.path, path))
      throw Failure(unwritable_output,
                    option + " " + path + " is already another output of this run.");
  entries_.push_back({ path, "" });
}

std::string
OutputFiles::temporaryFor(const std::string& path)
{
  for (auto& e : entries_)
    if (e.path == path) {
      if (e.temporary.empty()) {
        std::string tmp = pcl_ribbons::temporaryPatternFor(path);
        const int fd = ::mkstemp(&tmp[0]);
        if (fd < 0)
          throw Failure(unwritable_output,
                        "cannot write " + path + ": " + std::strerror(errno) + ".");
        ::close(fd);
        e.temporary = tmp;
        e.slot = pcl_ribbons::registerTemporary(tmp);
      }
      return e.temporary;
    }
  throw Failure(internal, "the output " + path + " was not checked before it was written.");
}

std::string
OutputFiles::withTargetNames(std::string message) const
{
  for (const auto& e : entries_) {
    if (e.temporary.empty())
      continue;
    for (auto at = message.find(e.temporary); at != std::string::npos;
         at = message.find(e.temporary, at + e.path.size()))
      message.replace(at, e.temporary.size(), e.path);
  }
  return message;
}

std::vector<std::string>
OutputFiles::commit()
{
  std::vector<std::string> done;
  for (auto& e : entries_) {
    if (e.temporary.empty())
      continue;
    if (std::rename(e.temporary.c_str(), e.path.c_str()) != 0)
      throw Failure(unwritable_output,
                    "cannot put " + e.path + " in place: " + std::strerror(errno) + ".");
    pcl_ribbons::unregisterTemporary(e.slot);
    e.slot = -1;
    e.temporary.clear();
    done.push_back(e.path);
  }
  return done;
}

void
OutputFiles::abandon()
{
  for (auto& e : entries_)
    if (!e.temporary.empty()) {
      ::unlink(e.temporary.c_str());
      pcl_ribbons::unregisterTemporary(e.slot);
      e.slot = -1;
      e.temporary.clear();
    }
}

namespace {

void
removeTemporariesAndStop(int sig)
{
  pcl_ribbons::removeTemporaries(); // async-signal-safe: unlink over fixed slots
  ::signal(sig, SIG_DFL);
  ::raise(sig); // ends as the signal would have (a shell sees 128 + sig)
}

} // namespace

void
installSignalCleanup()
{
  struct sigaction action;
  std::memset(&action, 0, sizeof action);
  action.sa_handler = removeTemporariesAndStop;
  sigemptyset(&action.sa_mask);
  for (const int sig : { SIGINT, SIGTERM, SIGHUP })
    ::sigaction(sig, &action, nullptr);
}

} // namespace ribbons_app
