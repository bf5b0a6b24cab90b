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

}  // namespace galopp
