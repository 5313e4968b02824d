// The table of pipelines this build has. Each pipeline adds one line (its factory lives beside it).
#include <array>

#include "fovea/fw/pipeline.hpp"

namespace fovea::fw {

// Factories, defined in <name>_pipeline.cpp. Add yours here and to kPipelines below.
Expected<std::unique_ptr<FramePipeline>> makeNotePipeline(const PipelineSetup&);
Expected<std::unique_ptr<FramePipeline>> makeSfmPipeline(const PipelineSetup&);
Expected<std::unique_ptr<FramePipeline>> makeTagPipeline(const PipelineSetup&);

namespace {

struct Entry {
  std::string_view name;
  PipelineFactory factory;
};

const std::array kPipelines = {
    Entry{"note", &makeNotePipeline},
    Entry{"sfm", &makeSfmPipeline},
    Entry{"tags", &makeTagPipeline},
};

}  // namespace

Expected<std::unique_ptr<FramePipeline>> makePipeline(std::string_view name, const PipelineSetup& setup) {
  for (const auto& entry : kPipelines) {
    if (entry.name == name) return entry.factory(setup);
  }
  return std::unexpected(makeError(Errc::kNotFound, "no such pipeline in this build", "%.*s",
                                   static_cast<int>(name.size()), name.data()));
}

std::vector<std::string_view> pipelineNames() {
  std::vector<std::string_view> names;
  for (const auto& entry : kPipelines) names.push_back(entry.name);
  return names;
}

}  // namespace fovea::fw
