#include "check.hpp"

TEST_CASE("forced failure") { CHECK(1 == 2); }
