#include "armada/runtime/launch/hosts_launch.hpp"

#include <algorithm>
#include <ctime>
#include <filesystem>
#include <set>
#include <sstream>

#include <unistd.h>

#include "armada/core/format.hpp"
#include "armada/io/files.hpp"

namespace armada::runtime {

namespace {

namespace fs = std::filesystem;


bool contains(const std::vector<std::string>& v, const std::string& x) { return std::find(v.begin(), v.end(), x) != v.end(); }

std::string program_of(const std::string& process) {
  if (process.rfind("agent ", 0) == 0) return "armada-agent";
  return "armada-" + process;
}

// The checks' shell text, shared by preflight and setup: each program is there, starts, and
// says which build it is (--build-id, run_process).
std::string binary_checks(const RemoteHost& host) {
  std::string script;
  for (const std::string& program : programs_for(host.processes)) {
    const std::string path = shell_quote(host.bin_dir + "/" + program);
    script += "b=" + path + "; if [ ! -e \"$b\" ]; then echo \"armada-check: missing $b\"; ";
    script += "elif [ ! -x \"$b\" ]; then echo \"armada-check: not-executable $b\"; ";
    script += "elif id=$(\"$b\" --build-id 2>&1); then echo \"armada-check: build-id " + program + " $id\"; ";
    script += "else echo \"armada-check: cannot-run $b: $(echo \"$id\" | head -n 2 | tr '\\n' ' ')\"; fi; ";
  }
  return script;
}

}  // namespace

std::string make_run_id() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  ::gmtime_r(&now, &utc);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &utc);
  return std::string(stamp) + "-" + std::to_string(::getpid());
}

std::vector<std::string> programs_for(const std::vector<std::string>& processes) {
  std::vector<std::string> programs = {"armada"};
  for (const std::string& p : processes) {
    const std::string program = program_of(p);
    if (!contains(programs, program)) programs.push_back(program);
  }
  return programs;
}

RemoteRun plan_remote_run(const io::HostsFile& hosts, const RunOptions& o, const std::string& run_id,
                          const std::vector<std::string>& local_addresses, const std::string& local_bin_dir,
                          bool copy_binaries) {
  RemoteRun run{.run_id = run_id, .hosts = {}, .local_host = {}, .max_participant_index = 0};
  int most = 0;
  for (const io::HostEntry& h : hosts.hosts) {
    RemoteHost r{.entry = &h,
                 .workdir = h.workdir_parent + "/armada-" + run_id + "-" + h.name,
                 .bin_dir = {},
                 .processes = io::processes_on(hosts, h, o.record)};
    r.bin_dir = copy_binaries ? r.workdir + "/bin" : h.bin_dir.empty() ? local_bin_dir : h.bin_dir;
    int processes = static_cast<int>(r.processes.size());
    if (contains(local_addresses, h.address)) {
      run.local_host = h.name;
      processes += 1 + (o.view ? 1 : 0);  // the launcher's participants, and the view's
    }
    most = std::max(most, processes);
    run.hosts.push_back(std::move(r));
  }
  run.max_participant_index = most + 2;
  return run;
}

std::string preflight_command(const RemoteHost& host, bool with_binaries) {
  std::string script = "echo armada-check: hello; ";
  if (with_binaries) script += binary_checks(host);
  script += "if command -v ip >/dev/null 2>&1; then ip -o -4 addr show | awk '{ print \"armada-check: addr \" $4 }'; ";
  script += "else echo armada-check: no-ip; fi";
  return shell_command({"sh", "-c", script});
}

std::optional<std::string> preflight_problem(const RemoteHost& host, const RemoteResult& result,
                                             const std::map<std::string, std::string>& local_build_ids) {
  const io::HostEntry& h = *host.entry;
  if (result.output.find("armada-check: hello") == std::string::npos || result.exit_code != 0) {
    return ssh_failure(h, result);
  }
  std::vector<std::string> addresses;
  std::map<std::string, std::string> ids;
  std::stringstream lines(result.output);
  const std::string who = "host " + h.name;
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("armada-check: ", 0) != 0) continue;
    std::stringstream words(line.substr(14));
    std::string what;
    words >> what;
    std::string rest;
    std::getline(words, rest);
    if (!rest.empty() && rest.front() == ' ') rest.erase(0, 1);
    if (what == "missing") {
      return who + ": " + rest + " is missing; install this build of armada there, set bin_dir in " + "the hosts file, or pass --copy-binaries";
    }
    if (what == "not-executable") return who + ": " + rest + " is not executable; chmod +x it, or pass --copy-binaries";
    if (what == "cannot-run") {
      return who + ": " + rest + "; install armada's runtime packages there (docs/multi-host.md: libddsc0debian libprotobuf32 libspdlog1.10 libfmt9)";
    }
    if (what == "no-ip") return who + ": has no 'ip' command to list its addresses; install iproute2 there";
    if (what == "addr") addresses.push_back(rest.substr(0, rest.find('/')));
    if (what == "build-id") {
      std::stringstream pair(rest);
      std::string program, id;
      pair >> program >> id;
      ids[program] = id;
    }
  }
  for (const std::string& program : programs_for(host.processes)) {
    const auto mine = local_build_ids.find(program);
    const auto theirs = ids.find(program);
    if (mine == local_build_ids.end() || theirs == ids.end()) continue;
    if (mine->second != theirs->second) {
      return who + ": " + host.bin_dir + "/" + program + " is another build of armada (build id " + theirs->second +
             ", here " + mine->second +
             "); copy this build there or pass --copy-binaries (the processes of one run must be one build: their DDS "
             "wire types must match)";
    }
  }
  if (!contains(addresses, h.address)) {
    std::string have;
    for (const std::string& a : addresses) have += (have.empty() ? "" : ", ") + a;
    return who + ": " + h.address + " is not one of its addresses (it has " + (have.empty() ? "none" : have) +
           "); set address in the hosts file to the one DDS should use there";
  }
  return std::nullopt;
}

std::string identity_of(const std::string& process) {
  if (process.rfind("agent ", 0) == 0) return "agent-" + process.substr(6);
  return process;
}

std::string relocate_security_fragment(const std::string& fragment, const std::string& remote_dir) {
  std::string out;
  std::size_t at = 0;
  for (;;) {
    const std::size_t uri = fragment.find(">file:", at);
    if (uri == std::string::npos) break;
    const std::size_t path_begin = uri + 6;
    const std::size_t path_end = fragment.find('<', path_begin);
    if (path_end == std::string::npos) break;
    const std::string path = fragment.substr(path_begin, path_end - path_begin);
    std::string tail;
    for (const char* part : {"/ca/", "/identities/", "/permissions/", "/governance."}) {
      if (const std::size_t k = path.rfind(part); k != std::string::npos) {
        tail = path.substr(k);
        break;
      }
    }
    out += fragment.substr(at, path_begin - at);
    out += tail.empty() ? path : remote_dir + tail;
    at = path_end;
  }
  return out + fragment.substr(at);
}

void stage_host_files(const RemoteHost& host, const StageInput& in, const std::string& stage_dir) {
  fs::remove_all(stage_dir);
  fs::create_directories(stage_dir);
  io::write_text_file(stage_dir + "/scenario.txtpb", in.scenario_text);
  io::write_text_file(stage_dir + "/cyclonedds.xml", in.profile);
  if (!in.security_dir.empty()) {
    const std::string sec = stage_dir + "/security";
    for (const char* d : {"/ca", "/identities", "/permissions"}) fs::create_directories(sec + d);
    // What every secured process needs to check the others; never the CAs' keys.
    for (const char* f : {"ca/identity_ca.pem", "ca/permissions_ca.pem", "governance.p7s"}) {
      fs::copy_file(in.security_dir + "/" + f, sec + "/" + f, fs::copy_options::overwrite_existing);
    }
    for (const std::string& process : host.processes) {
      const std::string id = identity_of(process);
      for (const std::string& f : std::vector<std::string>{"identities/" + id + ".pem", "identities/" + id + ".key", "permissions/" + id + ".p7s"}) {
        const std::string from = in.security_dir + "/" + f;
        if (!fs::exists(from)) {
          throw BadInput("--security " + in.security_dir + ": no " + f + " for " + process +
                         " (create the credentials with deploy/security-init.sh)");
        }
        fs::copy_file(from, sec + "/" + f, fs::copy_options::overwrite_existing);
      }
      fs::permissions(sec + "/identities/" + id + ".key", fs::perms::owner_read | fs::perms::owner_write);
      const std::optional<std::string> fragment = io::read_text_file(in.security_dir + "/" + id + ".xml");
      if (!fragment) {
        throw BadInput("--security " + in.security_dir + ": no credentials for " + id + " (" + in.security_dir + "/" +
                       id + ".xml); create them with deploy/security-init.sh");
      }
      io::write_text_file(sec + "/" + id + ".xml", relocate_security_fragment(*fragment, host.workdir + "/security"));
    }
    fs::permissions(sec + "/identities", fs::perms::owner_all);
  }
  if (in.copy_binaries) {
    fs::create_directories(stage_dir + "/bin");
    for (const std::string& program : programs_for(host.processes)) {
      fs::copy_file(in.local_bin_dir + "/" + program, stage_dir + "/bin/" + program, fs::copy_options::overwrite_existing);
    }
  }
}

std::string setup_command(const RemoteHost& host) {
  const std::string wd = shell_quote(host.workdir);
  std::string script = "set -e; umask 077; mkdir -p " + wd + "; tar -C " + wd + " -xf -; mkdir -p " +
                       shell_quote(host.run_dir() + "/links") + "; set +e; echo armada-check: hello; ";
  script += binary_checks(host);
  return shell_command({"sh", "-c", script});
}

std::vector<ChildPlan> plan_remote_children(const RunOptions& o, const core::SystemSpec& spec, const RemoteRun& run,
                                            int domain, const std::string& local_logs_dir,
                                            const std::string& local_profile, bool secured,
                                            const std::string& control_dir) {
  std::vector<ChildPlan> plans;
  RunOptions remote_options = o;
  remote_options.view = false;
  remote_options.security_dir.clear();  // credentials come per host, below
  std::set<std::string> planned;
  for (const RemoteHost& host : run.hosts) {
    const RunLayout layout{.bin_dir = host.bin_dir,
                           .scenario_path = host.workdir + "/scenario.txtpb",
                           .out_dir = host.run_dir(),
                           .logs_dir = local_logs_dir + "/" + host.entry->name,
                           .links_dir = host.run_dir() + "/links",
                           .domain = domain,
                           .security_dir = {},
                           .profile = {}};
    for (ChildPlan& plan : plan_children(remote_options, spec, layout)) {
      if (!contains(host.processes, plan.name)) continue;
      // ssh → armada tether → the process, on its host.
      const auto over_ssh = [&](const ChildSpec& local) {
        std::vector<std::string> remote = {host.bin_dir + "/armada", "tether", "--grace", core::format_exact(kTetherGraceS), "--cd",
                                           host.workdir};
        std::string uri = "CYCLONEDDS_URI=file://" + host.workdir + "/cyclonedds.xml";
        if (secured) uri += ",file://" + host.workdir + "/security/" + identity_of(plan.name) + ".xml";
        remote.insert(remote.end(), {"--env", uri});
        for (const std::string& e : local.env) remote.insert(remote.end(), {"--env", e});
        remote.push_back("--");
        remote.push_back(local.binary);
        remote.insert(remote.end(), local.args.begin(), local.args.end());
        return ChildSpec{.binary = ssh_binary(),
                         .args = ssh_arguments(*host.entry, shell_command(remote),
                                               {.control_dir = control_dir, .open_master = false}),
                         .env = {},
                         .log_path = local.log_path,
                         .append_log = false,
                         .stdin_path = {},
                         .control_socket = true,
                         .stdout_path = {},
                         .own_process_group = true};
      };
      planned.insert(plan.name);
      plans.push_back(ChildPlan{.name = plan.name,
                                .spec = over_ssh(plan.spec),
                                .host = host.entry->name,
                                .restart_spec = plan.restart_spec ? std::optional(over_ssh(*plan.restart_spec))
                                                                  : std::nullopt});
    }
  }
  if (o.view) {
    // Here, beside the launcher, on the local host's profile: it serves 127.0.0.1 of this machine.
    RunOptions view_only = o;
    view_only.record = false;
    const RunLayout layout{.bin_dir = executable_dir(),
                           .scenario_path = o.scenario_path,
                           .out_dir = o.out_dir,
                           .logs_dir = local_logs_dir,
                           .links_dir = o.out_dir + "/links",
                           .domain = domain,
                           .security_dir = {},
                           .profile = {}};
    for (ChildPlan& plan : plan_children(view_only, spec, layout)) {
      if (plan.name != "view") continue;
      plan.spec.env.push_back("CYCLONEDDS_URI=file://" + local_profile);
      plans.insert(plans.begin(), std::move(plan));
    }
  }
  // Start order as on one host: observers, coordinator, plant, agents.
  std::stable_sort(plans.begin(), plans.end(), [](const ChildPlan& a, const ChildPlan& b) {
    const auto rank = [](const std::string& n) {
      if (n == "recorder" || n == "view") return 0;
      if (n == "coordinator") return 1;
      if (n == "plant") return 2;
      return 3;
    };
    return rank(a.name) < rank(b.name);
  });
  return plans;
}

}  // namespace armada::runtime
