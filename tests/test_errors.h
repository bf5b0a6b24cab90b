// error_of: the message a test expects from a ValueError (no torch: test_core uses it too).
#pragma once

#include <exception>
#include <string>

#include "common/errors.h"

namespace galopp::testing {

// The message of f()'s ValueError; "" when it does not throw, "other: ..." for another
// exception.
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const ValueError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("other: ") + e.what();
  }
  return "";
}

}  // namespace galopp::testing
