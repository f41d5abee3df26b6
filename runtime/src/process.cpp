#include "armada/runtime/process.hpp"

#include <cerrno>
#include <cstring>
#include <elf.h>
#include <link.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <cstdio>
#include <cstdlib>
#include <optional>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "armada/dds/dds.hpp"
#include "armada/runtime/realtime.hpp"

namespace armada::runtime {

CLI::Validator cpu_list_check() {
  return CLI::Validator(
      [](const std::string& text) {
        try {
          (void)parse_cpu_list(text);
          return std::string();
        } catch (const std::invalid_argument& e) {
          return std::string(e.what());
        }
      },
      "CPU LIST");
}

void add_common_options(CLI::App& app, CommonOptions& options) {
  app.add_option("scenario", options.scenario_path, "Scenario file (protobuf text format)")->required();
  options::kDomain.add_to(app, options.domain_id);
  options::kMode.add_to(app, options.mode_name);
  options::kStartTimeout.add_to(app, options.start_timeout_s);
  options::kRtPriority.add_to(app, options.rt_priority);
  app.add_option("--cpu-affinity", options.cpu_affinity, "CPUs this process may run on, e.g. 1 or 0-1 (default: any)")
      ->check(cpu_list_check());
  app.add_option("--log-level", options.log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
}

bool takes_the_loop_priority(const ProcessInfo& info, Mode mode) {
  return info.in_the_loop || (info.keeps_up_in_lockstep && mode == Mode::kLockstep);
}

int effective_rt_priority(const CommonOptions& options) {
  if (options.rt_priority >= 0) return options.rt_priority;
  return options.mode() == Mode::kRealtime ? kDefaultRealtimePriority : kDefaultLockstepPriority;
}

void apply_scheduling(const CommonOptions& options, bool lock_memory) {
  SchedulingRequest request;
  request.priority = effective_rt_priority(options);
  request.lock_memory = lock_memory;
  if (!options.cpu_affinity.empty()) request.cpus = parse_cpu_list(options.cpu_affinity);
  const SchedulingResult result = apply_scheduling(request);
  if (!result.problem.empty()) {
    spdlog::warn("{}", result.problem);
  } else if (result.fifo || result.pinned) {
    spdlog::info("scheduling: {}{}", result.describe(),
                 result.fifo ? fmt::format(" (priority {})", request.priority) : std::string());
  }
}

void setup_logging(const std::string& name, const std::string& level) {
  auto logger = spdlog::stderr_color_mt(name);
  logger->set_pattern("[%H:%M:%S.%e] [%n] %^%l%$: %v");
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

namespace {

// The value as a finite double, or the reason it is not one.
std::optional<std::string> not_finite(const std::string& value, double* out) {
  // strtod (and CLI11 after it) reads "0x10" as 16: a slip, not what a person writes for a number.
  if (value.find_first_of("xX") != std::string::npos) return value + " is not a decimal number";
  char* end = nullptr;
  *out = std::strtod(value.c_str(), &end);
  if (end == value.c_str() || *end != '\0') return value + " is not a number";
  if (!std::isfinite(*out)) return value + " is not a finite number";
  return std::nullopt;
}

CLI::Validator bounded(const std::string& description, std::function<bool(double)> ok, std::string bound) {
  return CLI::Validator(
      [ok = std::move(ok), bound = std::move(bound)](std::string& value) -> std::string {
        double x = 0.0;
        if (auto problem = not_finite(value, &x)) return *problem;
        return ok(x) ? std::string() : value + " is not " + bound;
      },
      description);
}

}  // namespace

CLI::Validator whole_number_at_least(std::uint64_t low) {
  return CLI::Validator(
      [low](std::string& value) -> std::string {
        if (value.empty()) return "an empty value is not a whole number";
        if (value.front() == '-') return value + " is not >= " + std::to_string(low);
        std::uint64_t x = 0;
        const auto [end, error] = std::from_chars(value.data(), value.data() + value.size(), x);
        if (error == std::errc::result_out_of_range) {
          return value + " is larger than " + std::to_string(std::numeric_limits<std::uint64_t>::max());
        }
        if (value.empty() || error != std::errc() || end != value.data() + value.size()) {
          return value + " is not a whole number";
        }
        // CLI11 reads a leading 0 as octal ("010" is 8): refused, not taken as another number.
        if (value.size() > 1 && value.front() == '0') return value + " has a leading zero: write it without";
        return x >= low ? std::string() : value + " is not >= " + std::to_string(low);
      },
      "INTEGER >= " + std::to_string(low));
}

CLI::Validator number_at_least(double low) {
  return bounded(fmt::format("NUMBER >= {:g}", low), [low](double x) { return x >= low; }, fmt::format(">= {:g}", low));
}

CLI::Validator number_above(double low) {
  return bounded(fmt::format("NUMBER > {:g}", low), [low](double x) { return x > low; }, fmt::format("> {:g}", low));
}

CLI::Validator number_above_at_most(double low, double high) {
  return bounded(fmt::format("NUMBER in ({:g}, {:g}]", low, high), [low, high](double x) { return x > low && x <= high; },
                 fmt::format("in ({:g}, {:g}]", low, high));
}

CLI::Validator number_in(double low, double high) {
  return bounded(fmt::format("NUMBER in [{:g}, {:g}]", low, high), [low, high](double x) { return x >= low && x <= high; },
                 fmt::format("in [{:g}, {:g}]", low, high));
}

std::optional<std::string> non_finite_option(const CLI::App& app) {
  for (const CLI::Option* option : app.get_options()) {
    for (const std::string& value : option->results()) {
      // What CLI11 would turn into a double: "nan", "inf", "-infinity", "1e400" (overflows).
      char* end = nullptr;
      const double x = std::strtod(value.c_str(), &end);
      const bool numeric = end != value.c_str() && *end == '\0';
      if (numeric && !std::isfinite(x)) {
        return option->get_name() + " " + value + ": not a finite number";
      }
      // strtod and CLI11 read "0x10" as 16; in a number option (not a file name) it is a slip.
      const std::string type = option->get_type_name();
      const bool number_option = type.find("FLOAT") != std::string::npos || type.find("INT") != std::string::npos;
      if (numeric && number_option && value.find_first_of("xX") != std::string::npos) {
        return option->get_name() + " " + value + ": not a decimal number";
      }
      // An integer option reads "010" as octal 8 (CLI11 converts with base 0).
      const bool integer_option = type.find("INT") != std::string::npos;
      const std::size_t digits = value.find_first_not_of("+-");
      if (numeric && integer_option && digits != std::string::npos && value.size() > digits + 1 && value[digits] == '0') {
        return option->get_name() + " " + value + ": has a leading zero (read as octal): write it without";
      }
    }
  }
  for (const CLI::App* sub : app.get_subcommands()) {
    if (auto problem = non_finite_option(*sub)) return problem;
  }
  return std::nullopt;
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
  add_common_options(app, common);
  if (add_options) add_options(app);
  return run_process(app, argc, argv, info.program, [&] {
    setup_logging(info.log_name(), common.log_level);
    if (!takes_the_loop_priority(info, common.mode()) && common.rt_priority < 0) common.rt_priority = 0;
    apply_scheduling(common, info.in_the_loop);
    return body(common, shutdown);
  });
}

}  // namespace armada::runtime
