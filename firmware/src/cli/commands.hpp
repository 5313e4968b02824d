// The registry of `fovea` subcommands: each lives in its own cmd_<name>.cpp and registers itself.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw::cli {

/// --no-progress's help, the same on every command with a progress line (fw::ProgressLine).
inline constexpr const char* kNoProgressHelp =
    "no progress line on stderr (on a terminal one line in place; in a log a line as each stage starts and at most "
    "one per 10 s)";

/// A subcommand: its parser, and what runs when it was chosen (returns the process exit code).
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

/// Adds a subcommand to `app` and returns it with its runner.
using CommandFactory = Command (*)(CLI::App& app);

/// Registers a subcommand at static-initialisation time. Each cmd_<name>.cpp has one:
///   const fovea::fw::cli::Registration kRegistration{"board", &addBoardCommand};
/// The CLI sources are compiled into the executable itself (not a static library), so no registration is
/// dropped by the linker. Commands appear in --help sorted by name. Each file keeps its Options, run() and
/// kRegistration in a namespace named after it (cmd_board, ...), not an anonymous one: host-release compiles
/// the subcommands in batches (CMAKE_UNITY_BUILD), where those names must not meet.
struct Registration {
  Registration(const char* name, CommandFactory factory);
};

/// Adds every registered subcommand to `app`.
std::vector<Command> addCommands(CLI::App& app);

/// Prints an error the way every command does: "fovea <command>: <message> (<context>)" on stderr.
void printError(const char* command, const Error& error);

}  // namespace fovea::fw::cli
