// The "note" FramePipeline: wraps note::NoteDetector for replay and the daemon, with --set note.<key>=<value> options.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string_view>
#include <utility>
#include <vector>

#include "fovea/algo/note/note_detector.hpp"
#include "fovea/fw/pipeline.hpp"

namespace fovea::fw {

/// Applies `key=value` options (keys without the "note." prefix) on top of `config`. kInvalidConfig naming the key
/// and the expected form for an unknown key or a malformed value; the result is then checked by note::validate.
[[nodiscard]] Status applyNoteOptions(const std::vector<std::pair<std::string, std::string>>& options,
                                      note::Config& config);

/// The result object of one frame (docs/RESULTS.md, section notes).
void noteResultJson(const note::NoteResult& result, nlohmann::json& out);

/// This frame's notes into the NT4 publisher's record: those with a floor position (robot frame, x forward,
/// y left), best first, and note_count; the unused entries are zeroed. Allocates nothing.
void notePublished(const note::NoteResult& result, nt4::CameraSnapshot& out);

/// The note config as JSON (the results header's echo).
void noteConfigJson(const note::Config& config, nlohmann::json& out);

/// The factory registered as "note".
[[nodiscard]] Expected<std::unique_ptr<FramePipeline>> makeNotePipeline(const PipelineSetup& setup);

}  // namespace fovea::fw
