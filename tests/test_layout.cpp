// The tree's layout as the docs state it: which folder may include which (runtime/README.md and
// each room's README), the headers that must not pull in DDS, no include cycle between a file
// pair and another, and docs/architecture.md naming only files that exist.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
const fs::path kRoot = ARMADA_SOURCE_DIR;

std::string read(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Every `#include "armada/..."` of a file, as written ("armada/runtime/shared/qos.hpp").
std::vector<std::string> armada_includes(const fs::path& file) {
  static const std::regex include(R"re(#include\s+"(armada/[^"]+)")re");
  const std::string text = read(file);
  std::vector<std::string> out;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), include); it != std::sregex_iterator(); ++it) {
    out.push_back((*it)[1]);
  }
  return out;
}

// Where an included header is in the tree (nothing for a generated one).
std::optional<fs::path> header_file(const std::string& include) {
  for (const char* area : {"core", "io", "runtime", "dds"}) {
    if (include.starts_with(std::string("armada/") + area + "/")) return kRoot / area / "include" / include;
  }
  return std::nullopt;
}

// The area an include belongs to: "core", "io", "dds", or "runtime/<room>".
std::string area_of(const std::string& include) {
  const std::string rest = include.substr(std::string("armada/").size());
  const std::string first = rest.substr(0, rest.find('/'));
  if (first != "runtime") return first;
  const std::string room = rest.substr(first.size() + 1);
  return "runtime/" + room.substr(0, room.find('/'));
}

std::vector<fs::path> sources_under(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.path().extension() == ".cpp" || entry.path().extension() == ".hpp") out.push_back(entry.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The rooms of runtime/ and what each README's first line allows.
std::map<std::string, std::set<std::string>> room_rules() {
  std::map<std::string, std::set<std::string>> rules;
  for (const auto& entry : fs::directory_iterator(kRoot / "runtime/include/armada/runtime")) {
    if (!entry.is_directory()) continue;
    std::istringstream first_line(read(entry.path() / "README.md").substr(0, read(entry.path() / "README.md").find('\n')));
    std::string word;
    first_line >> word;
    if (word != "May") continue;  // no rule: refused below
    first_line >> word;           // "include:"
    std::set<std::string>& allowed = rules[entry.path().filename().string()];
    while (first_line >> word) allowed.insert(word.back() == ',' ? word.substr(0, word.size() - 1) : word);
  }
  return rules;
}

TEST(Layout, EachRuntimeRoomSaysWhatItMayIncludeAndIncludesNothingElse) {
  const auto rules = room_rules();
  std::set<std::string> rooms;
  for (const auto& entry : fs::directory_iterator(kRoot / "runtime/include/armada/runtime")) {
    if (entry.is_directory()) rooms.insert(entry.path().filename().string());
  }
  ASSERT_EQ(rooms, (std::set<std::string>{"agent", "launch", "observe", "plant", "shared"}));  // runtime/README.md's
  for (const std::string& room : rooms) {
    ASSERT_TRUE(rules.contains(room)) << "runtime/include/armada/runtime/" << room << "/README.md: no \"May include:\" line";
    for (const fs::path& dir : {kRoot / "runtime/include/armada/runtime" / room, kRoot / "runtime/src" / room}) {
      for (const fs::path& file : sources_under(dir)) {
        for (const std::string& include : armada_includes(file)) {
          EXPECT_TRUE(rules.at(room).contains(area_of(include)))
              << fs::relative(file, kRoot).string() << " includes " << include << ", which room " << room << " may not";
        }
      }
    }
  }
  // runtime/src holds no file outside a room.
  for (const auto& entry : fs::directory_iterator(kRoot / "runtime/src")) EXPECT_TRUE(entry.is_directory()) << entry.path();
}

TEST(Layout, TheLowerLayersIncludeNothingAboveThem) {
  const std::map<std::string, std::set<std::string>> allowed = {
      {"core", {"core"}}, {"io", {"core", "io"}}, {"dds", {"dds"}}};
  for (const auto& [layer, may] : allowed) {
    for (const fs::path& file : sources_under(kRoot / layer)) {
      for (const std::string& include : armada_includes(file)) {
        EXPECT_TRUE(may.contains(area_of(include))) << fs::relative(file, kRoot).string() << " includes " << include;
      }
    }
  }
}

// The transitive includes of a header, within the tree.
std::set<fs::path> reach_of(const fs::path& header) {
  std::set<fs::path> seen;
  std::function<void(const fs::path&)> visit = [&](const fs::path& file) {
    if (!seen.insert(file).second) return;
    for (const std::string& include : armada_includes(file)) {
      if (const auto next = header_file(include); next && fs::exists(*next)) visit(*next);
    }
  };
  visit(header);
  return seen;
}

// These are tested without DDS and read by DDS-free code: none may pull Cyclone's API in (the
// generated message types, "armada.h", are plain structs and allowed).
TEST(Layout, TheDdsFreeHeadersPullInNoDds) {
  const fs::path runtime = kRoot / "runtime/include/armada/runtime";
  for (const fs::path& header : {runtime / "shared/topics.hpp", runtime / "shared/formation_book.hpp",
                                 runtime / "shared/peers.hpp", runtime / "shared/adapters.hpp",
                                 runtime / "shared/options.hpp", runtime / "shared/plant_life.hpp",
                                 runtime / "agent/agent_step.hpp", runtime / "observe/view_state.hpp"}) {
    ASSERT_TRUE(fs::exists(header)) << header;
    for (const fs::path& file : reach_of(header)) {
      const std::string text = read(file);
      EXPECT_EQ(text.find("armada/dds/"), std::string::npos) << fs::relative(header, kRoot).string() << " reaches "
                                                              << fs::relative(file, kRoot).string() << ", which includes DDS";
      EXPECT_EQ(text.find("<dds/"), std::string::npos) << fs::relative(file, kRoot).string();
    }
  }
}

// A pair is a header and its source (core/src/faults.cpp with core/include/armada/core/faults.hpp);
// a pair that includes a header which includes the pair's own header back is a cycle.
TEST(Layout, NoPairOfFilesIncludesItselfBackThroughAnother) {
  for (const char* area : {"core", "io", "runtime", "dds"}) {
    for (const fs::path& source : sources_under(kRoot / area / "src")) {
      const std::vector<std::string> includes = armada_includes(source);
      if (includes.empty()) continue;
      const std::optional<fs::path> own = header_file(includes.front());  // a source includes its own header first
      if (!own || own->stem() != source.stem()) continue;
      for (const std::string& include : includes) {
        const std::optional<fs::path> other = header_file(include);
        if (!other || *other == *own || !fs::exists(*other)) continue;
        EXPECT_FALSE(reach_of(*other).contains(*own))
            << fs::relative(source, kRoot).string() << " includes " << include << ", which includes "
            << fs::relative(*own, kRoot).string() << " back";
      }
    }
  }
}

// Every file docs/architecture.md names in backticks exists: a header as the code includes it
// (`runtime/shared/options.hpp`, `core/plant_core.hpp`), any other file from the top.
TEST(Docs, ArchitectureNamesOnlyFilesThatExist) {
  const std::string text = read(kRoot / "docs/architecture.md");
  ASSERT_FALSE(text.empty());
  static const std::regex quoted("`([^`\\s]+)`");
  static const std::regex file_like(R"(^[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)+$)");
  int named = 0;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), quoted); it != std::sregex_iterator(); ++it) {
    std::string name = (*it)[1];
    if (const auto paren = name.find('('); paren != std::string::npos) continue;  // code, not a file
    if (!std::regex_match(name, file_like) || name.starts_with("OUT/") || name.starts_with("DIR/")) continue;
    const fs::path path(name);
    const std::string ext = path.extension().string();
    if (ext.empty() && !fs::is_directory(kRoot / path)) continue;  // a word with a slash ("sim/lockstep")
    ++named;
    const std::string top = name.substr(0, name.find('/'));
    const bool as_included = ext == ".hpp" && header_file("armada/" + name) && fs::exists(*header_file("armada/" + name));
    EXPECT_TRUE(fs::exists(kRoot / path) || as_included) << "docs/architecture.md names `" << name << "`, which is gone";
    (void)top;
  }
  EXPECT_GT(named, 40);  // the page names the files of every piece; far fewer means the parse broke
}

}  // namespace
