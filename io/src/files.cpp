#include "armada/io/files.hpp"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <unistd.h>

#include "armada/io/scenario.hpp"

namespace armada::io {

namespace {
void write_to(const std::string& path, const std::string& text, std::ios::openmode mode) {
  std::ofstream out(path, mode | std::ios::binary);
  if (!out) throw std::runtime_error(path + ": cannot write: " + std::strerror(errno));
  out << text;
  out.flush();  // a full disk shows at the flush, not at <<
  if (!out) throw std::runtime_error(path + ": write failed: " + std::strerror(errno));
  out.close();
  if (!out) throw std::runtime_error(path + ": write failed on close: " + std::strerror(errno));
}
}  // namespace

void write_text_file(const std::string& path, const std::string& text) { write_to(path, text, std::ios::trunc); }
void append_text_file(const std::string& path, const std::string& text) { write_to(path, text, std::ios::app); }

std::optional<std::string> read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void ensure_directory(const std::string& dir) {
  // An output directory that cannot be made or written is the caller's input to fix (exit 2),
  // found before the run, not a failure of the run.
  if (dir.empty()) throw ScenarioError("the output directory is empty: give a directory, e.g. --out out");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw ScenarioError(dir + ": cannot create directory: " + ec.message());
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    throw ScenarioError(dir + ": directory not writable: " + std::strerror(errno));
  }
}

void check_output_file(const std::string& path, const std::string& option) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (path.empty()) throw ScenarioError(option + " is empty: give a file name");
  if (path.back() == '/' || fs::is_directory(path, ec)) throw ScenarioError(option + " " + path + " is a directory: give a file name");
  const fs::path parent = fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path();
  if (!fs::is_directory(parent, ec)) throw ScenarioError(option + " " + path + ": directory " + parent.string() + " does not exist");
  if (::access(parent.c_str(), W_OK | X_OK) != 0) {
    throw ScenarioError(option + " " + path + ": directory " + parent.string() + " is not writable: " + std::strerror(errno));
  }
}

void keep_scenario_copy(const std::string& out_dir, const std::string& scenario_path, const std::string& text,
                        bool changed) {
  const std::string kept = out_dir + "/scenario.txtpb";
  std::error_code ec;
  if (std::filesystem::exists(kept, ec) && std::filesystem::equivalent(kept, scenario_path, ec)) {
    if (!changed) return;  // it is the scenario this run ran
    throw ScenarioError("--out " + out_dir + " holds the scenario file itself, which this run would overwrite with the "
                        "scenario as changed by its options: give another --out");
  }
  write_text_file(kept, text);
}

void clear_earlier_outputs(const std::string& out_dir) {
  std::error_code ignored;
  // plant.journal: a plant started again must not resume an earlier run from it.
  for (const char* name : {"summary.json", "record.mcap", "record.mcap.partial", "plant.journal"}) {
    std::filesystem::remove(out_dir + "/" + name, ignored);
  }
  // Only a directory armada report made: a user's own report/ is left alone.
  if (std::filesystem::exists(out_dir + "/report/report.html", ignored)) std::filesystem::remove_all(out_dir + "/report", ignored);
}

}  // namespace armada::io
