// The one Catch2 main of every fovea test binary (Debian's libCatch2WithMain.a is amd64-only: see docs).
#define CATCH_CONFIG_MAIN
#include <catch2/catch.hpp>
