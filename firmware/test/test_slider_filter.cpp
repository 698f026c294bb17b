#include "check.hpp"
#include "sampling/slider_filter.hpp"

using tilde::SliderFilter;

TEST_CASE("slider filter passes through when disabled and starts at the first sample") {
  SliderFilter f;
  f.configure(0, 2000, 0);
  CHECK_EQ(f.update(512), 512U);
  CHECK_EQ(f.update(100), 100U);
  CHECK_EQ(f.update(1023), 1023U);
}

TEST_CASE("slider filter low-pass reaches a step with the expected time constant") {
  SliderFilter f;
  f.configure(40, 2000, 0);  // tau = 1/(2*pi*40) = 3.98 ms = 8 samples (alpha 28/256)
  f.update(0);
  uint16_t v = 0;
  int n63 = -1;
  for (int i = 1; i <= 200; ++i) {
    v = f.update(1000);
    if (n63 < 0 && v >= 632U) {
      n63 = i;
    }
  }
  CHECK_EQ(v, 1000U);  // settles exactly, no stall below the input
  CHECK_GE(n63, 7);
  CHECK_LE(n63, 10);
}

TEST_CASE("slider filter deadband holds against one-count jitter but follows real moves") {
  SliderFilter f;
  f.configure(0, 2000, 1);
  CHECK_EQ(f.update(500), 500U);
  CHECK_EQ(f.update(501), 500U);
  CHECK_EQ(f.update(499), 500U);
  CHECK_EQ(f.update(501), 500U);
  CHECK_EQ(f.update(502), 502U);
  CHECK_EQ(f.update(501), 502U);
  CHECK_EQ(f.update(498), 498U);
}
