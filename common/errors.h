// Error types raised at the boundary (SPEC 11). Messages name the offending value, the
// expected range and where the value came from. The bindings map ValueError to Python's
// ValueError and TypeError to TypeError.
#pragma once

#include <stdexcept>
#include <string>

namespace galopp {

struct ValueError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

struct TypeError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// The first line of an error's text: LibTorch's messages carry C++ frames after it, and a
// message that names a path and a reason is all a user should read.
inline std::string first_line(const std::string& text) { return text.substr(0, text.find('\n')); }

}  // namespace galopp
