#include "armada/dds/dds.hpp"
#include "loopback_profile.hpp"

#include <pthread.h>
#include <time.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <map>

namespace armada::dds {

// ---------------------------------------------------------------------------------------------
// Errors

DdsError::DdsError(std::string call, dds_return_t rc)
    : std::runtime_error(call + ": " + dds_strretcode(rc)), call_(std::move(call)), code_(rc) {}

dds_return_t check(dds_return_t rc, std::string_view call) {
  if (rc < 0) {
    throw DdsError(std::string(call), rc);
  }
  return rc;
}

std::int64_t now_realtime_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// ---------------------------------------------------------------------------------------------
// Entity

Entity& Entity::operator=(Entity&& other) noexcept {
  if (this != &other) {
    reset();
    handle_ = std::exchange(other.handle_, 0);
  }
  return *this;
}

void Entity::reset() noexcept {
  if (handle_ > 0) {
    // Fails only if the entity is already gone (its parent was deleted first): nothing to do.
    static_cast<void>(dds_delete(handle_));
  }
  handle_ = 0;
}

// ---------------------------------------------------------------------------------------------
// QoS

Qos::Qos() : qos_(dds_create_qos()) {
  if (qos_ == nullptr) {
    throw std::bad_alloc();
  }
}

Qos::~Qos() { dds_delete_qos(qos_); }

Qos::Qos(const Qos& other) : Qos() { check(dds_copy_qos(qos_, other.qos_), "dds_copy_qos"); }

Qos& Qos::operator=(const Qos& other) {
  if (this != &other) {
    check(dds_copy_qos(qos_, other.qos_), "dds_copy_qos");
  }
  return *this;
}

Qos& Qos::reliable(dds_duration_t max_blocking) {
  if (max_blocking < 0) {
    throw std::invalid_argument("Qos::reliable: max_blocking must be >= 0");
  }
  dds_qset_reliability(qos_, DDS_RELIABILITY_RELIABLE, max_blocking);
  return *this;
}

Qos& Qos::best_effort() {
  dds_qset_reliability(qos_, DDS_RELIABILITY_BEST_EFFORT, 0);
  return *this;
}

Qos& Qos::keep_last(std::int32_t depth) {
  if (depth < 1) {
    throw std::invalid_argument("Qos::keep_last: depth must be >= 1, got " +
                                std::to_string(depth));
  }
  dds_qset_history(qos_, DDS_HISTORY_KEEP_LAST, depth);
  return *this;
}

Qos& Qos::keep_all() {
  dds_qset_history(qos_, DDS_HISTORY_KEEP_ALL, DDS_LENGTH_UNLIMITED);
  return *this;
}

Qos& Qos::transient_local() {
  dds_qset_durability(qos_, DDS_DURABILITY_TRANSIENT_LOCAL);
  return *this;
}

Qos& Qos::volatile_() {
  dds_qset_durability(qos_, DDS_DURABILITY_VOLATILE);
  return *this;
}

Qos& Qos::deadline(dds_duration_t period) {
  if (period <= 0) {
    throw std::invalid_argument("Qos::deadline: period must be > 0 ns, got " +
                                std::to_string(period));
  }
  dds_qset_deadline(qos_, period);
  return *this;
}

Qos& Qos::liveliness_automatic(dds_duration_t lease) {
  if (lease <= 0) {
    throw std::invalid_argument("Qos::liveliness_automatic: lease must be > 0 ns");
  }
  dds_qset_liveliness(qos_, DDS_LIVELINESS_AUTOMATIC, lease);
  return *this;
}

Qos& Qos::liveliness_manual_by_topic(dds_duration_t lease) {
  if (lease <= 0) {
    throw std::invalid_argument("Qos::liveliness_manual_by_topic: lease must be > 0 ns");
  }
  dds_qset_liveliness(qos_, DDS_LIVELINESS_MANUAL_BY_TOPIC, lease);
  return *this;
}

Qos& Qos::partition(const std::string& name) {
  dds_qset_partition1(qos_, name.c_str());
  return *this;
}

Qos& Qos::partitions(const std::vector<std::string>& names) {
  std::vector<const char*> pointers;
  pointers.reserve(names.size());
  for (const std::string& name : names) pointers.push_back(name.c_str());
  dds_qset_partition(qos_, static_cast<std::uint32_t>(pointers.size()), pointers.data());
  return *this;
}

Qos& Qos::user_data(std::string_view value) {
  dds_qset_userdata(qos_, value.data(), value.size());
  return *this;
}

Qos& Qos::resource_limits(std::int32_t max_samples, std::int32_t max_instances,
                          std::int32_t max_samples_per_instance) {
  dds_qset_resource_limits(qos_, max_samples, max_instances, max_samples_per_instance);
  return *this;
}

// ---------------------------------------------------------------------------------------------
// Domain and participant

std::string loopback_config() { return detail::kLoopbackProfile; }

std::optional<std::string> default_config(const std::string& overlay) {
  const char* uri = std::getenv("CYCLONEDDS_URI");
  if (uri != nullptr && uri[0] != '\0') {
    if (overlay.empty()) return std::nullopt;
    // dds_create_domain reads no environment of its own and does not expand "${CYCLONEDDS_URI}"
    // in the list it is given ("can't open configuration file ${CYCLONEDDS_URI}"), so the
    // variable's value goes in as it is: a list of file URIs and XML, to which the overlay adds.
    return std::string(uri) + "," + overlay;
  }
  return overlay.empty() ? loopback_config() : loopback_config() + "," + overlay;
}

namespace {

struct DomainEntry {
  dds_entity_t handle;
  int users;
};

std::mutex domain_mutex;
std::map<dds_domainid_t, DomainEntry> domains;

}  // namespace

namespace detail {

DomainRef::DomainRef(dds_domainid_t domain_id, const std::string& config)
    : domain_id_(domain_id) {
  const std::lock_guard lock(domain_mutex);
  if (const auto it = domains.find(domain_id); it != domains.end()) {
    ++it->second.users;
    held_ = true;
    return;
  }
  const dds_entity_t handle = dds_create_domain(domain_id, config.c_str());
  if (handle == DDS_RETCODE_PRECONDITION_NOT_MET) {
    return;  // created implicitly by a participant made outside this class: not ours to delete
  }
  check(handle, "dds_create_domain(domain " + std::to_string(domain_id) + ")");
  domains.emplace(domain_id, DomainEntry{handle, 1});
  held_ = true;
}

DomainRef::~DomainRef() {
  if (!held_) {
    return;
  }
  const std::lock_guard lock(domain_mutex);
  const auto it = domains.find(domain_id_);
  if (it != domains.end() && --it->second.users == 0) {
    static_cast<void>(dds_delete(it->second.handle));
    domains.erase(it);
  }
}

}  // namespace detail

namespace {

detail::DomainRef share_domain(dds_domainid_t domain_id, const std::optional<std::string>& config) {
  if (!config.has_value()) {
    return {};
  }
  if (domain_id == DDS_DOMAIN_DEFAULT) {
    throw std::invalid_argument(
        "Participant: an explicit config needs an explicit domain id, not DDS_DOMAIN_DEFAULT");
  }
  return detail::DomainRef(domain_id, *config);
}

}  // namespace

Participant::Participant(dds_domainid_t domain_id, std::optional<std::string> config)
    : domain_id_(domain_id),
      domain_(share_domain(domain_id, config)),
      participant_(check(dds_create_participant(domain_id, nullptr, nullptr),
                         "dds_create_participant(domain " + std::to_string(domain_id) + ")")) {}

// ---------------------------------------------------------------------------------------------
// Shutdown

namespace {

sigset_t shutdown_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  return set;
}

}  // namespace

ShutdownSignal::ShutdownSignal() {
  const sigset_t set = shutdown_signals();
  if (const int rc = pthread_sigmask(SIG_BLOCK, &set, &old_mask_); rc != 0) {
    throw std::runtime_error(std::string("pthread_sigmask: ") + std::strerror(rc));
  }
  try {
    thread_ = std::thread([this] { run(); });
  } catch (...) {
    pthread_sigmask(SIG_SETMASK, &old_mask_, nullptr);
    throw;
  }
}

ShutdownSignal::~ShutdownSignal() {
  stopping_.store(true, std::memory_order_release);
  // Thread-directed and blocked there, so it is pending for exactly that thread's sigwait.
  pthread_kill(thread_.native_handle(), SIGTERM);
  thread_.join();
  pthread_sigmask(SIG_SETMASK, &old_mask_, nullptr);
}

void ShutdownSignal::run() {
  const sigset_t set = shutdown_signals();
  for (;;) {
    int signo = 0;
    if (sigwait(&set, &signo) != 0) {
      continue;  // only EINVAL is possible, and the set is valid
    }
    if (stopping_.load(std::memory_order_acquire)) {
      return;
    }
    if (requested()) {
      std::_Exit(128 + signo);
    }
    signal_number_.store(signo, std::memory_order_release);
    request();
  }
}

void ShutdownSignal::request() {
  requested_.store(true, std::memory_order_release);
  wake_all();
}

void ShutdownSignal::add(const WaitSet& waitset) {
  const std::lock_guard lock(mutex_);
  guards_.push_back(waitset.guard_handle());
  if (requested()) {
    static_cast<void>(dds_set_guardcondition(waitset.guard_handle(), true));
  }
}

void ShutdownSignal::wake_all() {
  const std::lock_guard lock(mutex_);
  for (const dds_entity_t guard : guards_) {
    // A waitset destroyed meanwhile makes this fail harmlessly.
    static_cast<void>(dds_set_guardcondition(guard, true));
  }
}

// ---------------------------------------------------------------------------------------------
// Waitset

WaitSet::WaitSet(const Participant& participant)
    : guard_(check(dds_create_guardcondition(participant.handle()), "dds_create_guardcondition")),
      waitset_(check(dds_create_waitset(participant.handle()), "dds_create_waitset")) {
  attach(guard_.handle(), wake_tag);
}

void WaitSet::attach(dds_entity_t entity, dds_attach_t tag) {
  check(dds_waitset_attach(waitset_.handle(), entity, tag), "dds_waitset_attach");
}

void WaitSet::detach(dds_entity_t entity) {
  check(dds_waitset_detach(waitset_.handle(), entity), "dds_waitset_detach");
}

int WaitSet::wait(dds_duration_t timeout, std::span<dds_attach_t> triggered) const {
  return check(dds_waitset_wait(waitset_.handle(), triggered.data(), triggered.size(), timeout),
               "dds_waitset_wait");
}

int WaitSet::wait_until(dds_time_t deadline, std::span<dds_attach_t> triggered) const {
  return check(
      dds_waitset_wait_until(waitset_.handle(), triggered.data(), triggered.size(), deadline),
      "dds_waitset_wait_until");
}

void WaitSet::wake() const {
  check(dds_set_guardcondition(guard_.handle(), true), "dds_set_guardcondition");
}

void WaitSet::clear_wake() const {
  check(dds_set_guardcondition(guard_.handle(), false), "dds_set_guardcondition");
}

bool WaitSet::woken() const {
  bool triggered = false;
  check(dds_read_guardcondition(guard_.handle(), &triggered), "dds_read_guardcondition");
  return triggered;
}

// ---------------------------------------------------------------------------------------------
// Discovery

std::uint32_t publication_matched_count(dds_entity_t writer) {
  dds_publication_matched_status_t status{};
  check(dds_get_publication_matched_status(writer, &status),
        "dds_get_publication_matched_status");
  return status.current_count;
}

std::uint32_t subscription_matched_count(dds_entity_t reader) {
  dds_subscription_matched_status_t status{};
  check(dds_get_subscription_matched_status(reader, &status),
        "dds_get_subscription_matched_status");
  return status.current_count;
}

std::optional<std::string> matched_writer_user_data(dds_entity_t reader, dds_instance_handle_t publication) {
  dds_builtintopic_endpoint_t* endpoint = dds_get_matched_publication_data(reader, publication);
  if (endpoint == nullptr) return std::nullopt;
  void* value = nullptr;
  std::size_t size = 0;
  std::string user_data;
  if (dds_qget_userdata(endpoint->qos, &value, &size) && value != nullptr) {
    user_data.assign(static_cast<const char*>(value), size);
  }
  dds_free(value);
  dds_builtintopic_free_endpoint(endpoint);
  return user_data;
}

std::optional<std::vector<std::string>> matched_writer_partitions(dds_entity_t reader,
                                                                 dds_instance_handle_t publication) {
  dds_builtintopic_endpoint_t* endpoint = dds_get_matched_publication_data(reader, publication);
  if (endpoint == nullptr) return std::nullopt;
  std::vector<std::string> names;
  std::uint32_t n = 0;
  char** ps = nullptr;
  if (dds_qget_partition(endpoint->qos, &n, &ps)) {
    for (std::uint32_t i = 0; i < n; ++i) {
      names.emplace_back(ps[i] != nullptr ? ps[i] : "");
      dds_free(ps[i]);
    }
    dds_free(ps);
  }
  dds_builtintopic_free_endpoint(endpoint);
  return names;
}

std::vector<dds_instance_handle_t> matched_publications(dds_entity_t reader) {
  std::vector<dds_instance_handle_t> handles(16);
  for (;;) {
    const dds_return_t n = dds_get_matched_publications(reader, handles.data(), handles.size());
    check(n, "dds_get_matched_publications");
    if (static_cast<std::size_t>(n) <= handles.size()) {
      handles.resize(static_cast<std::size_t>(n));
      return handles;
    }
    handles.resize(static_cast<std::size_t>(n));  // more than room for: again, with room for all
  }
}

void WriterLiveliness::update(dds_instance_handle_t writer, std::int32_t alive_change) {
  if (alive_change == 0) return;
  const std::lock_guard lock(mutex_);
  // A sum, not a flag: Cyclone calls the listener after releasing its reader's lock, so a lease
  // running out and the writer's return may come in either order; +1 then -1 and -1 then +1
  // both leave it alive.
  const auto known = std::find_if(alive_.begin(), alive_.end(), [&](const auto& w) { return w.first == writer; });
  if (known == alive_.end()) {
    alive_.emplace_back(writer, alive_change);
  } else if ((known->second += alive_change) == 0) {
    alive_.erase(known);
  }
}

std::vector<dds_instance_handle_t> WriterLiveliness::alive() const {
  const std::lock_guard lock(mutex_);
  std::vector<dds_instance_handle_t> out;
  for (const auto& [writer, count] : alive_) {
    if (count > 0) out.push_back(writer);
  }
  return out;
}

std::uint32_t alive_writer_count(dds_entity_t reader) {
  dds_liveliness_changed_status_t status{};
  check(dds_get_liveliness_changed_status(reader, &status), "dds_get_liveliness_changed_status");
  return status.alive_count;
}

namespace detail {

dds_entity_t create_topic(dds_entity_t participant, const dds_topic_descriptor_t& descriptor,
                          std::size_t sample_size, const std::string& name, const Qos& qos) {
  if (descriptor.m_size != sample_size) {
    throw std::invalid_argument("Topic " + name + ": descriptor " + descriptor.m_typename +
                                " describes " + std::to_string(descriptor.m_size) +
                                "-byte samples, the C++ type has " +
                                std::to_string(sample_size));
  }
  return check(dds_create_topic(participant, &descriptor, name.c_str(), qos.get(), nullptr),
               "dds_create_topic(" + name + ")");
}

dds_entity_t create_writer(dds_entity_t participant, dds_entity_t topic,
                           const std::string& topic_name, const Qos& qos) {
  return check(dds_create_writer(participant, topic, qos.get(), nullptr),
               "dds_create_writer(" + topic_name + ")");
}

namespace {
void call_data_available(dds_entity_t /*reader*/, void* arg) { (*static_cast<std::function<void()>*>(arg))(); }
// Cyclone calls this once per writer's change (its status then names that writer), and resets
// the change fields after each call.
void call_liveliness_changed(dds_entity_t /*reader*/, const dds_liveliness_changed_status_t status, void* arg) {
  static_cast<WriterLiveliness*>(arg)->update(status.last_publication_handle, status.alive_count_change);
}
}  // namespace

dds_entity_t create_reader(dds_entity_t participant, dds_entity_t topic,
                           const std::string& topic_name, const Qos& qos, WriterLiveliness* liveliness,
                           std::function<void()>* on_data_available) {
  dds_listener_t* listener = dds_create_listener(nullptr);
  if (listener == nullptr) throw DdsError("dds_create_listener(" + topic_name + ")", DDS_RETCODE_OUT_OF_RESOURCES);
  if (liveliness != nullptr) dds_lset_liveliness_changed_arg(listener, &call_liveliness_changed, liveliness, true);
  if (on_data_available != nullptr) {
    dds_lset_data_available_arg(listener, &call_data_available, on_data_available, true);
  }
  const dds_entity_t reader = dds_create_reader(participant, topic, qos.get(), listener);
  dds_delete_listener(listener);  // the reader keeps a copy
  return check(reader, "dds_create_reader(" + topic_name + ")");
}

void set_status_mask(dds_entity_t entity, std::uint32_t mask) {
  check(dds_set_status_mask(entity, mask), "dds_set_status_mask");
}

bool wait_for_matched(std::uint32_t (*count)(dds_entity_t), dds_entity_t entity,
                      std::uint32_t at_least, dds_duration_t timeout,
                      const ShutdownSignal* shutdown) {
  // Discovery happens once at start-up, so polling costs nothing that matters and needs no
  // status mask that would interfere with the caller's own waitsets.
  constexpr dds_duration_t poll = DDS_MSECS(5);
  const dds_time_t deadline = timeout == DDS_INFINITY ? DDS_NEVER : dds_time() + timeout;
  for (;;) {
    if (count(entity) >= at_least) {
      return true;
    }
    if ((shutdown != nullptr && shutdown->requested()) || dds_time() >= deadline) {
      return false;
    }
    dds_sleepfor(poll);
  }
}

void throw_not_fixed_size(const std::string& topic_name) {
  throw std::logic_error("Reader<" + topic_name +
                         ">::take: the type holds pointers (sequence or string); use take_with");
}

}  // namespace detail

}  // namespace armada::dds
