// Small POSIX file helpers. LibTorch's shared library exports its own copy of parts of
// std::filesystem, which then interposes on ours at run time (seen: remove_all crashing
// inside libtorch.so); code that links torch uses these instead.
#pragma once

#include <string>

namespace galopp {

bool file_exists(const std::string& path);
// mkdir -p; throws std::runtime_error naming the path on failure.
void make_directories(const std::string& path);
// rm -r of a path (file or directory tree); missing paths are fine.
void remove_tree(const std::string& path);
std::string parent_directory(const std::string& path);

}  // namespace galopp
