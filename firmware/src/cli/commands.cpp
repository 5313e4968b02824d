// The list of subcommands, and the error printer they share.
#include "cli/commands.hpp"

#include <cstdio>

namespace fovea::fw::cli {

std::vector<Command> addCommands(CLI::App& app) {
  return {
      addBoardCommand(app),
  };
}

void printError(const char* command, const Error& error) {
  std::array<char, 320> text{};
  std::fprintf(stderr, "fovea %s: %.*s\n", command, static_cast<int>(describe(error, text).size()), text.data());
}

}  // namespace fovea::fw::cli
