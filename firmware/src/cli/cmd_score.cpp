// `fovea score`: scores results.jsonl against a simulator's truth.json, per pipeline, saying what was not scored.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.hpp"
#include <optional>

#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/recording_truth.hpp"
#include "score/score.hpp"

namespace fovea::fw::cli {
namespace cmd_score {  // named after the file, not anonymous (commands.hpp)

struct Options {
  std::string results;
  std::string truth;
  std::string json;
  std::string topdown_png;
  std::string layout;
  std::vector<std::string> topdown_also;
  score::ScoreOptions score;
};

int run(const Options& options) {
  auto results = score::readResults(options.results);
  if (!results) {
    printError("score", results.error());
    return 2;
  }
  auto truth = hal::readTruth(options.truth);
  if (!truth) {
    printError("score", truth.error());
    return 2;
  }
  const auto doc = score::scoreAll(*results, *truth, options.score, options.results, options.truth);
  score::printScore(doc, stdout);
  if (!options.json.empty()) {
    if (auto written = hal::writeTextFile(options.json, doc.dump(2) + "\n"); !written) {
      printError("score", written.error());
      return 1;
    }
  }
  if (!options.topdown_png.empty()) {
    // The layout: --layout, else the one the truth was rendered with.
    const std::string layout_name = !options.layout.empty() ? options.layout : truth->layout_name;
    std::optional<geo::FieldLayout> layout;
    if (!layout_name.empty()) {
      auto loaded = hal::loadFieldLayout(layout_name);
      if (!loaded) {
        printError("score", loaded.error());
        return 2;
      }
      layout = std::move(*loaded);
    }
    const auto input = score::matchFrames(*results, *truth, options.score);
    // Other cameras of the same run: their frames match this truth's robot path by frame index.
    std::vector<score::Results> other_results;
    other_results.reserve(options.topdown_also.size());
    for (const auto& path : options.topdown_also) {
      auto other = score::readResults(path);
      if (!other) {
        printError("score", other.error());
        return 2;
      }
      other_results.push_back(std::move(*other));
    }
    std::vector<score::ScoreInput> others;
    for (const auto& other : other_results) others.push_back(score::matchFrames(other, *truth, options.score));
    if (auto written = score::writeTopDownPng(input, others, layout ? &*layout : nullptr, options.topdown_png);
        !written) {
      printError("score", written.error());
      return 1;
    }
    std::printf("wrote %s\n", options.topdown_png.c_str());
  }
  return 0;
}

Command addScoreCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "score", "Score results.jsonl against truth.json: tag corners and poses, notes, SfM trajectory (docs/RESULTS.md)");
  sub->add_option("results", options->results, "results.jsonl from fovea replay")->required();
  sub->add_option("truth", options->truth, "truth.json from fovea sim")->required();
  sub->add_option("--json", options->json, "also write the score as JSON to this file");
  sub->add_option("--topdown-png", options->topdown_png,
                  "also draw the field from above to this PNG: tags, true and estimated robot paths, notes");
  sub->add_option("--topdown-also", options->topdown_also,
                  "results.jsonl of another camera of the same run, drawn on the --topdown-png too (repeatable)");
  sub->add_option("--layout", options->layout,
                  "field layout for --topdown-png (WPILib JSON or builtin:<name>; default: the truth's)");
  sub->add_option("--notes-max-distance-m", options->score.notes_max_distance_m,
                  "truth notes farther than this are not expected")
      ->capture_default_str();
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"score", &addScoreCommand};

}  // namespace cmd_score

}  // namespace fovea::fw::cli
