// The subcommand registry, and the error printer every command shares.
#include "cli/commands.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>

namespace fovea::fw::cli {
namespace {

struct Entry {
  const char* name;
  CommandFactory factory;
};

// A function-local static: registrations run during static initialisation, in no defined order across files.
std::vector<Entry>& registry() {
  static std::vector<Entry> entries;
  return entries;
}

}  // namespace

Registration::Registration(const char* name, CommandFactory factory) { registry().push_back({name, factory}); }

std::vector<Command> addCommands(CLI::App& app) {
  auto entries = registry();
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return std::strcmp(a.name, b.name) < 0; });
  std::vector<Command> commands;
  for (const auto& entry : entries) commands.push_back(entry.factory(app));
  return commands;
}

void printError(const char* command, const Error& error) {
  std::array<char, 320> text{};
  std::fprintf(stderr, "fovea %s: %.*s\n", command, static_cast<int>(describe(error, text).size()), text.data());
}

}  // namespace fovea::fw::cli
