// The lock that makes a run directory one training's.
#pragma once

#include <string>

namespace galopp {

// An exclusive lock on dir/.lock (flock) for the object's life, with this process's id written
// in the file: a second holder, in this process or another, is refused with an error naming
// the directory and the holder's pid. The kernel drops the lock when the process ends, a kill
// included, so a stale file locks nothing.
class DirectoryLock {
 public:
  explicit DirectoryLock(const std::string& dir);
  ~DirectoryLock();
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace galopp
