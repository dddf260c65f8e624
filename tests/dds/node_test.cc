// dds::Node against live Fast DDS participants in this process: it logs its peers (at debug
// only, names made printable), its endpoint announcements carry no type information (what a participant of another DDS implementation, Cyclone DDS
// 0.10, refused: docs/user-guide.md "Foreign DDS clients"), the task topic's content
// filter still gives each worker its own tasks only, and a Delivery::kOnArrival reader takes
// its samples as they arrive.

#include "powerflex/dds/node.h"

#include <fastdds/rtps/builtin/data/ReaderProxyData.h>
#include <fastdds/rtps/builtin/data/WriterProxyData.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/idl/status.h"
#include "test_util.h"

namespace powerflex::dds {
namespace {

namespace rtps = eprosima::fastrtps::rtps;

// What an endpoint announced about its type, as received by another participant.
struct Announced {
  std::string type_name;
  bool type_information = false;  // PID_TYPE_INFORMATION (0x0075)
  bool type_object = false;       // PID_TYPE_OBJECTV1 (0x0072)
  bool type_identifier = false;   // PID_TYPE_IDV1 (0x0069)
};

template <class ProxyData>
Announced FromProxy(const ProxyData& d) {
  Announced a;
  a.type_name = d.typeName().to_string();
  a.type_information = d.has_type_information() && d.type_information().assigned();
  a.type_object = d.has_type() && d.type().m_type_object._d() != 0;
  a.type_identifier = d.has_type_id() && d.type_id().m_type_identifier._d() != 0;
  return a;
}

// A participant that only records the endpoints it discovers, by "<reader|writer> <topic>".
class Spy : public fdds::DomainParticipantListener {
 public:
  void on_subscriber_discovery(fdds::DomainParticipant*,
                               rtps::ReaderDiscoveryInfo&& info) override {
    if (info.status != rtps::ReaderDiscoveryInfo::DISCOVERED_READER) return;
    std::lock_guard<std::mutex> lock(mu_);
    seen_["reader " + info.info.topicName().to_string()] = FromProxy(info.info);
  }
  void on_publisher_discovery(fdds::DomainParticipant*, rtps::WriterDiscoveryInfo&& info) override {
    if (info.status != rtps::WriterDiscoveryInfo::DISCOVERED_WRITER) return;
    std::lock_guard<std::mutex> lock(mu_);
    seen_["writer " + info.info.topicName().to_string()] = FromProxy(info.info);
  }
  std::map<std::string, Announced> seen() {
    std::lock_guard<std::mutex> lock(mu_);
    return seen_;
  }

 private:
  std::mutex mu_;
  std::map<std::string, Announced> seen_;
};

bool WaitFor(const std::function<bool()>& done) { return test::WaitFor(done, 15); }

// `options` for one participant: its name, and whether it reads the served partition too.
NodeOptions As(NodeOptions options, const std::string& name, bool read_served = false) {
  options.name = name;
  options.read_served = read_served;
  return options;
}

// A reader QoS adjustment (Node::MakeReader's `adjust`): a history of at most `n` samples.
std::function<void(eprosima::fastdds::dds::DataReaderQos&)> HoldAtMost(int n) {
  return [n](eprosima::fastdds::dds::DataReaderQos& q) {
    q.resource_limits().max_samples = n;
    q.resource_limits().max_samples_per_instance = n;
  };
}

// Sets Fast DDS's intraprocess delivery for the endpoints matched while it lives, and restores
// the profiles' setting after (the profiles file is parsed once per process, so a Node made
// later would not set it again).
class IntraprocessDelivery {
 public:
  explicit IntraprocessDelivery(eprosima::fastrtps::IntraprocessDeliveryType kind)
      : saved_(Manager::library_settings()) {
    eprosima::fastrtps::LibrarySettingsAttributes s = saved_;
    s.intraprocess_delivery = kind;
    Manager::library_settings(s);
  }
  ~IntraprocessDelivery() { Manager::library_settings(saved_); }
  IntraprocessDelivery(const IntraprocessDelivery&) = delete;
  IntraprocessDelivery& operator=(const IntraprocessDelivery&) = delete;

 private:
  using Manager = eprosima::fastrtps::xmlparser::XMLProfileManager;
  eprosima::fastrtps::LibrarySettingsAttributes saved_;
};

// Options of a test's participants: a domain id in [170, 200) and a topic prefix of this
// process (`salt` spreads the tests of one process over domains; `what` names the test).
NodeOptions TestNodeOptions(int salt, const std::string& what) {
  const int pid = static_cast<int>(::getpid());
  NodeOptions options;
  options.domain_id = 170 + (pid + salt) % 30;
  options.topic_prefix = "pf-" + what + "-" + std::to_string(pid);
  return options;
}

TEST(Node, AnnouncesNoTypeInformationAndTheTaskFilterStillFilters) {
  NodeOptions options = TestNodeOptions(0, "node");
  const std::string prefix = options.topic_prefix + "/";

  Spy spy;
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  ASSERT_EQ(factory->load_XML_profiles_file(DefaultProfilesFile()), ReturnCode_t::RETCODE_OK);
  fdds::DomainParticipant* spy_participant = factory->create_participant_with_profile(
      static_cast<fdds::DomainId_t>(options.domain_id), idl::kParticipantProfile, &spy,
      fdds::StatusMask::none());
  ASSERT_NE(spy_participant, nullptr);

  Node coordinator(As(options, "coordinator"));
  Node w1(As(options, "w1"));
  Node w2(As(options, "w2"));
  auto tasks = coordinator.MakeWriter<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
  auto models = coordinator.MakeWriter<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
  auto w1_tasks = w1.MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic, "w1");
  auto w2_tasks = w2.MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic, "w2");
  auto w1_models = w1.MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
  ASSERT_TRUE(WaitFor([&] { return tasks->Matched() >= 2 && models->Matched() >= 1; }));

  // Every endpoint was announced with its type name and nothing else about its type.
  const std::vector<std::string> expected = {
      "writer " + prefix + "task", "writer " + prefix + "model", "reader " + prefix + "task",
      "reader " + prefix + "model"};
  ASSERT_TRUE(WaitFor([&] {
    const auto seen = spy.seen();
    for (const auto& e : expected) {
      if (seen.count(e) == 0) return false;
    }
    return true;
  }));
  for (const auto& [endpoint, a] : spy.seen()) {
    if (endpoint.find(prefix) == std::string::npos) continue;
    SCOPED_TRACE(endpoint);
    EXPECT_FALSE(a.type_information);
    EXPECT_FALSE(a.type_object);
    EXPECT_FALSE(a.type_identifier);
    EXPECT_EQ(a.type_name.rfind("powerflex::msg::", 0), 0u) << a.type_name;
  }

  // Tasks 0..7 alternate between w1 and w2; each worker's filtered reader gets its own only.
  for (std::uint64_t id = 0; id < 8; ++id) {
    msg::TaskMsg t = idl::ToTaskMsg("job-1", 0, id, 0, id % 2 == 0 ? "w1" : "w2",
                                    static_cast<std::int64_t>(id), Eigen::Matrix3Xd::Zero(3, 1));
    ASSERT_TRUE(tasks->Write(t)) << id;
  }
  std::map<std::string, std::vector<std::uint64_t>> got;
  auto drain = [&] {
    msg::TaskMsg t;
    while (w1_tasks->Take(&t)) got["w1"].push_back(t.task_id());
    while (w2_tasks->Take(&t)) got["w2"].push_back(t.task_id());
    return got["w1"].size() + got["w2"].size() >= 8;
  };
  EXPECT_TRUE(WaitFor(drain));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // nothing else may arrive
  drain();
  EXPECT_EQ(got["w1"], (std::vector<std::uint64_t>{0, 2, 4, 6}));
  EXPECT_EQ(got["w2"], (std::vector<std::uint64_t>{1, 3, 5, 7}));

  EXPECT_EQ(spy_participant->delete_contained_entities(), ReturnCode_t::RETCODE_OK);
  EXPECT_EQ(factory->delete_participant(spy_participant), ReturnCode_t::RETCODE_OK);
}

// Delivery::kOnArrival: the samples are taken on Fast DDS's thread as they arrive, without a
// Take, up to the reader's max_samples (the task reader's 256); the rest wait in the reader, or
// in the writer, refused by the full reader and sent again once there is room, and Take gives
// them all in the order written. (With intraprocess delivery on, Fast DDS's default, the
// refused ones never came: 512 of 2048, docs/fastdds.md.)
TEST(Node, AnOnArrivalReaderTakesWhatArrivesAndGivesItInOrder) {
  NodeOptions options = TestNodeOptions(7, "node-arrival");
  Node coordinator(As(options, "coordinator"));
  Node w1(As(options, "w1"));
  auto tasks = coordinator.MakeWriter<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
  auto mine = w1.MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic, "",
                                                                   Delivery::kOnArrival);
  ASSERT_TRUE(WaitFor([&] { return tasks->Matched() >= 1 && mine->Matched() >= 1; }));
  constexpr std::uint64_t kQueued = 256;  // powerflex_tasks_reader's max_samples
  constexpr std::uint64_t kWritten = 8 * kQueued;
  for (std::uint64_t id = 0; id < kWritten; ++id) {
    ASSERT_TRUE(tasks->Write(idl::ToTaskMsg("job-1", 0, id, 0, "w1", 0,
                                            Eigen::Matrix3Xd::Zero(3, 1))))
        << id;
  }
  EXPECT_TRUE(WaitFor([&] { return mine->queued() == kQueued; })) << mine->queued();
  std::vector<std::uint64_t> got;
  msg::TaskMsg t;
  EXPECT_TRUE(WaitFor([&] {
    while (mine->Take(&t)) got.push_back(t.task_id());
    return got.size() >= kWritten;
  }));
  ASSERT_EQ(got.size(), kWritten);
  for (std::uint64_t id = 0; id < kWritten; ++id) ASSERT_EQ(got[id], id);
  EXPECT_EQ(mine->queued(), 0u);
}

// Node::DeleteWriter: the writer's readers unmatch it at once, and an on-arrival reader reports
// it gone (TakeGone) under the id its samples came with, once, after the samples it sent (what
// the workers' job cache retires a job by). A polled reader reports nothing.
TEST(Node, AWriterDeletedIsReportedGoneByTheSenderIdOfItsSamples) {
  NodeOptions options = TestNodeOptions(11, "node-gone");
  Node service(As(options, "service"));
  Node w1(As(options, "w1"));
  auto kept = service.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto retired = service.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto jobs = w1.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic, "",
                                                                   Delivery::kOnArrival);
  auto polled = w1.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  ASSERT_TRUE(WaitFor([&] { return jobs->Matched() == 2 && polled->Matched() == 2; }));
  msg::JobSpec a;
  a.job_id("a");
  msg::JobSpec b;
  b.job_id("b");
  ASSERT_TRUE(kept->Write(a));
  ASSERT_TRUE(retired->Write(b));
  std::map<std::string, std::string> sender_of;  // job id -> sender
  msg::JobSpec got;
  std::string sender;
  ASSERT_TRUE(WaitFor([&] {
    while (jobs->Take(&got, &sender)) sender_of[got.job_id().to_string()] = sender;
    return sender_of.size() == 2;
  }));
  ASSERT_NE(sender_of["a"], sender_of["b"]);
  EXPECT_TRUE(jobs->TakeGone().empty());
  ASSERT_TRUE(service.DeleteWriter(std::move(retired)));
  EXPECT_EQ(retired, nullptr);
  ASSERT_TRUE(WaitFor([&] { return jobs->Matched() == 1 && polled->Matched() == 1; }));
  std::vector<std::string> gone;
  EXPECT_TRUE(WaitFor([&] {
    for (std::string& g : jobs->TakeGone()) gone.push_back(std::move(g));
    return !gone.empty();
  }));
  EXPECT_EQ(gone, (std::vector<std::string>{sender_of["b"]}));
  EXPECT_TRUE(jobs->TakeGone().empty());
  EXPECT_TRUE(polled->TakeGone().empty());
  EXPECT_TRUE(kept->Write(a));  // the other writer is untouched
  bool again = false;
  EXPECT_TRUE(WaitFor([&] {
    while (jobs->Take(&got, &sender)) again = again || sender == sender_of["a"];
    return again;
  }));
}

// Node::MoveGroup (what the service does with an ended job's writers): the group's writers
// move to the served partition together, a default-partition reader (a worker) unmatches them
// and one made afterwards never receives their samples, while a read_served reader (a
// controller) stays matched and one made afterwards receives every sample, once. A writer
// outside the group stays in the default partition; the group goes with its last writer.
TEST(Node, AWriterGroupMovedToTheServedPartitionReachesOnlyReadersOfIt) {
  NodeOptions options = TestNodeOptions(17, "node-served");
  Node service(As(options, "service"));
  Node worker(As(options, "worker"));
  Node controller(As(options, "controller", true));
  auto other = service.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto job = service.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic, {}, "j");
  auto layers =
      service.MakeWriter<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic, {}, "j");
  EXPECT_EQ(service.group_count(), 1u);
  auto w_jobs = worker.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic, "",
                                                                       Delivery::kOnArrival);
  auto w_reach = worker.MakeReader<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
  auto c_jobs = controller.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  ASSERT_TRUE(WaitFor([&] {
    return w_jobs->Matched() == 2 && w_reach->Matched() == 1 && c_jobs->Matched() == 2;
  }));
  msg::JobSpec a;
  a.job_id("a");
  msg::JobSpec j;
  j.job_id("j");
  msg::ReachLayerMsg layer;
  layer.job_id("j");
  layer.step(3);
  ASSERT_TRUE(other->Write(a));
  ASSERT_TRUE(job->Write(j));
  ASSERT_TRUE(layers->Write(layer));
  // Drains a reader: the job ids it took, in order.
  auto ids = [](Reader<msg::JobSpec>& r) {
    std::vector<std::string> out;
    msg::JobSpec m;
    while (r.Take(&m, nullptr)) out.push_back(m.job_id().to_string());
    std::sort(out.begin(), out.end());
    return out;
  };
  std::vector<std::string> w_got, c_got;
  ASSERT_TRUE(WaitFor([&] {
    for (std::string& s : ids(*w_jobs)) w_got.push_back(s);
    for (std::string& s : ids(*c_jobs)) c_got.push_back(s);
    return w_got.size() == 2 && c_got.size() == 2;
  }));
  ASSERT_TRUE(service.MoveGroup("j", idl::kServedPartition));
  ASSERT_TRUE(service.MoveGroup("j", idl::kServedPartition));  // there already: nothing to do
  EXPECT_EQ(service.group_count(), 1u);
  ASSERT_TRUE(WaitFor([&] { return w_jobs->Matched() == 1 && w_reach->Matched() == 0; }));
  std::vector<std::string> gone;
  EXPECT_TRUE(WaitFor([&] {
    for (std::string& g : w_jobs->TakeGone()) gone.push_back(std::move(g));
    return gone.size() == 1;
  }));
  // Late joiners: a worker gets only the writer outside the group, a controller both, and the
  // controller that stayed matched receives nothing twice.
  Node late_worker(As(options, "late-worker"));
  Node late_controller(As(options, "late-controller", true));
  auto lw_jobs = late_worker.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto lw_reach =
      late_worker.MakeReader<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
  auto lc_jobs = late_controller.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto lc_reach =
      late_controller.MakeReader<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
  std::vector<std::string> lc_got;
  msg::ReachLayerMsg got_layer;
  bool lc_layer = false;
  ASSERT_TRUE(WaitFor([&] {
    for (std::string& s : ids(*lc_jobs)) lc_got.push_back(s);
    lc_layer = lc_layer || lc_reach->Take(&got_layer, nullptr);
    return lc_got.size() == 2 && lc_layer && lw_jobs->Matched() == 1;
  }));
  EXPECT_EQ(got_layer.step(), 3);
  std::sort(lc_got.begin(), lc_got.end());
  EXPECT_EQ(lc_got, (std::vector<std::string>{"a", "j"}));
  std::vector<std::string> lw_got;
  EXPECT_TRUE(WaitFor([&] {
    for (std::string& s : ids(*lw_jobs)) lw_got.push_back(s);
    return !lw_got.empty();
  }));
  // Time for anything wrongly matched to arrive: the late controller got the group's samples
  // within this much, and the writers announce themselves once a second.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  for (std::string& s : ids(*lw_jobs)) lw_got.push_back(s);
  EXPECT_EQ(lw_got, (std::vector<std::string>{"a"}));
  EXPECT_EQ(lw_jobs->Matched(), 1);
  EXPECT_EQ(lw_reach->Matched(), 0);
  EXPECT_FALSE(lw_reach->Take(&got_layer, nullptr));
  EXPECT_TRUE(ids(*c_jobs).empty());
  EXPECT_EQ(c_jobs->Matched(), 2);
  // A write after the move reaches the controllers only.
  j.epoch(7);
  ASSERT_TRUE(job->Write(j));
  std::vector<std::string> c_after;
  EXPECT_TRUE(WaitFor([&] {
    for (std::string& s : ids(*c_jobs)) c_after.push_back(s);
    return !c_after.empty();
  }));
  EXPECT_EQ(c_after, (std::vector<std::string>{"j"}));
  EXPECT_TRUE(ids(*w_jobs).empty());
  // The group's publisher goes with its last writer.
  ASSERT_TRUE(service.DeleteWriter(std::move(job)));
  EXPECT_EQ(service.group_count(), 1u);
  ASSERT_TRUE(service.DeleteWriter(std::move(layers)));
  EXPECT_EQ(service.group_count(), 0u);
  EXPECT_TRUE(WaitFor([&] { return c_jobs->Matched() == 1 && lc_jobs->Matched() == 1; }));
}

// Node::MoveGroup before the group's first writer (what the service does with a job served
// again from its checkpoints): the group's publisher is made in the served partition, so a
// default-partition reader (a worker), there from the start, never matches its writers nor
// receives a sample, while a read_served reader (a controller) receives them.
TEST(Node, AGroupPlacedInTheServedPartitionBeforeItsWritersNeverReachesAWorker) {
  NodeOptions options = TestNodeOptions(18, "node-placed");
  Node service(As(options, "service"));
  Node worker(As(options, "worker"));
  Node controller(As(options, "controller", true));
  auto w_jobs = worker.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto c_jobs = controller.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto other = service.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  ASSERT_TRUE(service.MoveGroup("j", idl::kServedPartition));
  EXPECT_EQ(service.group_count(), 1u);
  auto job = service.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic, {}, "j");
  EXPECT_EQ(service.group_count(), 1u);
  msg::JobSpec a;
  a.job_id("a");
  msg::JobSpec j;
  j.job_id("j");
  ASSERT_TRUE(other->Write(a));
  ASSERT_TRUE(job->Write(j));
  std::vector<std::string> w_got, c_got;
  msg::JobSpec m;
  ASSERT_TRUE(WaitFor([&] {
    while (c_jobs->Take(&m, nullptr)) c_got.push_back(m.job_id().to_string());
    while (w_jobs->Take(&m, nullptr)) w_got.push_back(m.job_id().to_string());
    return c_got.size() == 2 && !w_got.empty();
  }));
  std::sort(c_got.begin(), c_got.end());
  EXPECT_EQ(c_got, (std::vector<std::string>{"a", "j"}));
  // Time for anything wrongly matched to arrive (the controller got both within the wait).
  std::this_thread::sleep_for(std::chrono::seconds(2));
  while (w_jobs->Take(&m, nullptr)) w_got.push_back(m.job_id().to_string());
  EXPECT_EQ(w_got, (std::vector<std::string>{"a"}));
  EXPECT_EQ(w_jobs->Matched(), 1);
  EXPECT_EQ(c_jobs->Matched(), 2);
  // The group still goes with its last writer.
  ASSERT_TRUE(service.DeleteWriter(std::move(job)));
  EXPECT_EQ(service.group_count(), 0u);
}

// The task and result writers are KEEP_LAST (powerflex_tasks_writer, powerflex_results_writer):
// a reliable reader that never takes (any peer's) fills its history, then acknowledges no more,
// and a KEEP_ALL writer waited for it once its own 5000 were unacknowledged: each write blocked
// max_blocking_time (5 s) and failed. The chaos soak without kills met it: every worker stuck
// in its result write, all training stopped (issue 16). KEEP_LAST drops the oldest sample for
// that reader instead, and the writer goes on. The peer's readers hold one sample each here:
// with the profile's 5000 slots of the types' maxima (33 and 10.5 MB, docs/fastdds.md) the
// test process was once killed by the kernel for its memory.
// The three participants exchange samples directly (Fast DDS's default intraprocess
// delivery), as before the profiles turned it off: over the transport, the stuck readers ask
// for the writers' 5000 samples without end, and Fast DDS 2.9.1 deadlocked removing such a
// reader from its writer (1 run in 5 to 8; docs/fastdds.md, "Removing a reader that never
// acknowledges can deadlock its writer's process").
TEST(Node, AReaderThatNeverTakesCannotBlockTheTaskAndResultWriters) {
  NodeOptions options = TestNodeOptions(19, "node-stuck");
  Node service(As(options, "service"));
  Node worker(As(options, "worker"));
  auto peer = std::make_unique<Node>(As(options, "stuck-peer"));
  IntraprocessDelivery direct(eprosima::fastrtps::INTRAPROCESS_FULL);
  auto tasks = service.MakeWriter<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
  auto results = worker.MakeWriter<msg::ResultMsg, msg::ResultMsgPubSubType>(idl::kResultTopic);
  auto stuck_tasks = peer->MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(
      idl::kTaskTopic, "", Delivery::kPolled, HoldAtMost(1));
  auto stuck_results = peer->MakeReader<msg::ResultMsg, msg::ResultMsgPubSubType>(
      idl::kResultTopic, "", Delivery::kPolled, HoldAtMost(1));
  ASSERT_TRUE(WaitFor([&] { return tasks->Matched() == 1 && results->Matched() == 1; }));
  msg::TaskMsg t;
  t.job_id("j");
  msg::ResultMsg r;
  r.job_id("j");
  // The reader's one and the writer's 5000, and some: with KEEP_ALL the write after 5001 is
  // the first to fail.
  const int n = 5200;
  int tasks_written = 0;
  int results_written = 0;
  for (int i = 0; i < n; ++i) {
    t.task_id(static_cast<std::uint64_t>(i) + 1);
    r.task_id(static_cast<std::uint64_t>(i) + 1);
    if (tasks->Write(t)) ++tasks_written;
    if (results->Write(r)) ++results_written;
    if (tasks_written <= i || results_written <= i) break;  // one failed: the rest would wait too
  }
  EXPECT_EQ(tasks_written, n);
  EXPECT_EQ(results_written, n);
  // A reader that takes still gets what is written from now on.
  auto taker = worker.MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
  ASSERT_TRUE(WaitFor([&] { return tasks->Matched() == 2; }));
  t.task_id(999999);
  ASSERT_TRUE(tasks->Write(t));
  msg::TaskMsg got;
  bool seen = false;
  EXPECT_TRUE(WaitFor([&] {
    while (!seen && taker->Take(&got, nullptr)) seen = got.task_id() == 999999;
    return seen;
  }));
  // The stuck peer goes first, and the writers see it go, before the other two are deleted.
  stuck_tasks.reset();
  stuck_results.reset();
  peer.reset();
  EXPECT_TRUE(WaitFor([&] { return tasks->Matched() == 1 && results->Matched() == 0; }));
}

// A reliable KEEP_ALL reader of H samples, sent a burst of many more than H by a writer of its
// own process and emptied as fast as its owner can, gets the whole burst in order (the writer
// keeps it: KEEP_LAST 5000), then what that writer sends afterwards, and a second writer's.
// The samples the full reader refused are asked for again at the writer's heartbeats (0.2 s).
// This holds because the profiles turn intraprocess delivery off: with Fast DDS 2.9.1's
// default, the reader got 2H of the burst (H = 4 and 16; H of 2048 for H = 256) and then
// nothing more from that writer, not even a later sample; a second writer still reached it
// (session 23; docs/fastdds.md, "A reader that refused samples got nothing more from a writer
// of its own process"). Between two processes the samples always go through the transport.
TEST(Node, AReaderThatRefusedABurstGetsAllOfItAndWhatFollows) {
  NodeOptions options = TestNodeOptions(29, "node-refused");
  Node service(As(options, "service"));
  Node worker(As(options, "worker"));
  auto tasks = service.MakeWriter<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
  constexpr int kHeld = 16;
  constexpr std::uint64_t kBurst = 8 * kHeld;  // within the writer's 5000: it keeps them all
  auto reader = worker.MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(
      idl::kTaskTopic, "", Delivery::kPolled, HoldAtMost(kHeld));
  ASSERT_TRUE(WaitFor([&] { return tasks->Matched() == 1 && reader->Matched() == 1; }));
  msg::TaskMsg t;
  t.job_id("j");
  for (std::uint64_t id = 1; id <= kBurst; ++id) {
    t.task_id(id);
    ASSERT_TRUE(tasks->Write(t)) << id;
  }
  std::vector<std::uint64_t> got;
  msg::TaskMsg in;
  auto take_until = [&](std::size_t n) {
    return WaitFor([&] {
      while (reader->Take(&in, nullptr)) got.push_back(in.task_id());
      return got.size() >= n;
    });
  };
  EXPECT_TRUE(take_until(kBurst)) << "got " << got.size() << " of the burst of " << kBurst
                                  << ": is intraprocess delivery on?";
  ASSERT_EQ(got.size(), kBurst);
  for (std::size_t i = 0; i < got.size(); ++i) ASSERT_EQ(got[i], i + 1) << i;  // in order
  t.task_id(1000);
  ASSERT_TRUE(tasks->Write(t));
  EXPECT_TRUE(take_until(kBurst + 1));
  auto other = service.MakeWriter<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
  ASSERT_TRUE(WaitFor([&] { return other->Matched() == 1; }));
  t.task_id(2000);
  ASSERT_TRUE(other->Write(t));
  EXPECT_TRUE(take_until(kBurst + 2));
  EXPECT_EQ(got, [&] {
    std::vector<std::uint64_t> want;
    for (std::uint64_t id = 1; id <= kBurst; ++id) want.push_back(id);
    want.push_back(1000);
    want.push_back(2000);
    return want;
  }());
}

// A late joiner whose reader is far smaller than the history it joins (TRANSIENT_LOCAL: the
// writer keeps 100000 models, the profile's reader 256) gets all of it, in order, in rounds:
// the samples its full reader refused are asked for again at the writer's heartbeats. With
// intraprocess delivery on (Fast DDS's default), this reader got 414 of the 2048 and never the
// rest, and a polled reader of 16 got 16 or 43 of 512 (session 24; docs/fastdds.md).
TEST(Node, ALateJoinerWithASmallReaderGetsTheWholeHistory) {
  NodeOptions options = TestNodeOptions(31, "node-late");
  Node service(As(options, "service"));
  Node controller(As(options, "controller"));
  auto models = service.MakeWriter<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
  constexpr int kReader = 256;  // powerflex_models_reader's max_samples
  constexpr int kHistory = 8 * kReader;
  msg::ModelMsg m;
  m.job_id("j");
  for (int step = 0; step < kHistory; ++step) {
    m.step(step);
    ASSERT_TRUE(models->Write(m)) << step;
  }
  auto late = controller.MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
  std::vector<int> got;
  msg::ModelMsg in;
  EXPECT_TRUE(WaitFor([&] {
    while (late->Take(&in, nullptr)) got.push_back(in.step());
    return got.size() >= static_cast<std::size_t>(kHistory);
  })) << "got " << got.size() << " of " << kHistory;
  ASSERT_EQ(got.size(), static_cast<std::size_t>(kHistory));
  for (int step = 0; step < kHistory; ++step) ASSERT_EQ(got[step], step);
}

// The job_progress readers keep 8 samples per key (powerflex_progress_reader): every writer
// shares a key's history, and with 1 a peer's malformed sample on a job's key replaced the
// service's before the reader took it (the chaos soak: `powerflex jobs` did not list j00, whose
// key the hostile peer writes). Here the service's report and then 7 of the peer's arrive
// before any take: the service's is still there.
TEST(Node, APeersSamplesOnAJobsProgressKeyDoNotPushTheServicesOut) {
  NodeOptions options = TestNodeOptions(23, "node-key");
  Node service(As(options, "service"));
  Node peer(As(options, "peer"));
  Node client(As(options, "client"));
  auto real = service.MakeWriter<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  auto fake = peer.MakeWriter<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  auto reader =
      client.MakeReader<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  ASSERT_TRUE(WaitFor([&] { return reader->Matched() == 2; }));
  msg::JobProgressMsg done;
  done.job_id("j00");
  done.state(idl::kJobDone);
  done.steps_total(30);
  done.step(0);
  done.eta_s(std::numeric_limits<double>::quiet_NaN());
  done.last_fit_rmse(0.5);
  ASSERT_TRUE(idl::ValidateJobProgressMsg(done, ""));
  ASSERT_TRUE(real->Write(done));
  ASSERT_TRUE(WaitFor([&] { return reader->raw()->get_unread_count() == 1; }));
  msg::JobProgressMsg bogus;
  bogus.job_id("j00");
  bogus.state("bogus");
  bogus.step(-7);
  ASSERT_FALSE(idl::ValidateJobProgressMsg(bogus, ""));
  for (int i = 0; i < 7; ++i) ASSERT_TRUE(fake->Write(bogus));
  ASSERT_TRUE(WaitFor([&] { return reader->raw()->get_unread_count() == 8; }));
  int valid = 0;
  int taken = 0;
  msg::JobProgressMsg got;
  while (reader->Take(&got)) {
    ++taken;
    if (idl::ValidateJobProgressMsg(got, "")) {
      ++valid;
      EXPECT_EQ(got.state().to_string(), idl::kJobDone);
    }
  }
  EXPECT_EQ(taken, 8);
  EXPECT_EQ(valid, 1);
}

// NodeOptions::log: at level debug, the other participants joining and leaving, and their
// endpoints; a peer's name reduced to printable ASCII. At level info, nothing of them.
TEST(Node, LogsPeersAtDebugWithPrintableNamesOnly) {
  // Ring-buffer sinks: Fast DDS's threads log while this thread reads, and last_formatted()
  // reads under the sink's mutex (an ostringstream read here raced with them, ThreadSanitizer).
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(10000);
  const auto text = [](const std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt>& s) {
    std::string all;
    for (const std::string& line : s->last_formatted()) all += line;
    return all;
  };
  const auto lines = [&] { return text(sink); };
  auto log = std::make_shared<spdlog::logger>("node-test", sink);
  log->set_pattern("%v");
  auto quiet_sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(10000);
  auto quiet = std::make_shared<spdlog::logger>(
      "node-test-quiet", quiet_sink);
  quiet->set_level(spdlog::level::info);

  NodeOptions options = TestNodeOptions(7, "peers");
  options.name = "watcher";
  options.log = log;
  log->set_level(spdlog::level::debug);
  Node watcher(options);
  options.name = "quiet";
  options.log = quiet;
  Node quiet_node(options);
  std::string guid;
  {
    options.name = "evil\npeer\x1b[31m";
    options.log = nullptr;
    Node peer(options);
    std::ostringstream os;
    os << peer.participant()->guid().guidPrefix;
    guid = os.str();
    auto writer = peer.MakeWriter<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
    ASSERT_TRUE(WaitFor([&] {
      const std::string all = lines();
      return all.find("peer evil?peer?[31m " + guid + " joined") != std::string::npos &&
             all.find("/model: found") != std::string::npos;
    })) << lines();
  }  // deleted: its participant's DISPOSE (this is a test binary: no KeepParticipantsUntilExit)
  ASSERT_TRUE(WaitFor([&] {
    return lines().find("peer evil?peer?[31m " + guid + " left") != std::string::npos;
  })) << lines();
  const std::string all = lines();
  EXPECT_NE(all.find("peer writer " + guid), std::string::npos) << all;
  EXPECT_NE(all.find("peer quiet "), std::string::npos) << all;
  EXPECT_EQ(all.find('\x1b'), std::string::npos);
  for (size_t at = all.find("peer "); at != std::string::npos; at = all.find("peer ", at + 1)) {
    EXPECT_TRUE(at == 0 || all[at - 1] == '\n') << "a peer line was broken: " << all;
  }
  EXPECT_EQ(text(quiet_sink), "") << "logged at level info";
}

}  // namespace
}  // namespace powerflex::dds
