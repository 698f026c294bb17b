// doctest main for `pio test -e native` (PlatformIO compiles the files at the root of
// test_dir with the tests). CMake's native build has its own main in native/.
#if defined(TILDE_PIO_DOCTEST_MAIN)
#define DOCTEST_CONFIG_IMPLEMENT
#include "check.hpp"

int main(int argc, char** argv) {
  doctest::Context context;
  context.setOption("success", true);      // PlatformIO reads per-case results
  context.setOption("no-exitcode", true);  // and decides the status itself
  context.applyCommandLine(argc, argv);
  return context.run();
}
#endif
