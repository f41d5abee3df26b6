#include "armada/io/hosts.hpp"

#include <algorithm>
#include <map>
#include <regex>
#include <set>
#include <stdexcept>

#include "armada/io/scenario.hpp"
#include "armada/io/sweep_plan.hpp"  // kMaxSweepJobs: a host's jobs are bounded as one machine's
#include "hosts.pb.h"

namespace armada::io {

namespace {

bool valid_ipv4(const std::string& s) {
  static const std::regex dotted(R"(^(\d{1,3})\.(\d{1,3})\.(\d{1,3})\.(\d{1,3})$)");
  std::smatch m;
  if (!std::regex_match(s, m, dotted)) return false;
  for (int i = 1; i <= 4; ++i) {
    // A leading zero reads as octal to some tools (inet_aton): refuse it rather than guess.
    if (m[i].length() > 1 && m[i].str()[0] == '0') return false;
    if (std::stoi(m[i].str()) > 255) return false;
  }
  return true;
}

bool unusable_ipv4(const std::string& s) {
  const int first = std::stoi(s.substr(0, s.find('.')));
  return s == "0.0.0.0" || s == "255.255.255.255" || (first >= 224 && first <= 239);
}

// A path armada writes to, deletes in, or runs from on a remote host: absolute, no "..", no
// character that a remote shell or a Cyclone URI list (comma) would read differently.
std::optional<std::string> bad_remote_path(const std::string& p) {
  if (p.empty() || p.front() != '/') return "must be an absolute path";
  if (p.find("/../") != std::string::npos || p.ends_with("/..") || p.find("/./") != std::string::npos) {
    return "must not contain '.' or '..' components";
  }
  for (const char c : p) {
    if (static_cast<unsigned char>(c) < 0x20 || c == ',' || c == '\'' || c == '"' || c == '\\') {
      return "must not contain control characters, commas, quotes or backslashes";
    }
  }
  return std::nullopt;
}

}  // namespace

HostsFile parse_hosts(std::string_view text, const std::string& origin, HostsUse use) {
  hosts::Hosts proto;
  if (const std::optional<std::string> error = parse_text_format(text, proto)) {
    throw HostsError(origin + ": " + *error);
  }
  if (proto.host_size() == 0) throw HostsError(origin + ": no host { … } entries");
  static const std::regex name_rule("^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$");
  HostsFile file{.path = origin, .hosts = {}, .respawn_roles = {}};
  std::set<std::string> names;
  std::map<std::string, std::string> by_address;
  int index = 0;
  for (const hosts::Host& h : proto.host()) {
    ++index;
    const std::string where = origin + ": host " + (h.name().empty() ? "#" + std::to_string(index) : "'" + h.name() + "'");
    if (!std::regex_match(h.name(), name_rule)) {
      throw HostsError(where + ": name '" + h.name() +
                       "' must be 1-64 letters, digits, '.', '_' or '-' (it names the host's logs and workdir)");
    }
    if (!names.insert(h.name()).second) throw HostsError(where + ": the name is used by two hosts");
    if (h.ssh().empty()) throw HostsError(where + ": ssh is empty (give user@address or an alias from your ssh config)");
    if (h.ssh().front() == '-' ||
        std::any_of(h.ssh().begin(), h.ssh().end(), [](char c) { return static_cast<unsigned char>(c) <= 0x20; })) {
      throw HostsError(where + ": ssh '" + h.ssh() + "' is not a destination (no leading '-', no spaces; options go in ssh_option)");
    }
    if (!valid_ipv4(h.address())) {
      throw HostsError(where + ": address '" + h.address() + "' is not an IPv4 address such as 10.0.0.2 (the address DDS uses on that host)");
    }
    if (unusable_ipv4(h.address())) throw HostsError(where + ": address " + h.address() + " is not a unicast address");
    if (const auto other = by_address.find(h.address()); other != by_address.end()) {
      throw HostsError(where + ": address " + h.address() + " is host '" + other->second +
                       "''s too: give one entry per machine, with all of its roles");
    }
    by_address[h.address()] = h.name();
    for (const std::string& option : h.ssh_option()) {
      if (option.empty()) throw HostsError(where + ": an ssh_option is empty");
    }
    for (const auto& [value, field] : {std::pair{h.workdir(), "workdir"}, {h.bin_dir(), "bin_dir"}}) {
      if (value.empty()) continue;
      if (const std::optional<std::string> problem = bad_remote_path(value)) {
        throw HostsError(where + ": " + field + " '" + value + "' " + *problem);
      }
    }
    HostEntry entry{.name = h.name(),
                    .ssh = h.ssh(),
                    .address = h.address(),
                    .ssh_options = {h.ssh_option().begin(), h.ssh_option().end()},
                    .workdir_parent = h.workdir().empty() ? "/tmp" : h.workdir(),
                    .bin_dir = h.bin_dir(),
                    .plant = h.plant(),
                    .coordinator = h.coordinator(),
                    .recorder = h.recorder(),
                    .agents = {h.agents().begin(), h.agents().end()},
                    .sweep_jobs = h.jobs()};
    while (entry.workdir_parent.size() > 1 && entry.workdir_parent.back() == '/') entry.workdir_parent.pop_back();
    while (entry.bin_dir.size() > 1 && entry.bin_dir.back() == '/') entry.bin_dir.pop_back();
    if (h.has_jobs() && (h.jobs() == 0 || h.jobs() > kMaxSweepJobs)) {
      throw HostsError(where + ": jobs " + std::to_string(h.jobs()) + " must be 1-" + std::to_string(kMaxSweepJobs) +
                       " (grid points at once on that host; leave it out for its core count)");
    }
    if (use == HostsUse::kRun && !entry.plant && !entry.coordinator && !entry.recorder && entry.agents.empty()) {
      throw HostsError(where + ": runs nothing (set plant, coordinator, recorder or agents, or leave the host out)");
    }
    file.hosts.push_back(std::move(entry));
  }
  const auto count = [&](bool HostEntry::*role) {
    return std::count_if(file.hosts.begin(), file.hosts.end(), [&](const HostEntry& h) { return h.*role; });
  };
  const auto named = [&](bool HostEntry::*role) {
    std::string out;
    for (const HostEntry& h : file.hosts) {
      if (h.*role) out += (out.empty() ? "'" : ", '") + h.name + "'";
    }
    return out;
  };
  for (const auto& [role, label] : {std::pair{&HostEntry::plant, "plant"}, {&HostEntry::coordinator, "coordinator"}}) {
    if (use == HostsUse::kSweep) break;  // a sweep places no processes: each point is one armada sim
    if (count(role) == 0) throw HostsError(origin + ": no host runs the " + std::string(label) + " (set " + label + ": true on one)");
    if (count(role) > 1) throw HostsError(origin + ": two hosts run the " + std::string(label) + " (" + named(role) + "): a run has one");
  }
  if (count(&HostEntry::recorder) > 1) {
    throw HostsError(origin + ": two hosts run the recorder (" + named(&HostEntry::recorder) + "): a run has at most one");
  }
  for (const std::string& role : proto.respawn()) {
    if (role != "plant" && role != "coordinator" && role != "recorder" && role != "agent") {
      throw HostsError(origin + ": respawn: '" + role + "' is not a role (plant, coordinator, recorder or agent)");
    }
    file.respawn_roles.insert(role);
  }
  return file;
}

HostsFile load_hosts(const std::string& path, HostsUse use) {
  std::string text;
  try {
    text = read_input_file(path, "hosts file");
  } catch (const BadInput& e) {
    throw HostsError(e.what());
  }
  return parse_hosts(text, path, use);
}

void check_placement(const HostsFile& file, const core::SystemSpec& spec) {
  std::map<unsigned, std::string> placed;
  std::string arms;
  for (const core::ArmSpec& arm : spec.arms) arms += (arms.empty() ? "" : ", ") + std::to_string(arm.id);
  for (const HostEntry& h : file.hosts) {
    for (const unsigned id : h.agents) {
      const bool known = std::any_of(spec.arms.begin(), spec.arms.end(), [&](const core::ArmSpec& a) { return a.id == id; });
      if (!known) {
        throw HostsError(file.path + ": host '" + h.name + "': agent " + std::to_string(id) +
                         " is not an arm of the scenario (its arms: " + arms + ")");
      }
      if (const auto other = placed.find(id); other != placed.end()) {
        throw HostsError(file.path + ": arm " + std::to_string(id) + " is placed twice (host '" + other->second +
                         "' and host '" + h.name + "'): each arm runs on one host");
      }
      placed[id] = h.name;
    }
  }
  std::string missing;
  for (const core::ArmSpec& arm : spec.arms) {
    if (!placed.contains(arm.id)) missing += (missing.empty() ? "" : ", ") + std::to_string(arm.id);
  }
  if (!missing.empty()) {
    throw HostsError(file.path + ": arm(s) " + missing + " placed on no host (add them to some host's agents)");
  }
}

std::vector<std::string> processes_on(const HostsFile& file, const HostEntry& host, bool record) {
  const bool recorder_asked = std::any_of(file.hosts.begin(), file.hosts.end(), [](const HostEntry& h) { return h.recorder; });
  std::vector<std::string> out;
  if (record && (host.recorder || (!recorder_asked && host.plant))) out.emplace_back("recorder");
  if (host.coordinator) out.emplace_back("coordinator");
  if (host.plant) out.emplace_back("plant");
  std::vector<unsigned> ids = host.agents;
  std::sort(ids.begin(), ids.end());
  for (const unsigned id : ids) out.push_back("agent " + std::to_string(id));
  return out;
}

const HostEntry& host_of(const HostsFile& file, const std::string& process, bool record) {
  for (const HostEntry& h : file.hosts) {
    const std::vector<std::string> names = processes_on(file, h, record);
    if (std::find(names.begin(), names.end(), process) != names.end()) return h;
  }
  throw std::out_of_range("no host runs " + process);
}

const HostEntry& host_named(const HostsFile& hosts, const std::string& name) {
  std::string names;
  for (const HostEntry& h : hosts.hosts) {
    if (h.name == name) return h;
    names += (names.empty() ? "" : ", ") + h.name;
  }
  throw HostsError(hosts.path + ": no host '" + name + "' (its hosts: " + names + ")");
}

}  // namespace armada::io
