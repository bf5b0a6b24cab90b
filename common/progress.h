// Progress line for long runs: done/total, rate, ETA; redrawn in place on a terminal, one
// line every few seconds otherwise (logs, CI).
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace galopp {

class Progress {
 public:
  Progress(std::string label, int64_t total, std::string unit, bool enabled = true);
  // Reports `done` units finished; `extra` is appended (e.g. live metrics).
  void update(int64_t done, const std::string& extra = "");
  void finish(const std::string& extra = "");

 private:
  void draw(int64_t done, const std::string& extra, bool last);
  std::string label_, unit_;
  int64_t total_;
  bool enabled_, tty_;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

std::string format_duration(double seconds);

}  // namespace galopp
