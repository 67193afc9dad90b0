// Running the tools from a test: a shell command's exit code and stderr, and small file helpers.
#pragma once

#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdlib>
#include <dirent.h>
#include <fstream>
#include <iterator>
#include <set>
#include <string>

#include "temp_dir.h"

namespace tool_run {

struct ToolRun
{
  int code;        ///< exit code, or -signal
  std::string err; ///< stderr
};

/** `cmd` through the shell, stdout discarded: its exit code (or -signal) and its stderr. */
inline ToolRun
runCommand(const std::string& cmd)
{
  const TempDir scratch;
  const std::string err_file = scratch.path("stderr.txt");
  const int status = std::system((cmd + " >/dev/null 2>" + err_file).c_str());
  std::ifstream in(err_file);
  std::string err((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (WIFSIGNALED(status))
    return { -WTERMSIG(status), err };
  // The shell reports a child killed by a signal as 128 + signal.
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return { code > 128 ? -(code - 128) : code, err };
}

/** `bytes` written to the file `name` in the test's directory: its path. */
inline std::string
write(const TempDir& dir, const std::string& name, const std::string& bytes)
{
  const std::string p = dir.path(name);
  std::ofstream(p, std::ios::binary) << bytes;
  return p;
}

inline std::string
read(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/** The "tiles" count of a tool's stats file (0: not a tiled run). */
inline int
tilesIn(const std::string& stats)
{
  const std::string s = read(stats);
  const std::size_t block = s.find("\"tiles\": {");
  const std::size_t at = s.find("\"tiles\": ", block + 10);
  return block == std::string::npos || at == std::string::npos ? 0 : std::stoi(s.substr(at + 9));
}

inline bool
exists(const std::string& path)
{
  struct stat st;
  return ::lstat(path.c_str(), &st) == 0;
}

/** Files in the test's directory whose names start with '.' (the tools' temporaries). */
inline std::set<std::string>
temporaries(const TempDir& dir)
{
  std::set<std::string> found;
  if (DIR* d = ::opendir(dir.dir().c_str())) {
    while (dirent* e = ::readdir(d)) {
      const std::string n = e->d_name;
      if (n.size() > 2 && n[0] == '.')
        found.insert(n);
    }
    ::closedir(d);
  }
  return found;
}

} // namespace tool_run
