// `fovea score`: scores results.jsonl against a simulator's truth.json, per pipeline, saying what was not scored.
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/recording_truth.hpp"
#include "score/score.hpp"

namespace fovea::fw::cli {
namespace {

struct Options {
  std::string results;
  std::string truth;
  std::string json;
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
  return 0;
}

Command addScoreCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "score", "Score results.jsonl against truth.json: tag corners and poses, notes, SfM trajectory (docs/RESULTS.md)");
  sub->add_option("results", options->results, "results.jsonl from fovea replay")->required();
  sub->add_option("truth", options->truth, "truth.json from fovea sim")->required();
  sub->add_option("--json", options->json, "also write the score as JSON to this file");
  sub->add_option("--notes-max-distance-m", options->score.notes_max_distance_m,
                  "truth notes farther than this are not expected")
      ->capture_default_str();
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"score", &addScoreCommand};

}  // namespace

}  // namespace fovea::fw::cli
