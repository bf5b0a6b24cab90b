#include "common/progress.h"

#include <unistd.h>

#include <cstdio>

namespace galopp {

std::string format_duration(double s) {
  if (s < 0 || s > 1e7) return "?";
  const int total = static_cast<int>(s + 0.5);
  char buf[32];
  if (total >= 3600) {
    std::snprintf(buf, sizeof buf, "%dh%02dm", total / 3600, (total / 60) % 60);
  } else {
    std::snprintf(buf, sizeof buf, "%dm%02ds", total / 60, total % 60);
  }
  return buf;
}

Progress::Progress(std::string label, int64_t total, std::string unit, bool enabled)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(enabled),
      tty_(isatty(fileno(stderr)) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

void Progress::update(int64_t done, const std::string& extra) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_draw_).count();
  if (since < (tty_ ? 0.2 : 5.0)) return;
  last_draw_ = now;
  draw(done, extra, false);
}

void Progress::finish(const std::string& extra) {
  if (enabled_) draw(total_, extra, true);
}

void Progress::draw(int64_t done, const std::string& extra, bool last) {
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? done / elapsed : 0.0;
  const double eta = rate > 0 ? (total_ - done) / rate : -1.0;
  const double frac = total_ > 0 ? static_cast<double>(done) / total_ : 1.0;
  constexpr int kWidth = 24;
  std::string bar(kWidth, ' ');
  for (int i = 0; i < static_cast<int>(frac * kWidth + 1e-9) && i < kWidth; ++i) bar[i] = '#';
  std::fprintf(stderr, "%s%s [%s] %3.0f%% %.3g %s/s elapsed %s ETA %s %s%s", tty_ ? "\r" : "", label_.c_str(),
               bar.c_str(), 100.0 * frac, rate, unit_.c_str(), format_duration(elapsed).c_str(),
               last ? "0m00s" : format_duration(eta).c_str(), extra.c_str(), (last || !tty_) ? "\n" : "");
  std::fflush(stderr);
}

}  // namespace galopp
