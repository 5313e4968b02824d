// The registry of `fovea` subcommands: each lives in its own cmd_<name>.cpp and adds itself here.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw::cli {

/// A subcommand: its parser, and what runs when it was chosen (returns the process exit code).
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

/// Adds every subcommand to `app`.
std::vector<Command> addCommands(CLI::App& app);

// One function per subcommand (cmd_<name>.cpp).
Command addBoardCommand(CLI::App& app);

/// Prints an error the way every command does: "fovea <command>: <message> (<context>)" on stderr.
void printError(const char* command, const Error& error);

}  // namespace fovea::fw::cli
