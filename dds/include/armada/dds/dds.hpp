// RAII layer over the Cyclone DDS 0.10 C API (dds/dds.h).
//
// Set-up calls (participant, topic, reader, writer, waitset, QoS) throw DdsError with the
// failing call and Cyclone's text, so main() can turn them into a non-zero exit. The calls made
// inside a control loop (Writer::try_write, Reader::take_with / take) return dds_return_t
// instead and never throw on a DDS failure.
//
// Lifetimes: every owner deletes its entity on destruction, and deleting a participant deletes
// all its children, so destroy readers, writers, topics and waitsets before their Participant
// (declare the Participant first). Handles of already-deleted entities are harmless: Cyclone
// reports them as errors, which the destructors ignore.
//
// Wire types are the idlc-generated C structs of idl/armada.idl (header "armada.h"):
// armada_wire_JointState with descriptor armada_wire_JointState_desc, and so on.
#pragma once

#include <dds/dds.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#include <signal.h>

namespace armada::dds {

// ---------------------------------------------------------------------------------------------
// Errors

class DdsError : public std::runtime_error {
 public:
  // what() is "<call>: <dds_strretcode(rc)>", e.g. "dds_create_participant(domain 7): Error".
  DdsError(std::string call, dds_return_t rc);

  const std::string& call() const noexcept { return call_; }
  dds_return_t code() const noexcept { return code_; }

 private:
  std::string call_;
  dds_return_t code_;
};

// Returns rc unchanged when rc >= 0 (so it passes entity handles through), throws DdsError
// naming `call` otherwise.
dds_return_t check(dds_return_t rc, std::string_view call);

// ---------------------------------------------------------------------------------------------
// Time

// CLOCK_REALTIME in ns since the Unix epoch: the stamp_ns convention of the wire types.
std::int64_t now_realtime_ns() noexcept;

// ---------------------------------------------------------------------------------------------
// Entity ownership

// Move-only owner of one dds_entity_t; dds_delete on destruction (errors ignored there, e.g.
// when the parent already deleted it).
class Entity {
 public:
  Entity() noexcept = default;
  explicit Entity(dds_entity_t handle) noexcept : handle_(handle) {}
  ~Entity() { reset(); }

  Entity(Entity&& other) noexcept : handle_(std::exchange(other.handle_, 0)) {}
  Entity& operator=(Entity&& other) noexcept;
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;

  dds_entity_t handle() const noexcept { return handle_; }
  explicit operator bool() const noexcept { return handle_ > 0; }

  // Deletes the entity now; the owner becomes empty.
  void reset() noexcept;

 private:
  dds_entity_t handle_ = 0;
};

// ---------------------------------------------------------------------------------------------
// QoS

// Owner of a dds_qos_t with fluent setters. A policy left unset is inherited: a reader or
// writer takes it from its topic, the topic from Cyclone's defaults (writer RELIABLE with
// 100 ms max blocking, reader BEST_EFFORT, KEEP_LAST 1, VOLATILE, no deadline, AUTOMATIC
// liveliness with infinite lease). Reliability, durability, deadline and liveliness must be
// compatible between writer and reader or they never match.
class Qos {
 public:
  Qos();
  ~Qos();
  Qos(const Qos& other);
  Qos& operator=(const Qos& other);

  // max_blocking: how long write() may block when the writer's history is full of
  // unacknowledged samples (KEEP_ALL, or resource limits) before it fails with TIMEOUT.
  Qos& reliable(dds_duration_t max_blocking = DDS_MSECS(100));
  Qos& best_effort();
  Qos& keep_last(std::int32_t depth);  // depth >= 1, per instance
  Qos& keep_all();
  // The writer keeps its latest sample per instance for readers that join later, while it
  // lives. Cyclone has no TRANSIENT / PERSISTENT service.
  Qos& transient_local();
  Qos& volatile_();
  // Per instance, armed by the instance's first sample; period > 0 (0 hangs Cyclone, upstream
  // issue 1609), so anything else throws std::invalid_argument.
  Qos& deadline(dds_duration_t period);
  // A writer's process is declared gone ~lease after its last sign of life.
  Qos& liveliness_automatic(dds_duration_t lease);
  // Only writes (or dds_assert_liveliness) count as signs of life: detects a stuck loop.
  Qos& liveliness_manual_by_topic(dds_duration_t lease);
  Qos& partition(const std::string& name);
  // Several partitions: the entity matches the other side's if any of them does. A reader's name
  // may be a wildcard ("*": every partition, the default one included).
  Qos& partitions(const std::vector<std::string>& names);
  // Free bytes that travel with the entity's discovery data: armada's writers say whose they are
  // (runtime::TopicOwner), so a reader can tell them from a stray writer on the same topic.
  Qos& user_data(std::string_view value);
  // DDS_LENGTH_UNLIMITED (-1) for no limit.
  Qos& resource_limits(std::int32_t max_samples, std::int32_t max_instances,
                       std::int32_t max_samples_per_instance);

  const dds_qos_t* get() const noexcept { return qos_; }

 private:
  dds_qos_t* qos_;
};

// ---------------------------------------------------------------------------------------------
// Domain and participant

// The Cyclone configuration of deploy/cyclonedds-loopback.xml (compiled in): all traffic on
// the loopback interface, discovery by multicast on lo, data by unicast.
std::string loopback_config();

// The configuration a Participant uses by default: std::nullopt when CYCLONEDDS_URI is set and
// non-empty (Cyclone then reads it), loopback_config() otherwise. So a process never leaves
// loopback unless the user asks for it through CYCLONEDDS_URI.
//
// `overlay`: an XML fragment (a whole <CycloneDDS> document) added after the profile, e.g. the
// real-time thread scheduling; passed by whoever creates the participant, never kept here. With
// CYCLONEDDS_URI set, the overlay goes after the variable's own value.
std::optional<std::string> default_config(const std::string& overlay = {});

namespace detail {

// One Participant's share of a domain this process created with dds_create_domain. Cyclone
// keeps such a domain until it is deleted, and deleting it deletes its participants, so it is
// reference-counted per domain id and deleted with its last user.
class DomainRef {
 public:
  DomainRef() noexcept = default;
  DomainRef(dds_domainid_t domain_id, const std::string& config);
  ~DomainRef();
  DomainRef(DomainRef&& other) noexcept
      : domain_id_(other.domain_id_), held_(std::exchange(other.held_, false)) {}
  DomainRef& operator=(DomainRef&&) = delete;
  DomainRef(const DomainRef&) = delete;
  DomainRef& operator=(const DomainRef&) = delete;

 private:
  dds_domainid_t domain_id_ = 0;
  bool held_ = false;  // false when the domain existed already, created implicitly by Cyclone
};

}  // namespace detail

class Participant {
 public:
  // config: XML (or file URIs, as in CYCLONEDDS_URI) for dds_create_domain; std::nullopt to
  // let Cyclone create the domain from CYCLONEDDS_URI. Participants of one process share one
  // domain per domain id: the first one's config wins and the domain is deleted with the last.
  // A domain id must be in [0, 230]; DDS_DOMAIN_DEFAULT is accepted only with std::nullopt.
  explicit Participant(dds_domainid_t domain_id,
                       std::optional<std::string> config = default_config());

  dds_entity_t handle() const noexcept { return participant_.handle(); }
  dds_domainid_t domain_id() const noexcept { return domain_id_; }

 private:
  dds_domainid_t domain_id_;
  detail::DomainRef domain_;  // empty when Cyclone creates the domain from CYCLONEDDS_URI
  Entity participant_;        // declared after domain_: deleted before it
};

// ---------------------------------------------------------------------------------------------
// Shutdown on SIGINT / SIGTERM

class WaitSet;

// dds_set_guardcondition takes mutexes, so it must not be called from a signal handler. This
// class therefore blocks SIGINT and SIGTERM and receives them with sigwait on its own thread,
// which sets requested() and wakes every added WaitSet.
//
// Construct it first thing in main(), before any Participant or other thread exists: the
// signal mask is per thread and inherited, so a thread created earlier (Cyclone creates its
// threads with the domain) would still take the default action and kill the process.
// Destroy it on the thread that constructed it (it restores that thread's mask).
//
// Only process-directed signals reach it: kill(getpid(), SIGTERM) works, raise() from another
// thread does not. A second signal after the first ends the process at once with
// _Exit(128 + signal), for a shutdown that hangs.
class ShutdownSignal {
 public:
  ShutdownSignal();
  ~ShutdownSignal();
  ShutdownSignal(const ShutdownSignal&) = delete;
  ShutdownSignal& operator=(const ShutdownSignal&) = delete;

  bool requested() const noexcept { return requested_.load(std::memory_order_acquire); }
  // The signal that requested shutdown; 0 before, or after request().
  int signal_number() const noexcept { return signal_number_.load(std::memory_order_acquire); }

  // Same effect as a signal, from program logic (a fatal error in one loop stops the others).
  void request();

  // Wakes `waitset` on shutdown, at once if shutdown was already requested. The waitset may be
  // destroyed before this object: waking a deleted guard condition is a harmless error.
  void add(const WaitSet& waitset);

 private:
  void wake_all();
  void run();

  std::atomic<bool> requested_{false};
  std::atomic<int> signal_number_{0};
  std::atomic<bool> stopping_{false};
  std::mutex mutex_;
  std::vector<dds_entity_t> guards_;
  sigset_t old_mask_;
  std::thread thread_;
};

// ---------------------------------------------------------------------------------------------
// Waitset

class WaitSet {
 public:
  // The tag wait() reports for the wake guard condition.
  static constexpr dds_attach_t wake_tag = -1;

  explicit WaitSet(const Participant& participant);

  // entity: a read condition, or a reader/writer (which then triggers while any status in its
  // status mask is set, until that status is read). tag is what wait() reports for it.
  void attach(dds_entity_t entity, dds_attach_t tag);
  void detach(dds_entity_t entity);

  // Blocks until an attached entity triggers or `timeout` passes (DDS_INFINITY: no limit).
  // Returns the number of triggered entities, 0 on timeout; `triggered` receives up to its
  // size of their tags. Throws DdsError (the waitset or an attached entity is broken).
  int wait(dds_duration_t timeout, std::span<dds_attach_t> triggered = {}) const;
  // As wait(), with an absolute deadline in dds_time() (CLOCK_REALTIME) ns.
  int wait_until(dds_time_t deadline, std::span<dds_attach_t> triggered = {}) const;

  // Triggers the wake guard condition from any thread (not from a signal handler). It stays
  // triggered, so every later wait() returns at once with wake_tag, until clear_wake().
  void wake() const;
  void clear_wake() const;
  bool woken() const;

  dds_entity_t handle() const noexcept { return waitset_.handle(); }
  dds_entity_t guard_handle() const noexcept { return guard_.handle(); }

 private:
  Entity guard_;
  Entity waitset_;
};

// ---------------------------------------------------------------------------------------------
// Discovery

// Number of currently matched remote (or local) readers of `writer`, or writers of `reader`.
std::uint32_t publication_matched_count(dds_entity_t writer);
std::uint32_t subscription_matched_count(dds_entity_t reader);
std::uint32_t alive_writer_count(dds_entity_t reader);
// The user_data QoS of `publication`, a writer matched with `reader` (a sample's
// dds_sample_info_t::publication_handle, local or remote): "" if it has none, std::nullopt if
// no such writer is matched (any more). Takes the reader's entity lock briefly: safe in its
// listener, except while another thread sets that reader's status mask (Cyclone 0.10's
// dds_set_status_mask holds the lock while it waits for the listener: a deadlock), which armada
// never does to a reader with a listener. A writer changing its user_data at the moment of the
// lookup races inside Cyclone (it copies the QoS without the lock that guards its update);
// armada's writers never change theirs.
std::optional<std::string> matched_writer_user_data(dds_entity_t reader, dds_instance_handle_t publication);
// The partitions of `publication`, a writer matched with `reader` (none: the default partition),
// or std::nullopt if no such writer is matched (any more). Locking as matched_writer_user_data.
std::optional<std::vector<std::string>> matched_writer_partitions(dds_entity_t reader,
                                                                 dds_instance_handle_t publication);
// The handles of the writers matched with `reader` now.
std::vector<dds_instance_handle_t> matched_publications(dds_entity_t reader);

// Which of a reader's matched writers are alive, by publication handle. Cyclone's
// LIVELINESS_CHANGED status holds only counts and the last writer that changed, so a caller
// asking about one writer (the plant's, among strays on its topic) cannot read it there; every
// Reader keeps one of these, fed one change at a time by a listener on that status. Thread-safe.
class WriterLiveliness {
 public:
  // One LIVELINESS_CHANGED event: `alive_change` > 0 the writer became alive (matched alive or
  // back), < 0 it stopped being alive (lease out, deleted, unmatched), 0 no change of aliveness.
  void update(dds_instance_handle_t writer, std::int32_t alive_change);
  [[nodiscard]] std::vector<dds_instance_handle_t> alive() const;

 private:
  mutable std::mutex mutex_;
  std::vector<std::pair<dds_instance_handle_t, std::int32_t>> alive_;  // the sum of its changes, if not 0
};

namespace detail {

dds_entity_t create_topic(dds_entity_t participant, const dds_topic_descriptor_t& descriptor,
                          std::size_t sample_size, const std::string& name, const Qos& qos);
dds_entity_t create_writer(dds_entity_t participant, dds_entity_t topic,
                           const std::string& topic_name, const Qos& qos);
// on_data_available: called (from Cyclone's thread) when samples arrive; may be null.
// liveliness: kept up to date from the reader's creation on (the writers matched during it too).
dds_entity_t create_reader(dds_entity_t participant, dds_entity_t topic,
                           const std::string& topic_name, const Qos& qos, WriterLiveliness* liveliness,
                           std::function<void()>* on_data_available = nullptr);
void set_status_mask(dds_entity_t entity, std::uint32_t mask);
// Polls `count(entity)` until it reaches `at_least`; false on timeout or shutdown.
bool wait_for_matched(std::uint32_t (*count)(dds_entity_t), dds_entity_t entity,
                      std::uint32_t at_least, dds_duration_t timeout,
                      const ShutdownSignal* shutdown);
[[noreturn]] void throw_not_fixed_size(const std::string& topic_name);

}  // namespace detail

// ---------------------------------------------------------------------------------------------
// Typed topic, writer, reader. T is the generated C struct, e.g. armada_wire_JointState.

template <typename T>
class Topic {
 public:
  // Throws std::invalid_argument if descriptor.m_size != sizeof(T) (wrong descriptor).
  Topic(const Participant& participant, const dds_topic_descriptor_t& descriptor,
        std::string name, const Qos& qos = Qos{})
      : descriptor_(&descriptor),
        name_(std::move(name)),
        topic_(detail::create_topic(participant.handle(), descriptor, sizeof(T), name_, qos)) {}

  dds_entity_t handle() const noexcept { return topic_.handle(); }
  const std::string& name() const noexcept { return name_; }
  const dds_topic_descriptor_t& descriptor() const noexcept { return *descriptor_; }

 private:
  const dds_topic_descriptor_t* descriptor_;
  std::string name_;
  Entity topic_;
};

template <typename T>
class Writer {
 public:
  Writer(const Participant& participant, const Topic<T>& topic, const Qos& qos = Qos{})
      : topic_name_(topic.name()),
        writer_(detail::create_writer(participant.handle(), topic.handle(), topic_name_, qos)) {}

  // Throws DdsError("dds_write(<topic>)") on failure (e.g. TIMEOUT after max_blocking).
  void write(const T& sample) const {
    if (const dds_return_t rc = try_write(sample); rc < 0) {
      throw DdsError("dds_write(" + topic_name_ + ")", rc);
    }
  }
  // For loops: DDS_RETCODE_OK or a negative code, never throws.
  dds_return_t try_write(const T& sample) const noexcept {
    return dds_write(writer_.handle(), &sample);
  }

  std::uint32_t matched_readers() const { return publication_matched_count(writer_.handle()); }
  // Waits until at least n readers match; false on timeout or when shutdown is requested.
  bool wait_for_readers(std::uint32_t n, dds_duration_t timeout,
                        const ShutdownSignal* shutdown = nullptr) const {
    return detail::wait_for_matched(&publication_matched_count, writer_.handle(), n, timeout,
                                    shutdown);
  }

  // Selects the statuses (DDS_*_STATUS bits) that make this writer trigger in a WaitSet.
  void set_status_mask(std::uint32_t mask) const { detail::set_status_mask(writer_.handle(), mask); }

  dds_entity_t handle() const noexcept { return writer_.handle(); }

 private:
  std::string topic_name_;
  Entity writer_;
};

// Not thread-safe: one thread takes from a Reader (it owns the loan bookkeeping arrays).
template <typename T>
class Reader {
 public:
  // max_batch: samples loaned per dds_take; take_with repeats until the reader is empty.
  Reader(const Participant& participant, const Topic<T>& topic, const Qos& qos = Qos{},
         std::uint32_t max_batch = 16)
      : topic_name_(topic.name()),
        fixed_size_((topic.descriptor().m_flagset & DDS_TOPIC_FIXED_SIZE) != 0),
        loans_(max_batch == 0 ? 1 : max_batch, nullptr),
        infos_(loans_.size()),
        liveliness_(std::make_unique<WriterLiveliness>()),
        reader_(detail::create_reader(participant.handle(), topic.handle(), topic_name_, qos, liveliness_.get())) {}

  // With on_data_available called on Cyclone's delivering thread (its receive thread, for data
  // from other processes; the writer's thread for a writer in this process) as samples arrive:
  // no waitset wake-up and no thread hop per sample. The callback must not block, and must not
  // hold a lock of its own while writing (a write can deliver, in the same thread, to a reader
  // of this process whose callback takes that lock). It is installed at creation: Cyclone 0.10
  // does not fire a listener attached after data is pending. close() or destruction waits for
  // a running callback to return.
  Reader(const Participant& participant, const Topic<T>& topic, const Qos& qos,
         std::function<void()> on_data_available, std::uint32_t max_batch = 16)
      : topic_name_(topic.name()),
        fixed_size_((topic.descriptor().m_flagset & DDS_TOPIC_FIXED_SIZE) != 0),
        loans_(max_batch == 0 ? 1 : max_batch, nullptr),
        infos_(loans_.size()),
        callback_(std::make_unique<std::function<void()>>(std::move(on_data_available))),
        liveliness_(std::make_unique<WriterLiveliness>()),
        reader_(detail::create_reader(participant.handle(), topic.handle(), topic_name_, qos, liveliness_.get(),
                                      callback_.get())) {}

  // Deletes the reader now (its callback is not called again once this returns).
  void close() { reader_.reset(); }

  // Takes every available sample, loaning them from Cyclone (no allocation per call for
  // fixed-size types; sequences are allocated by Cyclone while loaned), and calls
  // f(const T&, const dds_sample_info_t&) -- or f(const T&) -- for each one with valid data.
  // The reference is only valid inside f: copy out what outlives it (sequence contents
  // included). Returns the number of valid samples, or a negative code; never throws itself.
  template <typename F>
  dds_return_t take_with(F&& f);

  // Clears `out` (and `infos`) and appends every available valid sample, by value. Does not
  // allocate when their capacity suffices. Only for types without pointers (no sequence or
  // string; Cyclone's DDS_TOPIC_FIXED_SIZE): throws std::logic_error otherwise -- use
  // take_with for Formation and Status. Returns the count or a negative code.
  dds_return_t take(std::vector<T>& out, std::vector<dds_sample_info_t>* infos = nullptr);

  // A read condition for a WaitSet: triggers while samples in states `mask` (DDS_ANY_STATE
  // = any sample present) are in the reader. It is a child of the reader.
  Entity create_read_condition(std::uint32_t mask = DDS_ANY_STATE) const {
    return Entity(check(dds_create_readcondition(reader_.handle(), mask),
                        "dds_create_readcondition(" + topic_name_ + ")"));
  }

  std::uint32_t matched_writers() const { return subscription_matched_count(reader_.handle()); }
  // Matched writers whose liveliness holds (LIVELINESS_CHANGED alive_count): a writer whose
  // process died drops out within its lease, a deleted one at once.
  std::uint32_t alive_writers() const { return alive_writer_count(reader_.handle()); }
  // The publication handles of those writers (which of them is whose: matched_writer_user_data).
  std::vector<dds_instance_handle_t> alive_writer_handles() const { return liveliness_->alive(); }
  // Waits until at least n writers match; false on timeout or when shutdown is requested.
  bool wait_for_writers(std::uint32_t n, dds_duration_t timeout,
                        const ShutdownSignal* shutdown = nullptr) const {
    return detail::wait_for_matched(&subscription_matched_count, reader_.handle(), n, timeout,
                                    shutdown);
  }

  // Selects the statuses (DDS_*_STATUS bits) that make this reader trigger in a WaitSet when
  // the reader itself is attached (e.g. DDS_LIVELINESS_CHANGED_STATUS).
  void set_status_mask(std::uint32_t mask) const { detail::set_status_mask(reader_.handle(), mask); }

  dds_entity_t handle() const noexcept { return reader_.handle(); }

 private:
  std::string topic_name_;
  bool fixed_size_;
  std::vector<void*> loans_;
  std::vector<dds_sample_info_t> infos_;
  std::unique_ptr<std::function<void()>> callback_;  // outlives reader_ (declared before it)
  std::unique_ptr<WriterLiveliness> liveliness_;      // likewise; a pointer, so the Reader may move
  Entity reader_;
};

template <typename T>
template <typename F>
dds_return_t Reader<T>::take_with(F&& f) {
  // Returns the loan even when f throws, so the reader's cached buffer is reused next time.
  struct LoanGuard {
    dds_entity_t reader;
    std::vector<void*>& loans;
    dds_return_t count;
    dds_return_t release() noexcept {
      const dds_return_t n = std::exchange(count, 0);
      return n > 0 ? dds_return_loan(reader, loans.data(), n) : DDS_RETCODE_OK;
    }
    ~LoanGuard() { release(); }
  };

  const auto batch = static_cast<std::uint32_t>(loans_.size());
  dds_return_t valid = 0;
  for (;;) {
    loans_[0] = nullptr;  // NULL first pointer: Cyclone loans its own buffer
    LoanGuard guard{reader_.handle(), loans_, 0};
    guard.count = dds_take(reader_.handle(), loans_.data(), infos_.data(), batch, batch);
    if (guard.count < 0) {
      return std::exchange(guard.count, 0);
    }
    const dds_return_t n = guard.count;
    for (dds_return_t i = 0; i < n; ++i) {
      const auto& info = infos_[static_cast<std::size_t>(i)];
      if (!info.valid_data) {
        continue;  // dispose / unregister notification: instance state only
      }
      const T& sample = *static_cast<const T*>(loans_[static_cast<std::size_t>(i)]);
      if constexpr (std::is_invocable_v<F&, const T&, const dds_sample_info_t&>) {
        f(sample, info);
      } else {
        f(sample);
      }
      ++valid;
    }
    if (const dds_return_t rc = guard.release(); rc < 0) {
      return rc;
    }
    if (static_cast<std::uint32_t>(n) < batch) {
      return valid;
    }
  }
}

template <typename T>
dds_return_t Reader<T>::take(std::vector<T>& out, std::vector<dds_sample_info_t>* infos) {
  static_assert(std::is_trivially_copyable_v<T>, "take() copies samples by value");
  if (!fixed_size_) {
    detail::throw_not_fixed_size(topic_name_);
  }
  out.clear();
  if (infos != nullptr) {
    infos->clear();
  }
  return take_with([&](const T& sample, const dds_sample_info_t& info) {
    out.push_back(sample);
    if (infos != nullptr) {
      infos->push_back(info);
    }
  });
}

}  // namespace armada::dds
