// A powerflex process leaves the domain without a participant DISPOSE (dds::Node,
// KeepParticipantsUntilExit): Fast DDS 2.9.1 can abort a peer that receives one at the instant
// its lease timer for the leaving participant fires (PDP.cpp:1140, docs/fastdds.md). Checked
// against a real powerflex-worker stopped by SIGINT: it exits with 0, its peers see its
// endpoints removed (their own DISPOSEs, sent as the worker deletes them) and then the
// participant dropped by its lease, never removed by a DISPOSE.

#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "test_util.h"

extern char** environ;

namespace powerflex::dds {
namespace {

namespace rtps = eprosima::fastrtps::rtps;
using test::WaitFor;

// Records, in order, what happens to the participant named `name` and to its writers.
class Watch : public fdds::DomainParticipantListener {
 public:
  explicit Watch(std::string name) : name_(std::move(name)) {}
  void on_participant_discovery(fdds::DomainParticipant*,
                                rtps::ParticipantDiscoveryInfo&& info) override {
    if (info.info.m_participantName.to_string() != name_) return;
    std::lock_guard<std::mutex> lock(mu_);
    switch (info.status) {
      case rtps::ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT:
        prefix_ = info.info.m_guid.guidPrefix;
        events_.push_back("discovered");
        break;
      case rtps::ParticipantDiscoveryInfo::REMOVED_PARTICIPANT:
        events_.push_back("participant removed (DISPOSE)");
        break;
      case rtps::ParticipantDiscoveryInfo::DROPPED_PARTICIPANT:
        events_.push_back("participant dropped (lease)");
        break;
      default:
        break;
    }
  }
  void on_publisher_discovery(fdds::DomainParticipant*, rtps::WriterDiscoveryInfo&& info) override {
    if (info.status != rtps::WriterDiscoveryInfo::REMOVED_WRITER) return;
    std::lock_guard<std::mutex> lock(mu_);
    if (info.info.guid().guidPrefix == prefix_ &&
        info.info.topicName().to_string().find("worker_status") != std::string::npos) {
      events_.push_back("status writer removed");
    }
  }
  std::vector<std::string> events() {
    std::lock_guard<std::mutex> lock(mu_);
    return events_;
  }

 private:
  std::string name_;
  std::mutex mu_;
  rtps::GuidPrefix_t prefix_;
  std::vector<std::string> events_;
};

bool Has(const std::vector<std::string>& events, const std::string& e) {
  for (const auto& x : events) {
    if (x == e) return true;
  }
  return false;
}

TEST(Departure, AStoppedWorkerSendsNoParticipantDisposeAndIsDroppedByItsLease) {
  const int pid = static_cast<int>(::getpid());
  NodeOptions options;
  options.domain_id = 140 + pid % 30;
  options.topic_prefix = "pf-depart-" + std::to_string(pid);
  options.name = "observer";

  Watch watch("worker-wdep");
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  ASSERT_EQ(factory->load_XML_profiles_file(DefaultProfilesFile()), ReturnCode_t::RETCODE_OK);
  fdds::DomainParticipant* watcher = factory->create_participant_with_profile(
      static_cast<fdds::DomainId_t>(options.domain_id), idl::kParticipantProfile, &watch,
      fdds::StatusMask::none());
  ASSERT_NE(watcher, nullptr);
  Node observer(options);
  auto status = observer.MakeReader<msg::WorkerStatusMsg, msg::WorkerStatusMsgPubSubType>(
      idl::kWorkerStatusTopic);

  const std::string domain = std::to_string(options.domain_id);
  std::vector<std::string> args = {POWERFLEX_WORKER_BIN, "--id", "wdep", "--domain", domain,
                                    "--prefix", options.topic_prefix, "--log-level", "warn"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t worker = 0;
  ASSERT_EQ(posix_spawn(&worker, POWERFLEX_WORKER_BIN, nullptr, nullptr, argv.data(), environ), 0);

  const bool up = WaitFor([&] { return Has(watch.events(), "discovered") && status->Matched() >= 1; }, 60);
  EXPECT_TRUE(up) << "the worker's participant and status writer were not discovered";
  ASSERT_EQ(::kill(worker, SIGINT), 0);
  int wstatus = 0;
  bool exited = false;  // waitpid reaps once: remember it
  WaitFor([&] { return exited = exited || ::waitpid(worker, &wstatus, WNOHANG) == worker; }, 60);
  if (!exited) {
    ::kill(worker, SIGKILL);
    ::waitpid(worker, &wstatus, 0);
  }
  ASSERT_TRUE(exited) << "the worker did not exit within 60 s of SIGINT";
  ASSERT_TRUE(up);
  EXPECT_TRUE(WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 0) << "wait status " << wstatus;

  // Gone from the domain: by its lease (20 s in the profile), after its endpoints.
  ASSERT_TRUE(WaitFor([&] {
    const auto e = watch.events();
    return Has(e, "participant dropped (lease)") || Has(e, "participant removed (DISPOSE)");
  }, 60)) << "the worker's participant was never removed";
  const std::vector<std::string> events = watch.events();
  std::string all;
  for (const auto& e : events) all += e + "; ";
  const std::vector<std::string> expected = {"discovered", "status writer removed",
                                             "participant dropped (lease)"};
  EXPECT_EQ(events, expected) << all;
  EXPECT_EQ(status->Matched(), 0);

  factory->delete_participant(watcher);
}

}  // namespace
}  // namespace powerflex::dds
