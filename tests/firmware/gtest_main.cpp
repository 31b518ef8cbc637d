// The entry point of every firmware test suite. PlatformIO compiles the sources of the parent
// folders of a suite (tests/firmware/) into it, so the suites themselves hold only TESTs.
#include <gtest/gtest.h>

int main(int argc, char **argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
