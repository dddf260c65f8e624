#include "powerflex/dds/node.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <sstream>
#include <vector>

#if defined(__SANITIZE_ADDRESS__)
#define POWERFLEX_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define POWERFLEX_ASAN 1
#endif
#endif
#if defined(POWERFLEX_ASAN)
#include <sanitizer/lsan_interface.h>
#endif

#include <fastdds/rtps/common/Guid.h>

#include "powerflex/runtime/cli.h"
#include "powerflex/runtime/signals.h"

namespace powerflex::dds {

std::string DefaultProfilesFile() {
  if (const char* env = std::getenv("POWERFLEX_QOS_FILE"); env != nullptr && *env != '\0') {
    return env;
  }
  const std::filesystem::path installed =
      std::filesystem::path(POWERFLEX_INSTALL_QOS_DIR) / "powerflex_profiles.xml";
  if (std::filesystem::exists(installed)) return installed.string();
  return std::string(POWERFLEX_SOURCE_QOS_DIR) + "/powerflex_profiles.xml";
}

std::string SenderOf(const fdds::SampleInfo& info) {
  std::ostringstream os;
  os << info.sample_identity.writer_guid();
  return os.str();
}

std::string SenderOf(const eprosima::fastrtps::rtps::InstanceHandle_t& writer) {
  std::ostringstream os;
  os << eprosima::fastrtps::rtps::iHandle2GUID(writer);
  return os.str();
}

namespace {

std::mutex kept_mu;
bool keep_participants = false;
std::vector<fdds::DomainParticipant*> kept;  // never deleted: the process ends with them

// Ends the process with `code` now: stdout and stderr flushed, AddressSanitizer's leak check
// run (it would run at exit), then std::_Exit: no static destructor, no participant DISPOSE.
[[noreturn]] void ExitNow(int code) {
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
#if defined(POWERFLEX_ASAN)
  __lsan_do_leak_check();  // exits with ASan's exit code if there is a leak
#endif
  std::_Exit(code);
}

double Seconds(const eprosima::fastrtps::Duration_t& d) {
  return d.seconds + d.nanosec * 1e-9;
}

}  // namespace

Node::Node(const NodeOptions& options) : options_(options) {
  if (options_.domain_id < 0 || options_.domain_id > 232) {
    throw std::runtime_error("domain id " + std::to_string(options_.domain_id) +
                             " outside [0, 232]");
  }
  if (!idl::IsValidId(options_.topic_prefix)) {
    throw std::runtime_error("topic prefix '" + options_.topic_prefix +
                             "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  const std::string file =
      options_.profiles_file.empty() ? DefaultProfilesFile() : options_.profiles_file;
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(file) != ReturnCode_t::RETCODE_OK) {
    throw std::runtime_error("cannot load the Fast DDS profiles file " + file);
  }
  idl::RegisterTypeObjects();
  fdds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(options_.participant_profile, qos) !=
      ReturnCode_t::RETCODE_OK) {
    throw std::runtime_error("no participant profile '" + options_.participant_profile + "' in " +
                             file);
  }
  qos.name(options_.name);
  if (options_.log) peer_listener_ = std::make_unique<PeerListener>(options_.log);
  // Discovery callbacks are not status-masked; StatusMask::none() keeps every reader and
  // writer status with the endpoints' own listeners.
  participant_ = factory->create_participant(static_cast<fdds::DomainId_t>(options_.domain_id),
                                             qos, peer_listener_.get(), fdds::StatusMask::none());
  if (participant_ == nullptr) {
    throw std::runtime_error("cannot create the DDS participant (domain " +
                             std::to_string(options_.domain_id) + ", profile " +
                             options_.participant_profile + ")");
  }
  // A service process suspended for longer than its peers may wait before they drop it
  // (lease less one announcement period) exits, for its supervisor to start it afresh.
  const auto& disc = qos.wire_protocol().builtin.discovery_config;
  const double silence_s =
      Seconds(disc.leaseDuration) - Seconds(disc.leaseDuration_announcementperiod);
  bool watch = false;
  {
    std::lock_guard<std::mutex> lock(kept_mu);
    watch = keep_participants;
  }
  if (watch && disc.leaseDuration != eprosima::fastrtps::c_TimeInfinite && silence_s > 0.5) {
    suspension_watch_ = std::make_unique<runtime::SuspensionWatch>(
        silence_s, [log = options_.log, silence_s](double gap_s) {
          const std::string what = fmt::format(
              "this process was suspended for {:.1f} s, longer than its DDS peers wait before "
              "they drop it ({:.1f} s: the lease less one announcement period); a peer that "
              "dropped it may never hear from it again (docs/fastdds.md, \"A peer dropped on "
              "one side only stays cut off\"): exiting with code {} to be started afresh",
              gap_s, silence_s, runtime::kExitSuspended);
          try {
            if (log) {
              log->error(what);
              log->flush();
            } else {
              std::cerr << what << std::endl;
            }
          } catch (...) {
          }
          ExitNow(runtime::kExitSuspended);
        });
  }
  publisher_ = participant_->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  fdds::SubscriberQos sub_qos = participant_->get_default_subscriber_qos();
  if (options_.read_served) {
    // The default partition is the empty name; with it listed, the readers match both.
    sub_qos.partition().push_back("");
    sub_qos.partition().push_back(idl::kServedPartition);
  }
  subscriber_ = participant_->create_subscriber(sub_qos);
  if (publisher_ == nullptr || subscriber_ == nullptr) {
    participant_->delete_contained_entities();
    factory->delete_participant(participant_);
    throw std::runtime_error("cannot create the DDS publisher/subscriber");
  }
}

fdds::Publisher* Node::GroupPublisher(const std::string& group) {
  auto it = groups_.find(group);
  if (it != groups_.end()) return it->second;
  fdds::Publisher* p = participant_->create_publisher(participant_->get_default_publisher_qos());
  if (p == nullptr) throw std::runtime_error("cannot create the publisher of writer group " + group);
  groups_.emplace(group, p);
  return p;
}

void Node::DropGroupIfEmpty(fdds::Publisher* publisher) {
  if (publisher == publisher_ || publisher->has_datawriters()) return;
  for (auto it = groups_.begin(); it != groups_.end(); ++it) {
    if (it->second != publisher) continue;
    // Refused (it has entities after all): it stays, deleted with the participant.
    if (participant_->delete_publisher(publisher) == ReturnCode_t::RETCODE_OK) groups_.erase(it);
    return;
  }
}

bool Node::MoveGroup(const std::string& group, const std::string& partition) {
  auto it = groups_.find(group);
  fdds::PublisherQos qos =
      it == groups_.end() ? participant_->get_default_publisher_qos() : it->second->get_qos();
  if (it != groups_.end() && qos.partition().size() == 1 &&
      partition == qos.partition().begin()->name()) {
    return true;  // there already: not announced again
  }
  qos.partition().clear();
  qos.partition().push_back(partition.c_str());
  if (it != groups_.end()) return it->second->set_qos(qos) == ReturnCode_t::RETCODE_OK;
  // No writer yet: the group's publisher is made in the partition, so that its writers are
  // never announced in the default one.
  fdds::Publisher* p = participant_->create_publisher(qos);
  if (p == nullptr) return false;
  groups_.emplace(group, p);
  return true;
}

void KeepParticipantsUntilExit() {
  std::lock_guard<std::mutex> lock(kept_mu);
  keep_participants = true;
}

void ExitKeepingParticipants(int code) {
  {
    std::lock_guard<std::mutex> lock(kept_mu);
    if (kept.empty()) return;
  }
  ExitNow(code);
}

Node::~Node() {
  if (participant_ == nullptr) return;
  participant_->delete_contained_entities();
  std::lock_guard<std::mutex> lock(kept_mu);
  if (keep_participants) {
    // Kept, it goes on discovering until the process ends; its listener dies with this Node.
    participant_->set_listener(nullptr);
    kept.push_back(participant_);
  } else {
    fdds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
  }
}

namespace {

std::string PrefixOf(const eprosima::fastrtps::rtps::GUID_t& guid) {
  std::ostringstream os;
  os << guid.guidPrefix;
  return os.str();
}

// A peer's participant name or topic name as sent (any peer chooses it): printable ASCII
// only, at most 64 characters, so that no peer can forge or break a log line.
std::string Printable(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (out.size() == 64) return out + "...";
    out += (c >= 0x20 && c < 0x7f) ? c : '?';
  }
  return out;
}

}  // namespace

void Node::PeerListener::on_participant_discovery(
    fdds::DomainParticipant*, eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) {
  using Status = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo::DISCOVERY_STATUS;
  const char* what = nullptr;
  switch (info.status) {
    case Status::DISCOVERED_PARTICIPANT: what = "joined"; break;
    case Status::REMOVED_PARTICIPANT: what = "left"; break;
    case Status::DROPPED_PARTICIPANT: what = "dropped (lease expired)"; break;
    case Status::CHANGED_QOS_PARTICIPANT: return;  // periodic re-announcements
  }
  if (what == nullptr || !log_->should_log(spdlog::level::debug)) return;
  try {
    log_->debug("peer {} {} {}", Printable(info.info.m_participantName.to_string()),
                PrefixOf(info.info.m_guid), what);
  } catch (...) {
  }
}

void Node::PeerListener::LogEndpoint(const char* kind, const std::string& topic,
                                     const eprosima::fastrtps::rtps::GUID_t& guid, bool found) {
  if (!log_->should_log(spdlog::level::debug)) return;
  try {
    std::ostringstream id;
    id << guid;
    log_->debug("peer {} {} on {}: {}", kind, id.str(), Printable(topic), found ? "found" : "removed");
  } catch (...) {
  }
}

void Node::PeerListener::on_subscriber_discovery(
    fdds::DomainParticipant*, eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) {
  using Info = eprosima::fastrtps::rtps::ReaderDiscoveryInfo;
  if (info.status == Info::CHANGED_QOS_READER) return;
  LogEndpoint("reader", info.info.topicName().to_string(), info.info.guid(),
              info.status == Info::DISCOVERED_READER);
}

void Node::PeerListener::on_publisher_discovery(
    fdds::DomainParticipant*, eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) {
  using Info = eprosima::fastrtps::rtps::WriterDiscoveryInfo;
  if (info.status == Info::CHANGED_QOS_WRITER) return;
  LogEndpoint("writer", info.info.topicName().to_string(), info.info.guid(),
              info.status == Info::DISCOVERED_WRITER);
}

fdds::Topic* Node::FindTopicLocked(const std::string& name) {
  for (fdds::Topic* t : topics_) {
    if (t->get_name() == name) return t;
  }
  return nullptr;
}

void Node::Notify() {
  {
    std::lock_guard<std::mutex> lock(wait_mu_);
    pending_ = true;
  }
  cv_.notify_all();
}

void Node::Wait(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::unique_lock<std::mutex> lock(wait_mu_);
  while (!pending_ && !stop_.load() && !runtime::StopRequested()) {
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) break;
    const auto slice = std::min<std::chrono::steady_clock::duration>(
        deadline - now, std::chrono::milliseconds(100));
    cv_.wait_for(lock, slice);
  }
  pending_ = false;
}

void Node::Stop() {
  stop_.store(true);
  cv_.notify_all();
}

}  // namespace powerflex::dds
