/**
 * \file errors.h
 * \brief The exceptions of pcl_ribbons, all derived from pcl::PCLException.
 *
 * One error style per layer (docs/design.md, "Errors"): RibbonEstimation is a pcl::Feature and
 * reports as PCL's features do (PCL_ERROR and an empty output); every other public function
 * throws one of these, with a sentence as what().
 */
#pragma once

#include <string>

#include <pcl/exceptions.h>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/** \brief The base of every pcl_ribbons exception. */
class PCL_RIBBONS_EXPORT RibbonError : public pcl::PCLException
{
public:
  explicit RibbonError(const std::string& sentence)
    : pcl::PCLException(sentence)
    , sentence_(sentence)
  {
  }
  /** \brief The sentence alone (PCLException's what() puts ": " in front of it). */
  const char* what() const noexcept override { return sentence_.c_str(); }

private:
  std::string sentence_;
};

/** \brief An argument a function cannot work on (sizes that differ, a link out of range, ...). */
class PCL_RIBBONS_EXPORT InvalidInputError : public RibbonError
{
public:
  using RibbonError::RibbonError;
};

/** \brief A file that cannot be written or read, or is malformed. */
class PCL_RIBBONS_EXPORT RibbonFileError : public RibbonError
{
public:
  using RibbonError::RibbonError;
};

/** \brief A picture that cannot be made (no display, no VTK, a file not written). */
class PCL_RIBBONS_EXPORT RenderError : public RibbonError
{
public:
  using RibbonError::RibbonError;
};

} // namespace pcl_ribbons
