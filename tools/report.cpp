// armada report RUN_DIR | SWEEP_DIR: the paper's figures for a run (or a sweep's heatmaps) and
// one self-contained report.html. The model's side (energies, the lemma curves, the desired
// shape) is computed here, in io/report; tools/report/armada_report.py draws with matplotlib.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>

#include "armada/io/report.hpp"
#include "armada/runtime/launch/child_process.hpp"
#include "tools/commands.hpp"

namespace armada::tools {
namespace {

// The interpreter that has matplotlib: Debian's (python3-matplotlib) unless ARMADA_PYTHON names
// another, since a python3 earlier on PATH (pyenv, a venv) may lack it.
std::string python() {
  if (const char* p = std::getenv("ARMADA_PYTHON"); p != nullptr && *p != '\0') return p;
  return "/usr/bin/python3";
}

// The renderer beside the binary (the build copies it there), or ARMADA_REPORT_SCRIPT.
std::string renderer() {
  if (const char* p = std::getenv("ARMADA_REPORT_SCRIPT"); p != nullptr && *p != '\0') return p;
  return runtime::executable_dir() + "/armada_report.py";
}

}  // namespace

CLI::App* add_report_command(CLI::App& app, ReportOptions& o) {
  CLI::App* report = app.add_subcommand(
      "report", "Draw a run's figures (paper Figs. 2-6: paths, distance errors, joints, lemma, energy, links) or a "
                "sweep's heatmaps, as PNG and SVG, with one self-contained report.html");
  report->add_option("dir", o.dir, "Directory of a run (armada sim / run --out) or of a sweep (armada sweep --out)")
      ->required();
  report->add_option("--out", o.out_dir, "Where to write the figures (default: DIR/report)")
      ->check(CLI::Validator([](const std::string& dir) { return dir.empty() ? std::string("the output directory is empty: give a directory, or leave --out out for DIR/report") : std::string(); }, "DIR"));
  report->add_flag("--quiet", o.quiet, "Print nothing on success");
  return report;
}

int render_report(const ReportOptions& o) {
  if (!std::filesystem::is_directory(o.dir)) throw BadInput("armada report: " + o.dir + ": not a directory");
  const std::string out = o.out_dir.empty() ? o.dir + "/report" : o.out_dir;
  const bool sweep = io::is_sweep_directory(o.dir);
  const std::string data = sweep ? io::prepare_sweep_report(o.dir, out) : io::prepare_run_report(o.dir, out);
  const std::string script = renderer();
  if (!std::filesystem::exists(script)) {
    std::fprintf(stderr, "armada report: error: the renderer %s is missing (build armada again)\n", script.c_str());
    return kExitRuntime;
  }
  runtime::ChildSpec child;
  child.binary = python();
  child.args = {script, sweep ? "sweep" : "run", data, out};
  const int code = runtime::run_child_to_end(child);
  if (code == 127 && !std::filesystem::exists(child.binary)) {
    std::fprintf(stderr, "armada report: error: %s not found (install python3-matplotlib: deploy/setup.sh)\n",
                 child.binary.c_str());
    return kExitRuntime;
  }
  if (code != 0) return code == kExitBadInput ? kExitBadInput : kExitRuntime;  // the renderer said why
  if (!o.quiet) std::printf("armada report: wrote %s/%s and its figures\n", out.c_str(), sweep ? "sweep.html" : "report.html");
  return kExitOk;
}

}  // namespace armada::tools
