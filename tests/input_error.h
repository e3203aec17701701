#pragma once
// The message of the InputError a call throws, for tests that assert error text.
#include <catch2/catch.hpp>
#include <exception>
#include <string>

#include "io/error.h"

namespace pvdb::testing {

// The InputError message `f` throws; fails the test when it throws nothing or something else.
template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  } catch (const std::exception& e) {
    FAIL("expected InputError, got: " << e.what());
  }
  FAIL("expected InputError, nothing was thrown");
  return {};
}

}  // namespace pvdb::testing
