// Small POSIX file helpers. LibTorch's shared library exports its own copy of parts of
// std::filesystem, which then interposes on ours at run time (seen: remove_all crashing
// inside libtorch.so); code that links torch uses these instead.
#pragma once

#include <functional>
#include <string>

namespace galopp {

bool file_exists(const std::string& path);
// mkdir -p; throws std::runtime_error naming the path on failure.
void make_directories(const std::string& path);
// rm -r of a path (file or directory tree); missing paths are fine.
void remove_tree(const std::string& path);
std::string parent_directory(const std::string& path);

// Replaces path whole or not at all: write(tmp_path) writes path + ".tmp", which then takes
// path's place by rename (atomic on POSIX), so a kill leaves the old file or the new one,
// never a torn one. Throws std::runtime_error naming both paths when the rename fails.
void atomic_write(const std::string& path, const std::function<void(const std::string& tmp_path)>& write);
// atomic_write of text.
void atomic_write_text(const std::string& path, const std::string& text);

}  // namespace galopp
