#include "armada/runtime/launch/link_reports.hpp"

#include <cstdio>

#include <google/protobuf/util/json_util.h>

#include "armada/io/files.hpp"

namespace armada::runtime {

void merge_link_reports(record::RunSummary& summary, const core::SystemSpec& spec, const std::string& dir) {
  google::protobuf::RepeatedPtrField<record::LinkSummary> merged;
  std::uint64_t dropped_terms = 0;
  for (const core::ArmSpec& arm : spec.arms) {
    const std::string path = dir + "/agent-" + std::to_string(arm.id) + ".json";
    const std::optional<std::string> text = io::read_text_file(path);
    record::LinkReport report;
    if (!text || !google::protobuf::util::JsonStringToMessage(*text, &report).ok()) {
      std::fprintf(stderr, "armada run: warning: no link records from agent %u (%s)\n", arm.id, path.c_str());
      continue;
    }
    for (const auto& l : report.links()) *merged.Add() = l;
    dropped_terms += report.edge_terms_dropped();
    for (const auto& r : report.rejections()) *summary.add_rejections() = r;
    if (report.plant_lost() > 0) {
      std::fprintf(stderr, "armada run: warning: agent %u lost the plant %llu time(s)\n", arm.id,
                   static_cast<unsigned long long>(report.plant_lost()));
    }
  }
  for (const auto& l : summary.links()) *merged.Add() = l;
  summary.mutable_links()->Swap(&merged);
  summary.set_edge_terms_dropped(dropped_terms);
}

}  // namespace armada::runtime
