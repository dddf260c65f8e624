// powerflex-security-probe: one Fast DDS participant, created from a given profiles file (the
// secured per-role files of deploy/security/make-pki.sh, or the plain one), with one data writer
// or one data reader on one powerflex topic, reporting what DDS Security allowed. Used by
// tests/security/security_test.sh; it does not use the powerflex processes' code, only the
// generated message types (so it matches their endpoints) and the topic/profile names.
//
//   powerflex-security-probe --qos FILE --domain D --prefix P --topic NAME write|read
//                            [--wait S] [--matches N] [--count N]
//   powerflex-security-probe --qos FILE --domain D --prefix P intrude [--wait S] [--no-write]
//
//   write: creates a writer on "<P>/<NAME>" with the topic's writer profile, waits up to S s
//          for N matched readers, writes --count default samples (keys 0..count-1) and waits
//          for their acknowledgment.
//   read:  creates a reader with the topic's reader profile and waits up to S s for --count
//          samples.
//   intrude: for S s (or until SIGINT/SIGTERM), a writer and a reader on every powerflex topic
//          (the topic's profiles) and a participant listener that records every participant,
//          writer and reader discovery (Fast DDS's discovery callbacks, fed by the builtin
//          SPDP/SEDP topics); unless --no-write, one sample on every topic every 100 ms (job
//          ids "probe<i>", worker ids "probe<i>", keys counting up). Then prints
//          "participants: N" and one "participant: NAME GUIDPREFIX" line per remote participant,
//          "endpoints: N" and one "endpoint: writer|reader TOPIC" line per remote endpoint,
//          "writers: N created", "readers: N created", "matched readers: N" (of its writers,
//          ever), "matched writers: N" (of its readers, ever), "written: N", "samples: N"
//          (received) and exits 0 (a writer or reader refused by access control is reported
//          and skipped). Other probes (participants named "security-probe", as this one is)
//          are left out of the endpoint and match counts and of the samples, as is the probe's
//          own participant (its local endpoints, its writers matching its readers) (so that two
//          intruders beside each other report only what the others gave them); their endpoints
//          and matches are counted apart ("probe endpoints: N", "probe matches: N",
//          "probe samples: N").
//
// Prints one "key: value" line per fact (participant, writer/reader, matched = writers/readers
// ever matched, written/samples)
// and exits 0 when it did what was asked, 3 when the participant could not be created, 4 when
// the writer/reader could not be created (e.g. refused by access control), 5 when fewer than N
// readers/writers matched or fewer samples arrived within S s (or before SIGINT/SIGTERM, which
// end the wait early), 2 on bad usage.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <functional>
#include <memory>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "powerflex/dds/log.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"

namespace {

namespace fdds = eprosima::fastdds::dds;
namespace msg = powerflex::msg;
namespace idl = powerflex::idl;
using Clock = std::chrono::steady_clock;

std::atomic<bool> g_stop{false};
extern "C" void HandleStopSignal(int) { g_stop.store(true); }

struct Options {
  std::string qos_file;
  int domain = -1;
  std::string prefix;
  std::string topic;
  std::string mode;  // write | read
  double wait_s = 10.0;
  int matches = 1;
  int count = 1;
  bool no_write = false;
};

[[noreturn]] void Usage(const std::string& why) {
  std::fprintf(stderr,
               "powerflex-security-probe: %s\nusage: powerflex-security-probe --qos FILE "
               "--domain D --prefix P --topic NAME write|read [--wait S] [--matches N] "
               "[--count N]\n       powerflex-security-probe --qos FILE --domain D --prefix P "
               "intrude [--wait S] [--no-write]\n",
               why.c_str());
  std::exit(2);
}

Options Parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Usage(a + " needs a value");
      return argv[++i];
    };
    auto number = [&](const std::string& v) {
      try {
        size_t used = 0;
        const double d = std::stod(v, &used);
        if (used != v.size()) throw std::invalid_argument(v);
        return d;
      } catch (const std::exception&) {
        Usage(a + " '" + v + "': expected a number");
      }
    };
    if (a == "--qos") {
      o.qos_file = value();
    } else if (a == "--domain") {
      o.domain = static_cast<int>(number(value()));
    } else if (a == "--prefix") {
      o.prefix = value();
    } else if (a == "--topic") {
      o.topic = value();
    } else if (a == "--wait") {
      o.wait_s = number(value());
    } else if (a == "--matches") {
      o.matches = static_cast<int>(number(value()));
    } else if (a == "--count") {
      o.count = static_cast<int>(number(value()));
    } else if (a == "--no-write") {
      o.no_write = true;
    } else if (a == "write" || a == "read" || a == "intrude") {
      o.mode = a;
    } else {
      Usage("unknown argument '" + a + "'");
    }
  }
  if (o.qos_file.empty()) Usage("--qos is required");
  if (o.domain < 0 || o.domain > 232) Usage("--domain must be in [0, 232]");
  if (!idl::IsValidId(o.prefix)) Usage("--prefix must be 1-64 characters of [A-Za-z0-9._-]");
  if (o.mode.empty()) Usage("write, read or intrude is required");
  if (o.mode != "intrude" && o.topic.empty()) Usage("--topic is required for write and read");
  if (o.wait_s < 0 || o.matches < 0 || o.count < 0 || o.count > 1000) {
    Usage("--wait, --matches >= 0 and --count in [0, 1000] expected");
  }
  return o;
}

// The generated type of each topic, and a function that writes sample number i of it.
struct TopicType {
  const idl::TopicSpec* spec;
  std::function<fdds::TopicDataType*()> make;
  std::function<bool(fdds::DataWriter*, int)> write;
  std::function<bool(fdds::DataReader*)> take;
  /// Takes every sample there is, appending the handle of the writer of each.
  std::function<void(fdds::DataReader*, std::vector<fdds::InstanceHandle_t>*)> take_all;
};

template <class T, class P>
TopicType Typed(const idl::TopicSpec& spec, std::function<void(T*, int)> fill) {
  return {&spec, [] { return new P(); },
          [fill](fdds::DataWriter* w, int i) {
            T sample;
            fill(&sample, i);
            return w->write(&sample);
          },
          [](fdds::DataReader* r) {
            T sample;
            fdds::SampleInfo info;
            return r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK &&
                   info.valid_data;
          },
          [](fdds::DataReader* r, std::vector<fdds::InstanceHandle_t>* writers) {
            T sample;
            fdds::SampleInfo info;
            while (r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
              if (info.valid_data) writers->push_back(info.publication_handle);
            }
          }};
}

TopicType ForTopic(const std::string& name) {
  const std::string job = "probe";
  if (name == idl::kJobTopic.name) {
    return Typed<msg::JobSpec, msg::JobSpecPubSubType>(
        idl::kJobTopic, [job](msg::JobSpec* m, int i) { m->job_id(job + std::to_string(i)); });
  }
  if (name == idl::kReachTopic.name) {
    return Typed<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(
        idl::kReachTopic, [job](msg::ReachLayerMsg* m, int i) {
          m->job_id(job);
          m->step(i);
        });
  }
  if (name == idl::kTaskTopic.name) {
    return Typed<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic,
                                                       [job](msg::TaskMsg* m, int i) {
                                                         m->job_id(job);
                                                         m->worker_id("w1");
                                                         m->task_id(static_cast<std::uint64_t>(i));
                                                       });
  }
  if (name == idl::kResultTopic.name) {
    return Typed<msg::ResultMsg, msg::ResultMsgPubSubType>(
        idl::kResultTopic, [job](msg::ResultMsg* m, int i) {
          m->job_id(job);
          m->task_id(static_cast<std::uint64_t>(i));
        });
  }
  if (name == idl::kModelTopic.name) {
    return Typed<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic,
                                                         [job](msg::ModelMsg* m, int i) {
                                                           m->job_id(job);
                                                           m->step(i);
                                                           m->version(1);
                                                         });
  }
  if (name == idl::kWorkerStatusTopic.name) {
    return Typed<msg::WorkerStatusMsg, msg::WorkerStatusMsgPubSubType>(
        idl::kWorkerStatusTopic,
        [](msg::WorkerStatusMsg* m, int i) { m->worker_id("probe" + std::to_string(i)); });
  }
  if (name == idl::kJobProgressTopic.name) {
    return Typed<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(
        idl::kJobProgressTopic,
        [job](msg::JobProgressMsg* m, int i) { m->job_id(job + std::to_string(i)); });
  }
  if (name == idl::kJobRequestTopic.name) {
    return Typed<msg::JobRequestMsg, msg::JobRequestMsgPubSubType>(
        idl::kJobRequestTopic,
        [job](msg::JobRequestMsg* m, int i) { m->job_id(job + std::to_string(i)); });
  }
  Usage("--topic '" + name + "': not a powerflex topic (conversion.h kAllTopics)");
}

bool WaitUntil(double seconds, const std::function<bool()>& done) {
  const auto deadline = Clock::now() + std::chrono::duration<double>(seconds);
  while (!done()) {
    if (Clock::now() >= deadline || g_stop.load()) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return true;
}

// What the intruder's participant learns through discovery (Fast DDS's listener threads).
class DiscoveryLog : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(
      fdds::DomainParticipant*,
      eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using S = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
    if (info.status != S::DISCOVERED_PARTICIPANT) return;
    const std::string name = info.info.m_participantName.c_str();
    std::lock_guard<std::mutex> lock(mu_);
    if (name == kProbeName) {
      probes_.insert(GuidText(info.info.m_guid.guidPrefix));
    } else {
      participants_.insert(name + " " + GuidText(info.info.m_guid.guidPrefix));
    }
  }
  static constexpr const char* kProbeName = "security-probe";
  void on_publisher_discovery(fdds::DomainParticipant*,
                              eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::WriterDiscoveryInfo::DISCOVERED_WRITER) return;
    Endpoint("writer " + std::string(info.info.topicName().c_str()), info.info.guid().guidPrefix);
  }
  void on_subscriber_discovery(fdds::DomainParticipant*,
                               eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ReaderDiscoveryInfo::DISCOVERED_READER) return;
    Endpoint("reader " + std::string(info.info.topicName().c_str()), info.info.guid().guidPrefix);
  }
  // Is this remote entity (an instance handle of a match or a sample's writer) another
  // probe's? Asked at the end: a participant's discovery callback may come after its endpoints'.
  bool IsProbe(const fdds::InstanceHandle_t& handle) const {
    return IsProbe(eprosima::fastrtps::rtps::iHandle2GUID(handle).guidPrefix);
  }
  bool IsProbe(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) const {
    std::lock_guard<std::mutex> lock(mu_);
    return probes_.count(GuidText(prefix)) != 0;
  }
  // The probe's own participant: Fast DDS reports its local endpoints to the listener too, and
  // its writers match its own readers; none of that counts.
  void SetSelf(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) {
    std::lock_guard<std::mutex> lock(mu_);
    self_ = GuidText(prefix);
  }
  bool IsSelf(const fdds::InstanceHandle_t& handle) const {
    return IsSelf(eprosima::fastrtps::rtps::iHandle2GUID(handle).guidPrefix);
  }
  bool IsSelf(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) const {
    std::lock_guard<std::mutex> lock(mu_);
    return GuidText(prefix) == self_;
  }
  // The endpoints of participants other than probes, and how many of probes there were.
  std::set<std::string> endpoints(int* of_probes) const {
    std::set<std::string> out;
    *of_probes = 0;
    for (const auto& [what, prefix] : Endpoints()) {
      if (IsSelf(prefix)) continue;
      if (IsProbe(prefix)) {
        ++*of_probes;
      } else {
        out.insert(what);
      }
    }
    return out;
  }
  std::set<std::string> participants() const {
    std::lock_guard<std::mutex> lock(mu_);
    return participants_;
  }

 private:
  static std::string GuidText(const eprosima::fastrtps::rtps::GuidPrefix_t& p) {
    std::string out;
    char hex[3];
    for (auto b : p.value) {
      std::snprintf(hex, sizeof hex, "%02x", static_cast<unsigned>(b));
      out += hex;
    }
    return out;
  }
  void Endpoint(const std::string& what, const eprosima::fastrtps::rtps::GuidPrefix_t& prefix) {
    std::lock_guard<std::mutex> lock(mu_);
    endpoints_.emplace_back(what, prefix);
  }
  std::vector<std::pair<std::string, eprosima::fastrtps::rtps::GuidPrefix_t>> Endpoints() const {
    std::lock_guard<std::mutex> lock(mu_);
    return endpoints_;
  }
  mutable std::mutex mu_;
  std::set<std::string> participants_;
  std::vector<std::pair<std::string, eprosima::fastrtps::rtps::GuidPrefix_t>> endpoints_;
  std::set<std::string> probes_;  ///< GUID prefixes of other probes' participants
  std::string self_;
};

// Matches of the intruder's writers and readers, those with other probes apart.
class MatchLog : public fdds::DataWriterListener, public fdds::DataReaderListener {
 public:
  void on_publication_matched(fdds::DataWriter*,
                              const fdds::PublicationMatchedStatus& st) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (st.current_count_change > 0) readers_.push_back(st.last_subscription_handle);
  }
  void on_subscription_matched(fdds::DataReader*,
                               const fdds::SubscriptionMatchedStatus& st) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (st.current_count_change > 0) writers_.push_back(st.last_publication_handle);
  }
  // Matched remote readers / writers ever, those of other probes apart (*probes).
  int readers(const DiscoveryLog& d, int* probes) const { return Count(readers_, d, probes); }
  int writers(const DiscoveryLog& d, int* probes) const { return Count(writers_, d, probes); }

 private:
  int Count(const std::vector<fdds::InstanceHandle_t>& v, const DiscoveryLog& d,
            int* probes) const {
    std::lock_guard<std::mutex> lock(mu_);
    int n = 0;
    for (const auto& h : v) {
      if (!d.IsSelf(h)) ++(d.IsProbe(h) ? *probes : n);
    }
    return n;
  }
  mutable std::mutex mu_;
  std::vector<fdds::InstanceHandle_t> readers_;
  std::vector<fdds::InstanceHandle_t> writers_;
};

// The intrude mode (see the header): every topic, discovery recorded, samples sent.
int Intrude(const Options& o, fdds::DomainParticipantFactory* factory,
            const fdds::DomainParticipantQos& qos) {
  DiscoveryLog log;
  MatchLog matches;
  // StatusMask::none(): the discovery callbacks are called whatever the mask; a mask with
  // data_on_readers would swallow the readers' data (shared/FASTDDS_NOTES.md).
  fdds::DomainParticipant* participant = factory->create_participant(
      static_cast<fdds::DomainId_t>(o.domain), qos, &log, fdds::StatusMask::none());
  if (participant == nullptr) {
    std::printf("participant: refused\n");
    return 3;
  }
  log.SetSelf(participant->guid().guidPrefix);
  std::printf("participant: created\n");
  std::fflush(stdout);
  fdds::Publisher* pub = participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  fdds::Subscriber* sub = participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  struct Endpoints {
    TopicType type;
    fdds::DataWriter* writer = nullptr;
    fdds::DataReader* reader = nullptr;
  };
  std::vector<Endpoints> all;
  int writers = 0;
  int readers = 0;
  for (const idl::TopicSpec& spec : idl::kAllTopics) {
    Endpoints e{ForTopic(spec.name)};
    fdds::TypeSupport ts(e.type.make());
    ts.register_type(participant);
    const std::string name = idl::TopicName(o.prefix, spec.name);
    fdds::Topic* topic =
        participant->create_topic(name, ts.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    if (topic == nullptr) {
      std::printf("topic: refused (%s)\n", name.c_str());
      continue;
    }
    // Listeners for the matches only (a reader listener with data_available would be called
    // for the data, which the loop below takes).
    if (pub != nullptr) {
      e.writer = pub->create_datawriter_with_profile(topic, spec.writer_profile, &matches,
                                                     fdds::StatusMask::publication_matched());
    }
    if (sub != nullptr) {
      e.reader = sub->create_datareader_with_profile(topic, spec.reader_profile, &matches,
                                                     fdds::StatusMask::subscription_matched());
    }
    if (e.writer == nullptr) std::printf("writer: refused (%s)\n", name.c_str());
    if (e.reader == nullptr) std::printf("reader: refused (%s)\n", name.c_str());
    writers += e.writer != nullptr ? 1 : 0;
    readers += e.reader != nullptr ? 1 : 0;
    all.push_back(e);
  }
  std::printf("writers: %d created\nreaders: %d created\n", writers, readers);
  std::fflush(stdout);
  int written = 0;
  std::vector<fdds::InstanceHandle_t> senders;  // the writer of each sample received
  int round = 0;
  const auto deadline = Clock::now() + std::chrono::duration<double>(o.wait_s);
  while (Clock::now() < deadline && !g_stop.load()) {
    for (Endpoints& e : all) {
      if (e.writer != nullptr && !o.no_write) written += e.type.write(e.writer, round) ? 1 : 0;
      if (e.reader != nullptr) {
        e.type.take_all(e.reader, &senders);
      }
    }
    ++round;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  int probe_matches = 0;
  int probe_endpoints = 0;
  int probe_samples = 0;
  const int matched_readers = matches.readers(log, &probe_matches);
  const int matched_writers = matches.writers(log, &probe_matches);
  int samples = 0;
  for (const auto& h : senders) {
    if (!log.IsSelf(h)) ++(log.IsProbe(h) ? probe_samples : samples);
  }
  const auto parts = log.participants();
  const auto ends = log.endpoints(&probe_endpoints);
  std::printf("participants: %zu\n", parts.size());
  for (const auto& p : parts) std::printf("participant: %s\n", p.c_str());
  std::printf("endpoints: %zu\n", ends.size());
  for (const auto& e : ends) std::printf("endpoint: %s\n", e.c_str());
  std::printf("matched readers: %d\nmatched writers: %d\nwritten: %d\nsamples: %d\n",
              matched_readers, matched_writers, written, samples);
  std::printf("probe endpoints: %d\nprobe matches: %d\nprobe samples: %d\n", probe_endpoints,
              probe_matches, probe_samples);
  std::fflush(stdout);
  participant->delete_contained_entities();
  factory->delete_participant(participant);
  return 0;
}

int Run(const Options& o) {
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(o.qos_file) != ReturnCode_t::RETCODE_OK) {
    std::fprintf(stderr, "cannot load the profiles file %s\n", o.qos_file.c_str());
    return 2;
  }
  idl::RegisterTypeObjects();
  fdds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(idl::kParticipantProfile, qos) !=
      ReturnCode_t::RETCODE_OK) {
    std::fprintf(stderr, "no participant profile %s in %s\n", idl::kParticipantProfile,
                 o.qos_file.c_str());
    return 2;
  }
  qos.name("security-probe");
  if (o.mode == "intrude") return Intrude(o, factory, qos);
  const TopicType type = ForTopic(o.topic);
  fdds::DomainParticipant* participant = factory->create_participant(
      static_cast<fdds::DomainId_t>(o.domain), qos, nullptr, fdds::StatusMask::none());
  if (participant == nullptr) {
    std::printf("participant: refused\n");
    return 3;
  }
  std::printf("participant: created\n");
  std::fflush(stdout);
  int rc = 0;
  {
    fdds::TypeSupport ts(type.make());
    ts.register_type(participant);
    const std::string topic_name = idl::TopicName(o.prefix, type.spec->name);
    fdds::Topic* topic =
        participant->create_topic(topic_name, ts.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    if (topic == nullptr) {
      std::printf("topic: refused\n");
      rc = 4;
    } else if (o.mode == "write") {
      fdds::Publisher* pub = participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
      fdds::DataWriter* w =
          pub == nullptr ? nullptr
                         : pub->create_datawriter_with_profile(topic, type.spec->writer_profile);
      if (w == nullptr) {
        std::printf("writer: refused (%s)\n", topic_name.c_str());
        rc = 4;
      } else {
        std::printf("writer: created (%s)\n", topic_name.c_str());
        std::fflush(stdout);
        fdds::PublicationMatchedStatus st;
        const bool matched = WaitUntil(o.wait_s, [&] {
          w->get_publication_matched_status(st);
          return st.current_count >= o.matches;
        });
        std::printf("matched: %d\n", st.total_count);
        int written = 0;
        for (int i = 0; i < o.count; ++i) written += type.write(w, i) ? 1 : 0;
        const bool acked = w->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(o.wait_s)) ==
                           ReturnCode_t::RETCODE_OK;
        std::printf("written: %d\nacknowledged: %s\n", written, acked ? "yes" : "no");
        if (!matched || written != o.count) rc = 5;
      }
    } else {
      fdds::Subscriber* sub = participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
      fdds::DataReader* r =
          sub == nullptr ? nullptr
                         : sub->create_datareader_with_profile(topic, type.spec->reader_profile);
      if (r == nullptr) {
        std::printf("reader: refused (%s)\n", topic_name.c_str());
        rc = 4;
      } else {
        std::printf("reader: created (%s)\n", topic_name.c_str());
        std::fflush(stdout);
        int samples = 0;
        fdds::SubscriptionMatchedStatus st;
        const bool got = WaitUntil(o.wait_s, [&] {
          while (type.take(r)) ++samples;
          return samples >= o.count;
        });
        r->get_subscription_matched_status(st);
        std::printf("matched: %d\nsamples: %d\n", st.total_count, samples);
        if (!got || st.total_count < o.matches) rc = 5;
      }
    }
  }
  std::fflush(stdout);
  participant->delete_contained_entities();
  factory->delete_participant(participant);
  return rc;
}

}  // namespace

int main(int argc, char** argv) {
  // SIGINT / SIGTERM end the wait early; the probe still reports what it saw and cleans up.
  std::signal(SIGINT, HandleStopSignal);
  std::signal(SIGTERM, HandleStopSignal);
  // Fast DDS's own log (e.g. the access-control error of a refused writer, from its own
  // thread) goes to stderr: its default consumer wrote it to stdout, into the middle of the
  // probe's report lines (security_permissions failed on that in a full test run).
  powerflex::dds::RouteFastDdsLogToStderr();
  try {
    return Run(Parse(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "powerflex-security-probe: %s\n", e.what());
    return 1;
  }
}
