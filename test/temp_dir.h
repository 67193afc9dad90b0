// TempDir: a fresh directory of a test's own, removed with everything in it when it goes.
#pragma once

#include <stdlib.h> // mkdtemp

#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>

#include <gtest/gtest.h>

/**
 * A directory made with mkdtemp under ::testing::TempDir() (TEST_TMPDIR, TMPDIR or /tmp), named
 * after the test that runs (pcl_ribbons_Suite.Name.XXXXXX), and removed recursively with whatever
 * was written in it (links are removed, never followed) when the object is destroyed. A test
 * declares one and writes every file of its own inside it; a helper that needs scratch space for
 * a moment (a tool's stderr) declares its own.
 */
class TempDir
{
public:
  TempDir()
  {
    std::string name = "pcl_ribbons_";
    if (const auto* info = ::testing::UnitTest::GetInstance()->current_test_info())
      name += std::string(info->test_suite_name()) + "." + info->name();
    else
      name += "test";
    for (char& c : name) // parameterised names hold '/'
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_' && c != '-')
        c = '_';
    std::string pattern = ::testing::TempDir() + name + ".XXXXXX";
    if (::mkdtemp(&pattern[0]) == nullptr) // the test fails: it must not write elsewhere
      throw std::runtime_error("cannot make a temporary directory " + pattern + ": " +
                               std::strerror(errno));
    root_ = pattern;
    dir_ = pattern + "/";
  }

  ~TempDir()
  {
    std::error_code ignored;
    std::filesystem::remove_all(root_, ignored);
  }

  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  /** The directory, ending in '/'. */
  const std::string& dir() const { return dir_; }

  /** `name` in the directory (nothing is made there). */
  std::string path(const std::string& name) const { return dir_ + name; }

private:
  std::string root_; ///< the directory, without the '/' of dir_
  std::string dir_;
};
