/**
 * \file detail/files.h
 * \brief Internal: writing a file whole or not at all.
 */
#pragma once

#include <string>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {
namespace detail {

/**
 * \brief Writes `bytes` to a fresh temporary in path's directory (mkstemp: never an existing
 * file or link), fsyncs it and renames it over path. Throws RibbonFileError; on failure the
 * temporary is removed and path is left as it was.
 */
PCL_RIBBONS_EXPORT void writeFileAtomically(const std::string& path, const std::string& bytes);

} // namespace detail
} // namespace pcl_ribbons
