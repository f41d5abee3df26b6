#include "armada/runtime/shared/process.hpp"

#include <cerrno>
#include <cstring>
#include <elf.h>
#include <link.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "armada/dds/dds.hpp"
#include "armada/runtime/shared/checks.hpp"
#include "armada/runtime/shared/realtime.hpp"

namespace armada::runtime {

void add_common_options(CLI::App& app, CommonOptions& options, options::Process who, const std::string& program) {
  app.add_option("scenario", options.scenario_path, "Scenario file (protobuf text format)")->required();
  const std::vector<const CLI::Option*> refused = options::add_to(app, options.shared, who);
  app.add_option("--log-level", options.log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  // An option of the other mode would do nothing: refused as armada run refuses it, while
  // parsing (before the process takes its scheduling and says so).
  app.parse_complete_callback([&options, refused, program] {
    options::refuse_given(refused, program);
    if (const auto wrong = options::wrong_mode_option(options.shared)) throw CLI::ValidationError(wrong->name, wrong->why);
  });
}

bool takes_the_loop_priority(const ProcessInfo& info, Mode mode) {
  return info.in_the_loop || (info.keeps_up_in_lockstep && mode == Mode::kLockstep);
}

int effective_rt_priority(const CommonOptions& options) {
  if (options.rt_priority() >= 0) return options.rt_priority();
  return options.mode() == Mode::kRealtime ? kDefaultRealtimePriority : kDefaultLockstepPriority;
}

std::string apply_scheduling(const CommonOptions& options, bool lock_memory) {
  SchedulingRequest request;
  request.priority = effective_rt_priority(options);
  request.lock_memory = lock_memory;
  if (const std::string cpus = options.cpu_affinity(); !cpus.empty()) request.cpus = parse_cpu_list(cpus);
  const SchedulingResult result = apply_scheduling(request);
  if (!result.problem.empty()) {
    spdlog::warn("{}", result.problem);
  } else if (result.fifo || result.pinned) {
    spdlog::info("scheduling: {}{}", result.describe(),
                 result.fifo ? fmt::format(" (priority {})", request.priority) : std::string());
  }
  return result.dds_overlay;
}

void setup_logging(const std::string& name, const std::string& level) {
  auto logger = spdlog::stderr_color_mt(name);
  logger->set_pattern("[%H:%M:%S.%e] [%n] %^%l%$: %v");
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

int run_process(CLI::App& app, int argc, char** argv, const std::string& name_for_errors,
                const std::function<int()>& body) {
  // Asked by armada run --hosts of every binary on every host: the same build answers the same.
  if (argc == 2 && std::strcmp(argv[1], "--build-id") == 0) {
    const std::string id = build_id();
    if (id.empty()) {
      std::fprintf(stderr, "%s: error: built without a GNU build id (link with -Wl,--build-id)\n", name_for_errors.c_str());
      return kExitRuntime;
    }
    std::printf("%s\n", id.c_str());
    return std::fflush(stdout) == 0 ? kExitOk : kExitRuntime;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help prints the help (exit 0); a mistake is one line, as every other bad input.
    if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e) == 0 ? kExitOk : kExitBadInput;
    std::fprintf(stderr, "%s: error: %s (--help lists the options)\n", name_for_errors.c_str(), e.what());
    return kExitBadInput;
  }
  // Ranges and "positive" checks let NaN through (every comparison with it is false), and an
  // infinite duration or delay would run forever or mean "never": refused for every option.
  if (const auto problem = non_finite_option(app)) {
    std::fprintf(stderr, "%s: error: %s\n", name_for_errors.c_str(), problem->c_str());
    return kExitBadInput;
  }
  try {
    const int code = body();
    // Every command's standard output is checked: a report into a full disk or a closed pipe
    // is a failure, not an exit 0 with nothing said.
    if (std::fflush(stdout) != 0 || std::ferror(stdout) != 0) {
      std::fprintf(stderr, "%s: error: cannot write to standard output: %s\n", name_for_errors.c_str(),
                   std::strerror(errno != 0 ? errno : EIO));
      return kExitRuntime;
    }
    return code;
  } catch (const BadInput& e) {
    std::fprintf(stderr, "%s: error: %s\n", name_for_errors.c_str(), e.what());
    return kExitBadInput;
  } catch (const dds::DdsError& e) {
    std::fprintf(stderr, "%s: error: DDS: %s\n", name_for_errors.c_str(), e.what());
    return kExitRuntime;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", name_for_errors.c_str(), e.what());
    return kExitRuntime;
  }
}

std::string build_id() {
  std::string id;
  // The running executable's PT_NOTE segments, as loaded: NT_GNU_BUILD_ID, the linker's hash of
  // the output (no file is read, so this is the very program that runs).
  ::dl_iterate_phdr(
      [](dl_phdr_info* info, std::size_t, void* out) -> int {
        for (int i = 0; i < info->dlpi_phnum; ++i) {
          const ElfW(Phdr)& ph = info->dlpi_phdr[i];
          if (ph.p_type != PT_NOTE) continue;
          const auto* at = reinterpret_cast<const unsigned char*>(info->dlpi_addr + ph.p_vaddr);
          const unsigned char* end = at + ph.p_memsz;
          while (at + sizeof(ElfW(Nhdr)) <= end) {
            ElfW(Nhdr) note;
            std::memcpy(&note, at, sizeof note);
            const unsigned char* name = at + sizeof note;
            const unsigned char* desc = name + ((note.n_namesz + 3u) & ~3u);
            if (note.n_type == NT_GNU_BUILD_ID && note.n_namesz == 4 && std::memcmp(name, "GNU", 4) == 0 &&
                desc + note.n_descsz <= end) {
              auto& hex = *static_cast<std::string*>(out);
              for (unsigned k = 0; k < note.n_descsz; ++k) {
                char byte[3];
                std::snprintf(byte, sizeof byte, "%02x", desc[k]);
                hex += byte;
              }
              return 1;
            }
            at = desc + ((note.n_descsz + 3u) & ~3u);
          }
        }
        return 1;  // the first object is the executable: stop whether it had one or not
      },
      &id);
  return id;
}

int process_main(int argc, char** argv, const ProcessInfo& info, const std::function<void(CLI::App&)>& add_options,
                 const std::function<int(const CommonOptions&, dds::ShutdownSignal&)>& body) {
  dds::ShutdownSignal shutdown;
  CLI::App app{info.about};
  CommonOptions common;
  add_common_options(app, common, info.role, info.program);
  if (add_options) add_options(app);
  return run_process(app, argc, argv, info.program, [&] {
    setup_logging(info.log_name(), common.log_level);
    if (!takes_the_loop_priority(info, common.mode()) && common.rt_priority() < 0) common.shared.rt_priority = 0;
    common.dds_overlay = apply_scheduling(common, info.in_the_loop);
    return body(common, shutdown);
  });
}

}  // namespace armada::runtime
