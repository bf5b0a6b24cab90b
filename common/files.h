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

// Every file galopp writes goes through these: written to path + ".tmp", flushed to the disk
// (fsync), checked, then renamed over path (atomic on POSIX), so a kill or a failed write
// leaves the old file or the new one, never a torn one, and no temporary. A failure throws
// std::runtime_error naming the path and the reason ("No space left on device", "Read-only
// file system", ...).
// Testing: GALOPP_FAIL_WRITES=TEXT makes every write to a path containing TEXT fail as a full
// disk would (the temporary is written, then the failure is raised and the temporary removed).
void atomic_write(const std::string& path, const std::function<void(const std::string& tmp_path)>& write);
// atomic_write of text (or any bytes).
void atomic_write_text(const std::string& path, const std::string& text);
// Appends text to path (created when absent) and checks that every byte reached the file;
// throws std::runtime_error naming the path and the reason otherwise. For logs that grow by a
// line at a time (progress.csv, metrics.jsonl, evals.csv).
void append_text(const std::string& path, const std::string& text);
// The whole file; throws std::runtime_error naming the path and the reason when it cannot be read.
std::string read_file(const std::string& path);

}  // namespace galopp
