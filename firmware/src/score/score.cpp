// The scoring framework: reading results.jsonl, matching frames to truth by `frame`, running every scorer.
#include "score/score.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace fovea::fw::score {

Json summaryStats(std::vector<double> values) {
  if (values.empty()) return {{"median", nullptr}, {"mean", nullptr}, {"p95", nullptr}, {"max", nullptr}, {"n", 0}};
  std::sort(values.begin(), values.end());
  double sum = 0;
  for (double v : values) sum += v;
  const std::size_t n = values.size();
  return {{"median", n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2])},
          {"mean", sum / static_cast<double>(n)},
          {"p95", values[std::min(n - 1, static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(n))) - 1)]},
          {"max", values.back()},
          {"n", n}};
}

bool readPose(const Json& j, geo::Pose3d& out) {
  if (!j.is_object() || !j.contains("t") || !j.contains("q")) return false;
  const Json& t = j["t"];
  const Json& q = j["q"];
  if (!t.is_array() || t.size() != 3 || !q.is_array() || q.size() != 4) return false;
  for (const auto& v : t) {
    if (!v.is_number()) return false;
  }
  for (const auto& v : q) {
    if (!v.is_number()) return false;
  }
  const double w = q[0].get<double>(), x = q[1].get<double>(), y = q[2].get<double>(), z = q[3].get<double>();
  if (!(std::sqrt(w * w + x * x + y * y + z * z) > 1e-9)) return false;
  out = geo::Pose3d::fromQuaternion(w, x, y, z, geo::Vec3<double>(t[0].get<double>(), t[1].get<double>(), t[2].get<double>()));
  return true;
}

Expected<Results> parseResults(std::string_view text, std::string_view origin) {
  Results results;
  int line_number = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_number;
    if (line.find_first_not_of(" \t\r") == std::string_view::npos) continue;
    Json j = Json::parse(line.begin(), line.end(), nullptr, false);
    if (j.is_discarded() || !j.is_object()) {
      return std::unexpected(makeError(Errc::kBadInput, "results: a line is not a JSON object", "%.*s:%d",
                                       static_cast<int>(origin.size()), origin.data(), line_number));
    }
    const std::string type = j.contains("type") && j["type"].is_string() ? j["type"].get<std::string>() : "";
    if (type == "header") {
      results.header = std::move(j);
    } else if (type == "skip") {
      ++results.skips;
    } else if (j.contains("frame")) {
      if (!j["frame"].is_number_integer()) {
        return std::unexpected(makeError(Errc::kBadInput, "results: frame must be an integer", "%.*s:%d",
                                         static_cast<int>(origin.size()), origin.data(), line_number));
      }
      results.frames.push_back(std::move(j));
    }
  }
  return results;
}

Expected<Results> readResults(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot open file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  std::ostringstream text;
  text << in.rdbuf();
  return parseResults(text.str(), path);
}

ScoreInput matchFrames(const Results& results, const hal::Truth& truth, const ScoreOptions& options,
                       int* results_only) {
  ScoreInput input;
  input.truth = &truth;
  input.header = results.header.is_null() ? nullptr : &results.header;
  input.options = options;
  int unmatched = 0;
  for (const auto& f : results.frames) {
    const hal::FrameTruth* t = truth.find(f["frame"].get<std::int64_t>());
    if (t == nullptr) {
      ++unmatched;
      continue;
    }
    input.frames.push_back({&f, t});
  }
  std::sort(input.frames.begin(), input.frames.end(),
            [](const MatchedFrame& a, const MatchedFrame& b) { return a.truth->frame < b.truth->frame; });
  if (results_only != nullptr) *results_only = unmatched;
  return input;
}

Json scoreAll(const Results& results, const hal::Truth& truth, const ScoreOptions& options,
              const std::string& results_name, const std::string& truth_name) {
  int results_only = 0;
  const ScoreInput input = matchFrames(results, truth, options, &results_only);
  const std::size_t matched = input.frames.size();
  Json doc = {{"type", "score"},
              {"schema", "fovea-score"},
              {"version", 1},
              {"results", results_name},
              {"truth", truth_name},
              {"frames",
               {{"results", results.frames.size()},
                {"truth", truth.frames.size()},
                {"matched", matched},
                {"results_only", results_only},
                {"truth_only", static_cast<std::int64_t>(truth.frames.size()) - static_cast<std::int64_t>(matched)},
                {"skipped_in_results", results.skips}}}};
  struct Entry {
    const char* name;
    Scorer scorer;
  };
  const Entry scorers[] = {{"tags", &scoreTags}, {"notes", &scoreNotes}, {"sfm", &scoreSfm}};
  Json pipelines = Json::object();
  Json not_scored = Json::array();
  for (const auto& entry : scorers) {
    PipelineScore s;
    if (matched == 0) {
      s.reason = "no results frame matches a truth frame";
    } else {
      s = entry.scorer(input);
    }
    Json p = {{"scored", s.scored}};
    if (s.scored) {
      p["metrics"] = s.metrics;
    } else {
      p["reason"] = s.reason;
      not_scored.push_back(std::string(entry.name) + ": " + s.reason);
    }
    if (!s.not_scored.empty()) p["not_scored"] = s.not_scored;
    for (const auto& part : s.not_scored) not_scored.push_back(std::string(entry.name) + ": " + part);
    pipelines[entry.name] = p;
  }
  doc["pipelines"] = pipelines;
  doc["not_scored"] = not_scored;
  return doc;
}

namespace {

void printMetrics(const Json& j, const std::string& prefix, std::FILE* out) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it->is_object()) {
      printMetrics(*it, prefix + it.key() + ".", out);
    } else if (it->is_number_float()) {
      std::fprintf(out, "  %-52s %.4f\n", (prefix + it.key()).c_str(), it->get<double>());
    } else {
      std::fprintf(out, "  %-52s %s\n", (prefix + it.key()).c_str(), it->dump().c_str());
    }
  }
}

}  // namespace

void printScore(const Json& score, std::FILE* out) {
  const Json& frames = score["frames"];
  std::fprintf(out, "fovea score: %s vs %s: %lld result frames, %lld truth frames, %lld matched\n",
               score["results"].get<std::string>().c_str(), score["truth"].get<std::string>().c_str(),
               frames["results"].get<long long>(), frames["truth"].get<long long>(), frames["matched"].get<long long>());
  for (auto it = score["pipelines"].begin(); it != score["pipelines"].end(); ++it) {
    if ((*it)["scored"].get<bool>()) {
      std::fprintf(out, "%s:\n", it.key().c_str());
      printMetrics((*it)["metrics"], "", out);
    }
  }
  if (!score["not_scored"].empty()) {
    std::fprintf(out, "not scored:\n");
    for (const auto& reason : score["not_scored"]) std::fprintf(out, "  %s\n", reason.get<std::string>().c_str());
  }
}

}  // namespace fovea::fw::score
