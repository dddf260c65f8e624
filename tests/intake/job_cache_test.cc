// service::JobCache (a worker's jobs) fed through idl::QueueInbox: several jobs side by side
// each with its own inputs, messages routed by job id and held before their job, the bounds in
// jobs and bytes with the least recently used idle job evicted (and a busy one never), an
// evicted job's later messages dropped with the reason, a worker of one job (which holds
// nothing of another job), the bytes held before their job bounded, and a job retired once the
// writer that announced it left or its progress said it ended.
#include "powerflex/service/job_cache.h"

#include <gtest/gtest.h>

#include <limits>
#include <memory>
#include <string>

#include <spdlog/sinks/null_sink.h>

#include "powerflex/core/reachable_set.h"
#include "powerflex/idl/catalogue.h"
#include "powerflex/io/digest.h"
#include "intake_fixture.h"
#include "test_util.h"

namespace powerflex::service {
namespace {

using test_intake::Fixture;
using test_intake::Inboxes;
using test_intake::NullLog;

TEST(JobCacheTest, JobsAreHeldSideBySideEachWithItsOwnInputs) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCache cache({}, &drops, NullLog());
  Inboxes in;
  in.Everything(f, "a");
  in.jobs.Push(f.Job("b"));
  in.reach.Push(f.Layer("b", 3));  // b has R(3) only
  const std::vector<std::string> announced = cache.Poll(in.All());
  EXPECT_EQ(announced, (std::vector<std::string>{"a", "b"}));
  ASSERT_NE(cache.Find("a"), nullptr);
  ASSERT_NE(cache.Find("b"), nullptr);
  EXPECT_EQ(cache.Find("c"), nullptr);
  EXPECT_EQ(cache.Find("a")->reach_count(), 4);
  EXPECT_EQ(cache.Find("b")->reach_count(), 1);
  EXPECT_TRUE(cache.Find("a")->InputsReady(1));   // R(2) and phi_2
  EXPECT_TRUE(cache.Find("b")->InputsReady(2));   // R(3), psi
  EXPECT_FALSE(cache.Find("b")->InputsReady(1));  // nothing of a's went to b
  EXPECT_EQ(cache.jobs(), 2u);
  EXPECT_EQ(cache.bytes(), cache.Find("a")->MemoryBytes() + cache.Find("b")->MemoryBytes());
  EXPECT_GT(cache.Find("a")->MemoryBytes(), cache.Find("b")->MemoryBytes());
  EXPECT_EQ(drops.total(), 0u);
}

TEST(JobCacheTest, LayersAndModelsBeforeTheirJobAreHeldThenRouted) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCache cache({}, &drops, NullLog());
  Inboxes in;
  for (int k = 0; k <= 3; ++k) in.reach.Push(f.Layer("late", k));
  in.models.Push(f.Model("late", 2));
  EXPECT_TRUE(cache.Poll(in.All()).empty());
  EXPECT_EQ(cache.Find("late"), nullptr);
  in.jobs.Push(f.Job("late"));
  EXPECT_EQ(cache.Poll(in.All()), (std::vector<std::string>{"late"}));
  ASSERT_NE(cache.Find("late"), nullptr);
  EXPECT_TRUE(cache.Find("late")->ReachComplete());
  EXPECT_TRUE(cache.Find("late")->InputsReady(1));
}

TEST(JobCacheTest, AFullCacheEvictsTheLeastRecentlyUsedIdleJobAndNeverABusyOne) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCacheOptions o;
  o.max_jobs = 2;
  JobCache cache(o, &drops, NullLog());
  Inboxes in;
  in.Everything(f, "a");
  in.Everything(f, "b");
  cache.Poll(in.All());
  cache.Touch("a");  // b is now the least recently used
  in.Everything(f, "c");
  cache.Poll(in.All());
  EXPECT_EQ(cache.job_ids(), (std::vector<std::string>{"a", "c"}));
  EXPECT_EQ(cache.evictions(), 1u);
  // b's later messages are dropped, naming the eviction.
  in.models.Push(f.Model("b", 1));
  cache.Poll(in.All());
  EXPECT_EQ(drops.by_topic().at("model"), 1u);
  // Both held jobs have tasks: a new job is refused, nothing is evicted.
  cache.SetBusy({"a", "c"});
  in.jobs.Push(f.Job("d"));
  cache.Poll(in.All());
  EXPECT_EQ(cache.job_ids(), (std::vector<std::string>{"a", "c"}));
  EXPECT_EQ(drops.by_topic().at("job"), 1u);
  // Announced again once there is room, b is taken again.
  cache.SetBusy({"c"});
  in.Everything(f, "b");
  cache.Poll(in.All());
  EXPECT_EQ(cache.job_ids(), (std::vector<std::string>{"b", "c"}));
  EXPECT_TRUE(cache.Find("b")->InputsReady(1));
}

TEST(JobCacheTest, AnInvalidAnnouncementEvictsNothing) {
  // A peer's announcements under new ids, each invalid: before issue 16's fix, each evicted a
  // held job before its own intake refused it.
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCacheOptions o;
  o.max_jobs = 2;
  JobCache cache(o, &drops, NullLog());
  Inboxes in;
  in.Everything(f, "a");
  in.Everything(f, "b");
  cache.Poll(in.All());
  for (int i = 0; i < 5; ++i) {
    msg::JobSpec bad = f.Job("peer" + std::to_string(i));
    bad.epoch(0);  // not a valid epoch
    in.jobs.Push(bad);
  }
  EXPECT_TRUE(cache.Poll(in.All()).empty());
  EXPECT_EQ(cache.job_ids(), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(cache.evictions(), 0u);
  EXPECT_EQ(drops.by_topic().at("job"), 5u);
  EXPECT_TRUE(cache.Find("a")->InputsReady(1));
  EXPECT_TRUE(cache.Find("b")->InputsReady(1));
  // A valid one still makes room, and its inputs reach it.
  in.Everything(f, "c");
  EXPECT_EQ(cache.Poll(in.All()), (std::vector<std::string>{"c"}));
  EXPECT_EQ(cache.evictions(), 1u);
  EXPECT_EQ(cache.jobs(), 2u);
  ASSERT_NE(cache.Find("c"), nullptr);
  EXPECT_TRUE(cache.Find("c")->InputsReady(1));
}

TEST(JobCacheTest, TheByteBoundEvictsToo) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  // Measure two jobs, then bound a cache to just over their bytes: the third evicts one.
  JobCache measure({}, &drops, NullLog());
  Inboxes m;
  m.Everything(f, "a");
  m.Everything(f, "b");
  measure.Poll(m.All());
  JobCacheOptions o;
  o.max_bytes = measure.bytes() + 1;
  JobCache cache(o, &drops, NullLog());
  Inboxes in;
  in.Everything(f, "a");
  in.Everything(f, "b");
  cache.Poll(in.All());
  EXPECT_EQ(cache.jobs(), 2u);
  in.Everything(f, "c");
  cache.Poll(in.All());
  EXPECT_EQ(cache.evictions(), 1u);
  EXPECT_EQ(cache.jobs(), 2u);
  EXPECT_LE(cache.bytes(), o.max_bytes);
  EXPECT_NE(cache.Find("c"), nullptr);
}

TEST(JobCacheTest, OnlyJobAndInvalidAnnouncementsAreDropped) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCacheOptions o;
  o.only_job = "mine";
  JobCache cache(o, &drops, NullLog());
  Inboxes in;
  in.jobs.Push(f.Job("other"));
  msg::JobSpec bad = f.Job("mine");
  bad.epoch(0);  // not a valid epoch
  in.jobs.Push(bad);
  cache.Poll(in.All());
  EXPECT_EQ(cache.jobs(), 0u);
  EXPECT_EQ(drops.by_topic().at("job"), 2u);
  in.Everything(f, "mine");
  cache.Poll(in.All());
  EXPECT_NE(cache.Find("mine"), nullptr);
  o.max_jobs = 0;
  EXPECT_THROW(JobCache(o, &drops, NullLog()), std::invalid_argument);
}

TEST(JobCacheTest, AWorkerOfOneJobHoldsNothingOfAnotherJob) {
  // What the hostile peer sends every 0.1 s (tests/integration/hostile_peer.cc): layers and
  // models of a job never announced. A worker of one job can never see it announced, so
  // holding them (up to max_early, 100000 of each) grew a flooded worker's memory without
  // bound: 30 MB -> 97 MB in 40 s, with no task at all.
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCacheOptions o;
  o.only_job = "mine";
  JobCache cache(o, &drops, NullLog());
  Inboxes in;
  for (int k = 0; k <= 3; ++k) in.reach.Push(f.Layer("intruder", k));
  in.models.Push(f.Model("intruder", 2));
  cache.Poll(in.All());
  EXPECT_EQ(cache.held_early(), 0u);
  EXPECT_EQ(cache.held_early_bytes(), 0u);
  EXPECT_EQ(drops.by_topic().at("reach"), 4u);
  EXPECT_EQ(drops.by_topic().at("model"), 1u);
  // Its own job's inputs before its announcement are still held, then routed.
  in.reach.Push(f.Layer("mine", 3));
  cache.Poll(in.All());
  EXPECT_EQ(cache.held_early(), 1u);
  in.jobs.Push(f.Job("mine"));
  cache.Poll(in.All());
  ASSERT_NE(cache.Find("mine"), nullptr);
  EXPECT_TRUE(cache.Find("mine")->HasReach(3));
  EXPECT_EQ(cache.held_early(), 0u);
  EXPECT_EQ(drops.total(), 5u);
}

TEST(JobCacheTest, WhatIsHeldBeforeItsJobIsBoundedInBytes) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  const msg::ReachLayerMsg layer = f.Layer("late", 1);
  const std::size_t layer_bytes = (layer.soc_lo().size() + layer.soc_hi().size()) * sizeof(float);
  ASSERT_GT(layer_bytes, 0u);
  JobCacheOptions o;
  o.max_early_bytes = 2 * layer_bytes;  // two layers
  JobCache cache(o, &drops, NullLog());
  Inboxes in;
  for (int i = 0; i < 3; ++i) in.reach.Push(layer);
  cache.Poll(in.All());
  EXPECT_EQ(cache.held_early(), 2u);
  EXPECT_EQ(cache.held_early_bytes(), 2 * layer_bytes);
  EXPECT_EQ(drops.by_topic().at("reach"), 1u);
  // Announced: what was held goes to the job, and the bound is free again.
  in.jobs.Push(f.Job("late"));
  cache.Poll(in.All());
  ASSERT_NE(cache.Find("late"), nullptr);
  EXPECT_TRUE(cache.Find("late")->HasReach(1));
  EXPECT_EQ(cache.held_early(), 0u);
  EXPECT_EQ(cache.held_early_bytes(), 0u);
  o.max_early_bytes = 0;
  EXPECT_THROW(JobCache(o, &drops, NullLog()), std::invalid_argument);
}

TEST(JobCacheTest, AJobWhoseAnnouncingWriterLeftGoesOnceNoTaskOfItIsHeld) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCache cache({}, &drops, NullLog());
  Inboxes in;
  in.jobs.Push(f.Job("a"), "job-writer-a");
  in.jobs.Push(f.Job("b"), "job-writer-b");
  for (int k = 0; k <= 3; ++k) in.reach.Push(f.Layer("a", k), "reach-writer-a");
  cache.Poll(in.All());
  ASSERT_EQ(cache.jobs(), 2u);
  // a's writer leaves while a task of a is held: a stays until the task is done.
  cache.SetBusy({"a"});
  in.jobs.Leave("job-writer-a");
  cache.Poll(in.All());
  ASSERT_NE(cache.Find("a"), nullptr);
  EXPECT_EQ(cache.retirements(), 0u);
  cache.SetBusy({});
  cache.Poll(in.All());
  EXPECT_EQ(cache.Find("a"), nullptr);
  ASSERT_NE(cache.Find("b"), nullptr);  // its writer is still there
  EXPECT_EQ(cache.retirements(), 1u);
  EXPECT_EQ(cache.evictions(), 0u);
  // Retired, not evicted: what comes of a afterwards is held for its next announcement (a
  // service restarted or asked again), not dropped.
  in.reach.Push(f.Layer("a", 3), "reach-writer-a2");
  cache.Poll(in.All());
  EXPECT_EQ(cache.held_early(), 1u);
  in.jobs.Push(f.Job("a", 2), "job-writer-a2");
  cache.Poll(in.All());
  ASSERT_NE(cache.Find("a"), nullptr);
  EXPECT_TRUE(cache.Find("a")->HasReach(3));
  // The first writer's departure, reported again late, concerns the job no more.
  in.jobs.Leave("job-writer-a");
  cache.Poll(in.All());
  EXPECT_NE(cache.Find("a"), nullptr);
  // b announced again with the same content by a restarted service (a new epoch, another
  // writer): the old writer's departure leaves it held, the new one's retires it.
  in.jobs.Push(f.Job("b", 2), "job-writer-b2");
  cache.Poll(in.All());
  in.jobs.Leave("job-writer-b");
  cache.Poll(in.All());
  ASSERT_NE(cache.Find("b"), nullptr);
  EXPECT_EQ(cache.Find("b")->content().epoch, 2u);
  // The held epoch delivered again by a third writer: either one keeps it.
  in.jobs.Push(f.Job("b", 2), "job-writer-b2-copy");
  cache.Poll(in.All());
  in.jobs.Leave("job-writer-b2");
  cache.Poll(in.All());
  ASSERT_NE(cache.Find("b"), nullptr);
  in.jobs.Leave("job-writer-b2-copy");
  cache.Poll(in.All());
  EXPECT_EQ(cache.Find("b"), nullptr);
  in.jobs.Push(f.Job("b", 3), "job-writer-b3");
  cache.Poll(in.All());
  ASSERT_NE(cache.Find("b"), nullptr);
  // An announcement sent just before its writer left, taken in the same poll: not held.
  in.jobs.Push(f.Job("c"), "job-writer-c");
  in.jobs.Leave("job-writer-c");
  EXPECT_TRUE(cache.Poll(in.All()).empty());
  EXPECT_EQ(cache.Find("c"), nullptr);
  EXPECT_EQ(cache.job_ids(), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(cache.retirements(), 3u);
  EXPECT_EQ(drops.total(), 0u);
}

msg::JobProgressMsg Progress(const std::string& job_id, const char* state) {
  msg::JobProgressMsg p;
  p.job_id(job_id);
  p.steps_total(3);
  p.step(0);
  p.state(state);
  p.last_fit_rmse(std::numeric_limits<double>::quiet_NaN());
  p.eta_s(std::numeric_limits<double>::quiet_NaN());
  return p;
}

// Senders are "<participant>|<entity>" (dds::SenderOf): the service "svc" announces its jobs
// with its job writer "svc|1" and says how they go with its progress writer "svc|5".
TEST(JobCacheTest, AJobThatEndedByTheWordOfItsAnnouncerGoes) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCache cache({}, &drops, NullLog());
  Inboxes in;
  idl::QueueInbox<msg::JobProgressMsg> progress;
  JobInboxes all = in.All();
  all.progress = &progress;
  in.jobs.Push(f.Job("a"), "svc|1");
  cache.Poll(all);
  ASSERT_NE(cache.Find("a"), nullptr);
  // Another participant cannot end it.
  progress.Push(Progress("a", idl::kJobDone), "peer|5");
  cache.Poll(all);
  ASSERT_NE(cache.Find("a"), nullptr);
  // Its service can, once no task of it is held.
  cache.SetBusy({"a"});
  progress.Push(Progress("a", idl::kJobDone), "svc|5");
  cache.Poll(all);
  ASSERT_NE(cache.Find("a"), nullptr);
  cache.SetBusy({});
  cache.Poll(all);
  EXPECT_EQ(cache.Find("a"), nullptr);
  EXPECT_EQ(cache.retirements(), 1u);
  // A late worker may get a job's end before its announcement and inputs: none is kept, and
  // what came before the end goes with it.
  in.reach.Push(f.Layer("c", 1), "svc|2");
  cache.Poll(all);
  EXPECT_EQ(cache.held_early(), 1u);
  progress.Push(Progress("c", idl::kJobCancelled), "svc|5");
  cache.Poll(all);
  EXPECT_EQ(cache.held_early(), 0u);
  in.jobs.Push(f.Job("c"), "svc|1");
  in.reach.Push(f.Layer("c", 2), "svc|2");
  EXPECT_TRUE(cache.Poll(all).empty());
  EXPECT_EQ(cache.Find("c"), nullptr);
  EXPECT_EQ(cache.held_early(), 0u);
  // Served again: its service says it runs, then announces it; it is held.
  progress.Push(Progress("c", idl::kJobStarting), "svc|5");
  in.jobs.Push(f.Job("c", 2), "svc|7");
  cache.Poll(all);
  ASSERT_NE(cache.Find("c"), nullptr);
  // Whoever announced an older epoch has no word once a newer one is held (a peer that
  // announced the job's content first, with epoch 1).
  in.jobs.Push(f.Job("e", 1), "peer|1");
  in.jobs.Push(f.Job("e", 2), "svc|1");
  cache.Poll(all);
  progress.Push(Progress("e", idl::kJobDone), "peer|5");
  cache.Poll(all);
  ASSERT_NE(cache.Find("e"), nullptr);
  EXPECT_EQ(cache.Find("e")->content().epoch, 2u);
  // A restarted service's word counts once it has announced the job again.
  in.jobs.Push(f.Job("d"), "old|1");
  progress.Push(Progress("d", idl::kJobFailed), "new|5");
  cache.Poll(all);
  ASSERT_NE(cache.Find("d"), nullptr);
  in.jobs.Push(f.Job("d", 2), "new|1");  // the same content, a new epoch
  cache.Poll(all);
  EXPECT_EQ(cache.Find("d"), nullptr);
  // A refusal is about a request, not the job; a malformed progress is dropped, counted.
  progress.Push(Progress("c", idl::kJobRefused), "svc|5");
  msg::JobProgressMsg bad = Progress("c", idl::kJobDone);
  bad.step(7);  // beyond steps_total
  progress.Push(bad, "svc|5");
  cache.Poll(all);
  ASSERT_NE(cache.Find("c"), nullptr);
  EXPECT_EQ(drops.total(), 1u);
  EXPECT_EQ(drops.by_topic().at("job_progress"), 1u);
  EXPECT_EQ(cache.retirements(), 2u);  // a, d (c was never taken)
}

TEST(JobCacheTest, WhatIsHeldBeforeItsJobFromAWriterThatLeftGoes) {
  const Fixture f;
  runtime::DropCounter drops(NullLog());
  JobCache cache({}, &drops, NullLog());
  Inboxes in;
  for (int k = 0; k <= 3; ++k) in.reach.Push(f.Layer("late", k), "reach-writer");
  const msg::ModelMsg model = f.Model("late", 2);
  in.models.Push(model, "model-writer");
  cache.Poll(in.All());
  ASSERT_EQ(cache.held_early(), 5u);
  in.reach.Leave("reach-writer");
  cache.Poll(in.All());
  EXPECT_EQ(cache.held_early(), 1u);
  EXPECT_EQ(cache.held_early_bytes(), model.params().size() * sizeof(double));
  in.models.Leave("model-writer");
  cache.Poll(in.All());
  EXPECT_EQ(cache.held_early(), 0u);
  EXPECT_EQ(cache.held_early_bytes(), 0u);
  EXPECT_EQ(drops.total(), 0u);
}

}  // namespace
}  // namespace powerflex::service
