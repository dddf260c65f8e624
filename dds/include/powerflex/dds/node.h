#pragma once
// A small wrapper around one Fast DDS participant for the powerflex processes: QoS comes from
// the XML profile file (deploy/qos/powerflex_profiles.xml), topics are named
// "<prefix>/<name>", entities are created in constructors that throw naming the entity that
// failed, and everything is deleted in the destructor (delete_contained_entities).
//
// Data arrival wakes one condition variable (Wait()), so a process's main loop sleeps until
// any reader has data, a timeout passes or Stop() is called. Listener callbacks never throw.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/ContentFilteredTopic.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <spdlog/spdlog.h>

#include "powerflex/idl/conversion.h"
#include "powerflex/idl/inbox.h"
#include "powerflex/idl/wire.h"
#include "powerflex/runtime/suspension.h"

namespace powerflex::dds {

namespace fdds = eprosima::fastdds::dds;

struct NodeOptions {
  int domain_id = 0;                    ///< [0, 232]
  std::string topic_prefix = "powerflex";
  std::string profiles_file;            ///< Fast DDS XML profiles; empty: the installed default
  std::string participant_profile = idl::kParticipantProfile;
  std::string name = "powerflex";       ///< participant name (role-id), shown in discovery
  /// If set, and at level debug, the domain's other participants joining and leaving are
  /// logged ("peer <name> <guid prefix> joined / left / dropped (lease expired)"), and their
  /// endpoints found and removed. Debug only: any participant, an unauthenticated one on a
  /// secured domain too, would otherwise put lines of its choosing in the log (the names are
  /// reduced to printable ASCII).
  std::shared_ptr<spdlog::logger> log;
  /// Readers also match writers of partition idl::kServedPartition (besides the default one):
  /// the inputs and models of the jobs a service serves after they ended. Controllers and
  /// clients set it; a worker does not, so it never receives an ended job's R(k).
  bool read_served = false;
};

/// The profile file bundled with the sources or the installation.
std::string DefaultProfilesFile();

/// From now on, a Node being destroyed deletes its endpoints (their peers unmatch them at once)
/// but keeps its participant until the process ends by ExitKeepingParticipants, which sends no
/// DISPOSE of it. Why: Fast DDS 2.9.1 can abort a peer that receives a participant's DISPOSE
/// at the instant its lease timer for that participant fires (PDP.cpp:1140, docs/fastdds.md).
/// Without the DISPOSE the peers drop the participant when its lease (20 s) expires, as they do
/// a killed process's, on the one thread where that race cannot happen. For processes only
/// (PrepareServiceProcess calls it): in a test binary the participants would pile up.
/// Also from now on, a Node watches for the process being suspended (runtime::SuspensionWatch)
/// for longer than its lease less one announcement period (19 s with the profiles' 20 s and
/// 1 s), after which a peer may have dropped it on one side only (docs/fastdds.md): it then
/// logs why and ends the process with runtime::kExitSuspended (75), for its supervisor
/// (systemd, compose, Kubernetes) to start it afresh, as after a crash.
void KeepParticipantsUntilExit();

/// If a participant was kept (above), ends the process with `code`: stdout and stderr flushed,
/// AddressSanitizer's leak check run (it would run at exit), then std::_Exit, which runs no
/// static destructor, so Fast DDS never deletes the participant. Otherwise returns.
void ExitKeepingParticipants(int code);

/// A printable id of the writer that sent a sample (its GUID).
std::string SenderOf(const fdds::SampleInfo& info);
/// The same id of a writer known by its instance handle (a matched status's
/// last_publication_handle).
std::string SenderOf(const eprosima::fastrtps::rtps::InstanceHandle_t& writer);

class Node;

/// Typed writer. T is the generated struct, P its PubSubType.
template <class T>
class Writer final : public idl::Outbox<T> {
 public:
  explicit Writer(fdds::DataWriter* w) : writer_(w) {}
  /// false when the write failed (e.g. resource limits); never throws.
  bool Write(const T& sample) override { return writer_->write(const_cast<T*>(&sample)); }
  int Matched() const {
    fdds::PublicationMatchedStatus s;
    writer_->get_publication_matched_status(s);
    return s.current_count;
  }
  fdds::DataWriter* raw() { return writer_; }

 private:
  fdds::DataWriter* writer_;  // deleted by Node::DeleteWriter, else with the Node
};

/// How a reader's samples leave its DDS history (Node::MakeReader).
enum class Delivery {
  /// When the owner's loop calls Take.
  kPolled,
  /// As they arrive, on Fast DDS's thread, into a queue of at most the reader's max_samples
  /// that Take empties first (in arrival order; when the queue is full the rest wait in the
  /// reader). Why: a PREALLOCATED reader's slot stays resident at the largest sample it ever
  /// held, so the slots a reader uses cost the number of samples it held at once times the
  /// largest one sent; taken at once, a flood of large samples makes it use a few slots, not
  /// one per sample that arrived since the owner's last poll (issue 16, docs/fastdds.md
  /// "Memory").
  kOnArrival,
};

namespace internal {

/// The next valid sample of `reader`; false when there is none.
template <class T>
bool TakeNextValid(fdds::DataReader* reader, T* sample, std::string* sender) {
  fdds::SampleInfo info;
  while (reader->take_next_sample(sample, &info) == ReturnCode_t::RETCODE_OK) {
    if (!info.valid_data) continue;  // disposals and unregistrations
    if (sender != nullptr) *sender = SenderOf(info);
    return true;
  }
  return false;
}

/// The samples of a Delivery::kOnArrival reader taken as they arrived, and the writers that
/// left it; its listener. Owned by the Node (shared with the Reader), so that it outlives the
/// DataReader.
template <class T>
class Arrivals final : public fdds::DataReaderListener {
 public:
  Arrivals(std::size_t max_queued, std::function<void()> notify)
      : max_queued_(max_queued), notify_(std::move(notify)) {}

  /// Fast DDS calls this holding the reader's mutex, and Take holds mu_ while it takes from the
  /// reader (which takes that mutex), so this only tries mu_: while the owner takes, what
  /// arrived waits for that Take or the next arrival. Never throws.
  void on_data_available(fdds::DataReader* reader) override {
    try {
      std::unique_lock<std::mutex> lock(mu_, std::try_to_lock);
      while (lock.owns_lock() && queue_.size() < max_queued_) {
        Item item;
        if (!TakeNextValid(reader, &item.sample, &item.sender)) break;
        queue_.push_back(std::move(item));
      }
    } catch (...) {
      // Out of memory: what was not taken waits in the reader.
    }
    notify_();
  }

  /// A writer unmatched (deleted, or its participant gone): kept for TakeGone, at most
  /// kMaxGone of them (the oldest go first: a peer creating and deleting writers in a loop
  /// cannot make the list grow). Never throws.
  void on_subscription_matched(fdds::DataReader*,
                               const fdds::SubscriptionMatchedStatus& status) override {
    if (status.current_count_change >= 0) return;
    try {
      std::lock_guard<std::mutex> lock(gone_mu_);
      if (gone_.size() >= kMaxGone) gone_.pop_front();
      gone_.push_back(SenderOf(status.last_publication_handle));
    } catch (...) {
      // Out of memory: that writer's departure is not reported.
    }
    notify_();
  }

  std::vector<std::string> TakeGone() {
    std::lock_guard<std::mutex> lock(gone_mu_);
    std::vector<std::string> out(std::make_move_iterator(gone_.begin()),
                                 std::make_move_iterator(gone_.end()));
    gone_.clear();
    return out;
  }

  /// The oldest sample taken, else the next one in the reader.
  bool Take(fdds::DataReader* reader, T* sample, std::string* sender) {
    std::lock_guard<std::mutex> lock(mu_);
    if (queue_.empty()) return TakeNextValid(reader, sample, sender);
    *sample = std::move(queue_.front().sample);
    if (sender != nullptr) *sender = std::move(queue_.front().sender);
    queue_.pop_front();
    return true;
  }

  std::size_t queued() {
    std::lock_guard<std::mutex> lock(mu_);
    return queue_.size();
  }

 private:
  struct Item {
    T sample;
    std::string sender;
  };
  static constexpr std::size_t kMaxGone = 10000;
  const std::size_t max_queued_;
  const std::function<void()> notify_;
  std::mutex mu_;
  std::deque<Item> queue_;
  std::mutex gone_mu_;  // never held while calling into Fast DDS
  std::deque<std::string> gone_;
};

}  // namespace internal

/// Typed reader; samples are taken by the owner's loop (Take), from the reader itself or, with
/// Delivery::kOnArrival, from what was taken as it arrived.
template <class T>
class Reader final : public idl::Inbox<T> {
 public:
  explicit Reader(fdds::DataReader* r, std::shared_ptr<internal::Arrivals<T>> arrivals = nullptr)
      : reader_(r), arrivals_(std::move(arrivals)) {}
  /// Takes the next valid sample, in arrival order; false when there is none.
  bool Take(T* sample, std::string* sender = nullptr) override {
    if (arrivals_) return arrivals_->Take(reader_, sample, sender);
    return internal::TakeNextValid(reader_, sample, sender);
  }
  int Matched() const {
    fdds::SubscriptionMatchedStatus s;
    reader_->get_subscription_matched_status(s);
    return s.current_count;
  }
  /// With Delivery::kOnArrival, the writers that left this reader since the last call (their
  /// SenderOf ids); every sample they sent before is taken after this call. A kPolled reader
  /// reports none.
  std::vector<std::string> TakeGone() override {
    return arrivals_ ? arrivals_->TakeGone() : std::vector<std::string>{};
  }
  /// Samples taken on arrival and not yet by Take (0 for Delivery::kPolled).
  std::size_t queued() const { return arrivals_ ? arrivals_->queued() : 0; }
  fdds::DataReader* raw() { return reader_; }

 private:
  fdds::DataReader* reader_;
  std::shared_ptr<internal::Arrivals<T>> arrivals_;
};

class Node {
 public:
  /// Creates the participant (throws std::runtime_error naming what failed).
  explicit Node(const NodeOptions& options);
  ~Node();
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;

  /// The underlying participant (its GUID, for tests and diagnostics).
  fdds::DomainParticipant* participant() { return participant_; }

  /// Registers the type (once) and creates the topic "<prefix>/<spec.name>" (once). The type
  /// registered is idl::WireType<P> (wire.h): P whose deserialize() refuses, instead of
  /// throwing, a payload Fast CDR cannot decode.
  template <class P>
  fdds::Topic* TopicFor(const idl::TopicSpec& spec) {
    std::lock_guard<std::mutex> lock(mu_);
    const std::string name = idl::TopicName(options_.topic_prefix, spec.name);
    if (fdds::Topic* t = FindTopicLocked(name)) return t;
    fdds::TypeSupport type(new idl::WireType<P>());
    // No type information or TypeObject in the discovery data (PIDs 0x0075 TYPE_INFORMATION,
    // 0x0072 TYPE_OBJECT, 0x0069 TYPE_IDENTIFIER): Fast DDS 2.9.1 writes a TypeInformation
    // that Cyclone DDS 0.10 rejects as an invalid parameter list, so a participant of another
    // implementation matched no powerflex endpoint (docs/user-guide.md, "Foreign DDS
    // clients"). Endpoints then match by topic and type name. The content filter is not
    // affected: the DDSSQL filter factory looks the TypeObject up by type name in the local
    // TypeObjectFactory, which idl::RegisterTypeObjects() fills.
    type->auto_fill_type_information(false);
    type->auto_fill_type_object(false);
    if (participant_->find_type(type.get_type_name()).empty() &&
        type.register_type(participant_) != ReturnCode_t::RETCODE_OK) {
      throw std::runtime_error("cannot register type " + type.get_type_name());
    }
    fdds::Topic* t = participant_->create_topic(name, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    if (t == nullptr) throw std::runtime_error("cannot create topic " + name);
    topics_.push_back(t);
    return t;
  }

  /// A writer with the topic's profile; `adjust`, if given, changes its QoS first (tests only:
  /// the hostile peer keeps a shorter history than the service's writers). With a `group`
  /// name, the writer is made in that group's publisher (made with its first writer, in the
  /// default partition, unless MoveGroup made it first), so that the group's writers change
  /// partition together (MoveGroup);
  /// the group goes with its last writer (DeleteWriter). Not thread-safe: one thread makes and
  /// deletes a Node's writers.
  template <class T, class P>
  std::unique_ptr<Writer<T>> MakeWriter(const idl::TopicSpec& spec,
                                        const std::function<void(fdds::DataWriterQos&)>& adjust = {},
                                        const std::string& group = "") {
    fdds::Topic* topic = TopicFor<P>(spec);
    fdds::Publisher* publisher = group.empty() ? publisher_ : GroupPublisher(group);
    fdds::DataWriterQos qos;
    if (publisher->get_datawriter_qos_from_profile(spec.writer_profile, qos) !=
        ReturnCode_t::RETCODE_OK) {
      throw std::runtime_error(std::string("no data writer profile ") + spec.writer_profile +
                               " for topic " + spec.name);
    }
    if (adjust) adjust(qos);
    // Writer-side content filtering off, so that readers filter their own samples (a worker
    // receives every task and keeps those addressed to it). Fast DDS 2.9 evaluates a filtered
    // reader's filter inside DataWriter::write, racing with that reader's removal ("DataWriter
    // race condition" in the Fast DDS content filter docs; eProsima/Fast-DDS#4878): the
    // coordinator crashed (SEGV in ReaderFilterCollection::update_filter_info) writing a task
    // while a killed worker's reader was being unmatched. The setting has no XML form.
    qos.writer_resource_limits().reader_filters_allocation.maximum = 0;
    fdds::DataWriter* w = publisher->create_datawriter(topic, qos);
    if (w == nullptr) {
      DropGroupIfEmpty(publisher);
      throw std::runtime_error(std::string("cannot create data writer for topic ") + spec.name +
                               " with profile " + spec.writer_profile);
    }
    return std::make_unique<Writer<T>>(w);
  }

  /// Deletes a writer made by MakeWriter now (its readers unmatch it, and what it kept for late
  /// joiners is freed); false, with the writer kept, if Fast DDS refused.
  template <class T>
  bool DeleteWriter(std::unique_ptr<Writer<T>> writer) {
    if (writer == nullptr) return true;
    fdds::Publisher* publisher = const_cast<fdds::Publisher*>(writer->raw()->get_publisher());
    if (publisher->delete_datawriter(writer->raw()) != ReturnCode_t::RETCODE_OK) {
      writer.release();  // still owned by the publisher, deleted with the Node
      return false;
    }
    DropGroupIfEmpty(publisher);
    return true;
  }

  /// Moves every writer of `group` (MakeWriter) from the default partition into `partition`,
  /// at once and for good: each announces its new partition, and the readers of a subscriber
  /// that is not in it unmatch it (a late joiner never matches it), while those that are keep
  /// what they received. A group that has no writer yet is made in `partition`: its writers
  /// are never announced in the default one (the group still goes with its last writer). A
  /// group already there: nothing is announced again. False if Fast DDS refused.
  bool MoveGroup(const std::string& group, const std::string& partition);
  /// The writer groups that exist (tests).
  std::size_t group_count() const { return groups_.size(); }

  /// A reader; with a non-empty worker_id filter, only tasks addressed to that worker.
  /// `adjust`, if given, changes the profile's QoS first (tests only: a peer's reader that
  /// holds one sample and never takes).
  template <class T, class P>
  std::unique_ptr<Reader<T>> MakeReader(
      const idl::TopicSpec& spec, const std::string& worker_filter = "",
      Delivery delivery = Delivery::kPolled,
      const std::function<void(fdds::DataReaderQos&)>& adjust = {}) {
    fdds::Topic* topic = TopicFor<P>(spec);
    fdds::TopicDescription* desc = topic;
    if (!worker_filter.empty()) {
      const std::string name =
          idl::TopicName(options_.topic_prefix, spec.name) + "/for/" + worker_filter;
      fdds::ContentFilteredTopic* cft = participant_->create_contentfilteredtopic(
          name, topic, idl::kTaskFilterExpression, {idl::TaskFilterParameter(worker_filter)});
      if (cft == nullptr) throw std::runtime_error("cannot create content filter " + name);
      desc = cft;
    }
    std::shared_ptr<internal::Arrivals<T>> arrivals;
    fdds::DataReaderListener* listener = &listener_;
    if (delivery == Delivery::kOnArrival) {
      fdds::DataReaderQos qos;
      if (subscriber_->get_datareader_qos_from_profile(spec.reader_profile, qos) !=
          ReturnCode_t::RETCODE_OK) {
        throw std::runtime_error(std::string("no data reader profile ") + spec.reader_profile +
                                 " for topic " + spec.name);
      }
      const std::int32_t max = qos.resource_limits().max_samples;
      arrivals = std::make_shared<internal::Arrivals<T>>(
          max > 0 ? static_cast<std::size_t>(max) : std::size_t{1000}, [this] { Notify(); });
      listener = arrivals.get();
      std::lock_guard<std::mutex> lock(mu_);
      arrivals_.push_back(arrivals);
    }
    const fdds::StatusMask mask =
        delivery == Delivery::kOnArrival
            ? fdds::StatusMask::data_available() << fdds::StatusMask::subscription_matched()
            : fdds::StatusMask::data_available();
    fdds::DataReader* r = nullptr;
    if (adjust) {
      fdds::DataReaderQos qos;
      if (subscriber_->get_datareader_qos_from_profile(spec.reader_profile, qos) ==
          ReturnCode_t::RETCODE_OK) {
        adjust(qos);
        r = subscriber_->create_datareader(desc, qos, listener, mask);
      }
    } else {
      r = subscriber_->create_datareader_with_profile(desc, spec.reader_profile, listener, mask);
    }
    if (r == nullptr) {
      throw std::runtime_error(std::string("cannot create data reader for topic ") + spec.name +
                               " with profile " + spec.reader_profile);
    }
    return std::make_unique<Reader<T>>(r, std::move(arrivals));
  }

  /// Sleeps until data arrives on any reader, `timeout` passes or Stop() is called.
  void Wait(std::chrono::milliseconds timeout);
  void Stop();
  bool stopped() const { return stop_.load(); }
  const NodeOptions& options() const { return options_; }

 private:
  class Listener : public fdds::DataReaderListener {
   public:
    explicit Listener(Node* node) : node_(node) {}
    void on_data_available(fdds::DataReader*) override { node_->Notify(); }

   private:
    Node* node_;
  };
  /// Logs discovery events (NodeOptions::log); called on Fast DDS's threads, never throws.
  class PeerListener : public fdds::DomainParticipantListener {
   public:
    explicit PeerListener(std::shared_ptr<spdlog::logger> log) : log_(std::move(log)) {}
    void on_participant_discovery(fdds::DomainParticipant*,
                                  eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override;
    void on_subscriber_discovery(fdds::DomainParticipant*,
                                 eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override;
    void on_publisher_discovery(fdds::DomainParticipant*,
                                eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override;

   private:
    void LogEndpoint(const char* kind, const std::string& topic,
                     const eprosima::fastrtps::rtps::GUID_t& guid, bool found);
    std::shared_ptr<spdlog::logger> log_;
  };
  void Notify();
  fdds::Topic* FindTopicLocked(const std::string& name);
  /// The publisher of a writer group, made if it is new (throws if Fast DDS refuses).
  fdds::Publisher* GroupPublisher(const std::string& group);
  /// Deletes a group's publisher once it has no writer; the default publisher stays.
  void DropGroupIfEmpty(fdds::Publisher* publisher);

  NodeOptions options_;
  std::unique_ptr<runtime::SuspensionWatch> suspension_watch_;  // service processes only
  std::unique_ptr<PeerListener> peer_listener_;  // outlives the participant (kept ones too)
  fdds::DomainParticipant* participant_ = nullptr;
  fdds::Publisher* publisher_ = nullptr;
  fdds::Subscriber* subscriber_ = nullptr;
  std::map<std::string, fdds::Publisher*> groups_;  // MakeWriter's groups, by name
  std::vector<fdds::Topic*> topics_;
  Listener listener_{this};
  /// The listeners of the Delivery::kOnArrival readers; they outlive the readers (~Node
  /// deletes the readers first).
  std::vector<std::shared_ptr<fdds::DataReaderListener>> arrivals_;
  std::mutex mu_;
  std::mutex wait_mu_;
  std::condition_variable cv_;
  bool pending_ = false;
  std::atomic<bool> stop_{false};
};

}  // namespace powerflex::dds
