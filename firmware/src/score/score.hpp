// `fovea score`: results.jsonl against truth.json, one scorer per pipeline (score_<pipeline>.cpp), each saying
// what it measured and what it could not score and why (docs/RESULTS.md).
#pragma once

#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <span>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/hal/recording_truth.hpp"

namespace fovea::fw::score {

using Json = nlohmann::json;

/// Knobs of the scorers.
struct ScoreOptions {
  double notes_max_distance_m = 4.0;  ///< truth notes farther than this are not expected
};

/// A results frame line matched to its truth frame.
struct MatchedFrame {
  const Json* result = nullptr;
  const hal::FrameTruth* truth = nullptr;
};

struct ScoreInput {
  const hal::Truth* truth = nullptr;
  const Json* header = nullptr;          ///< results header (null when the file has none)
  std::vector<MatchedFrame> frames;      ///< in frame order
  ScoreOptions options;
};

/// One pipeline's score: metrics, or the reason there are none; `not_scored` lists parts left out and why.
struct PipelineScore {
  bool scored = false;
  std::string reason;
  Json metrics = Json::object();
  std::vector<std::string> not_scored;
};

using Scorer = PipelineScore (*)(const ScoreInput& input);

// The scorers, one per file.
PipelineScore scoreTags(const ScoreInput& input);
PipelineScore scoreNotes(const ScoreInput& input);
PipelineScore scoreSfm(const ScoreInput& input);

/// {median, mean, p95, max} of `values` (empty -> nulls).
[[nodiscard]] Json summaryStats(std::vector<double> values);
/// Reads a {"t": [...], "q": [...]} transform; false when `j` is not one.
bool readPose(const Json& j, geo::Pose3d& out);

/// Parses results.jsonl text; errors name "<origin>:<line>". Returns header (or null) and frame lines.
struct Results {
  Json header;
  std::vector<Json> frames;
  int skips = 0;
};
[[nodiscard]] Expected<Results> parseResults(std::string_view text, std::string_view origin);
[[nodiscard]] Expected<Results> readResults(const std::string& path);

/// The results' frame lines matched to their truth frames by frame index, in frame order; `results_only`
/// (optional) counts lines with no truth frame.
[[nodiscard]] ScoreInput matchFrames(const Results& results, const hal::Truth& truth, const ScoreOptions& options,
                                     int* results_only = nullptr);

/// A top-down picture of the field (PNG): the layout's tags, the true robot path and the tag pipeline's
/// estimate, the truth notes and the detected ones (placed with the true robot pose, so only the detection's
/// error shows); `others` (other cameras of the same run) add their estimates as dots. `layout` may be null
/// (no tags drawn).
[[nodiscard]] Status writeTopDownPng(const ScoreInput& input, std::span<const ScoreInput> others,
                                     const geo::FieldLayout* layout, const std::string& path);

/// The whole score document (docs/RESULTS.md, "fovea score").
[[nodiscard]] Json scoreAll(const Results& results, const hal::Truth& truth, const ScoreOptions& options,
                            const std::string& results_name, const std::string& truth_name);

/// Prints the score as a table.
void printScore(const Json& score, std::FILE* out);

}  // namespace fovea::fw::score
