// service::JobIntake (the job, R(k) and the models of a worker and a controller) fed through
// idl::QueueInbox, the in-memory stand-in for the DDS readers: what is held before the job and
// its one cap, what is dropped and why, epochs, versions, and the inputs a task needs.
#include "powerflex/service/job_intake.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include <spdlog/sinks/null_sink.h>

#include "powerflex/core/reachable_set.h"
#include "powerflex/io/digest.h"
#include "intake_fixture.h"
#include "test_util.h"

namespace powerflex::service {
namespace {

using test_intake::Fixture;
using test_intake::Inboxes;
using test_intake::NullLog;

TEST(JobIntakeTest, LayersAndModelsBeforeTheJobAreHeldThenApplied) {
  const Fixture f;
  Inboxes in;
  runtime::DropCounter drops(NullLog());
  JobIntake intake({}, &drops, NullLog());
  for (int k = 0; k <= 3; ++k) in.reach.Push(f.Layer("job-1", k));
  in.models.Push(f.Model("job-1", 2, 1));
  EXPECT_FALSE(intake.Poll(in.All()));
  EXPECT_FALSE(intake.has_job());
  EXPECT_EQ(intake.held_early(), 5u);
  EXPECT_FALSE(intake.InputsReady(1));
  in.jobs.Push(f.Job("job-1", 1));
  EXPECT_TRUE(intake.Poll(in.All()));
  EXPECT_EQ(intake.held_early(), 0u);
  EXPECT_EQ(intake.steps(), 3);
  EXPECT_TRUE(intake.ReachComplete());
  EXPECT_EQ(drops.total(), 0u);
  // Task inputs: step 2 needs R(3) only (phi_3 = psi); step 1 needs phi_2 (here); step 0
  // needs phi_1 (missing).
  EXPECT_TRUE(intake.InputsReady(2));
  EXPECT_TRUE(intake.InputsReady(1));
  EXPECT_FALSE(intake.InputsReady(0));
  EXPECT_FALSE(intake.InputsReady(3));  // no step 3 task
  EXPECT_FALSE(intake.InputsReady(-1));
  // The received layers are the sent ones, bit for bit.
  for (int k = 0; k <= 3; ++k) {
    EXPECT_EQ(intake.reach()->Report(k).soc_min, f.reach->Report(k).soc_min) << k;
    EXPECT_EQ(intake.reach()->Report(k).soc_max, f.reach->Report(k).soc_max) << k;
  }
}

TEST(JobIntakeTest, OneCapForWhatIsHeldBeforeTheJob) {
  const Fixture f;
  Inboxes in;
  runtime::DropCounter drops(NullLog());
  JobIntakeOptions o;
  o.max_early = 3;
  JobIntake intake(o, &drops, NullLog());
  for (int i = 0; i < 5; ++i) in.reach.Push(f.Layer("job-1", 0));
  for (int i = 0; i < 4; ++i) in.models.Push(f.Model("job-1", 0, 1));
  intake.Poll(in.All());
  EXPECT_EQ(intake.held_early(), 6u);  // 3 of each kind
  EXPECT_EQ(drops.by_topic().at("reach"), 2u);
  EXPECT_EQ(drops.by_topic().at("model"), 1u);
}

TEST(JobIntakeTest, AnotherJobsLayersAndModelsAreNotHeldBeforeTheJob) {
  // An intake of one job (a controller's --job) drops another job's inputs at once instead of
  // holding them until its job is known.
  const Fixture f;
  Inboxes in;
  runtime::DropCounter drops(NullLog());
  JobIntakeOptions o;
  o.job_id = "job-1";
  JobIntake intake(o, &drops, NullLog());
  in.reach.Push(f.Layer("intruder", 0));
  in.models.Push(f.Model("intruder", 1));
  in.reach.Push(f.Layer("job-1", 0));
  intake.Poll(in.All());
  EXPECT_EQ(intake.held_early(), 1u);  // job-1's layer only
  EXPECT_EQ(drops.by_topic().at("reach"), 1u);
  EXPECT_EQ(drops.by_topic().at("model"), 1u);
}

TEST(JobIntakeTest, ForeignAndMalformedMessagesAreDroppedWithTheirTopic) {
  const Fixture f;
  Inboxes in;
  runtime::DropCounter drops(NullLog());
  JobIntakeOptions o;
  o.job_id = "job-1";
  JobIntake intake(o, &drops, NullLog());
  in.jobs.Push(f.Job("job-2", 1));  // another job
  in.jobs.Push(f.Job("job-1", 1));
  in.reach.Push(f.Layer("job-2", 0));  // another job's layer
  msg::ReachLayerMsg bad = f.Layer("job-1", 1);
  bad.soc_lo().pop_back();  // inconsistent sizes
  in.reach.Push(bad);
  msg::ModelMsg wrong = f.Model("job-1", 1, 1);
  wrong.config_digest(std::string(64, 'f'));  // not this job's config
  in.models.Push(wrong);
  EXPECT_TRUE(intake.Poll(in.All()));
  EXPECT_EQ(intake.content().job_id, "job-1");
  EXPECT_EQ(drops.by_topic().at("job"), 1u);
  EXPECT_EQ(drops.by_topic().at("reach"), 2u);
  EXPECT_EQ(drops.by_topic().at("model"), 1u);
  EXPECT_EQ(intake.reach_count(), 0);
  EXPECT_FALSE(intake.latest().Has(1));
}

TEST(JobIntakeTest, AWorkerFollowsEpochsAndKeepsInputsOfTheSameContent) {
  const Fixture f;
  Inboxes in;
  runtime::DropCounter drops(NullLog());
  JobIntake intake({}, &drops, NullLog());
  in.jobs.Push(f.Job("job-1", 1));
  in.reach.Push(f.Layer("job-1", 3));
  in.models.Push(f.Model("job-1", 2, 1));
  intake.Poll(in.All());
  // A restarted coordinator: the same job under epoch 2 keeps what was received.
  in.jobs.Push(f.Job("job-1", 2));
  EXPECT_FALSE(intake.Poll(in.All()));
  EXPECT_EQ(intake.content().epoch, 2u);
  EXPECT_TRUE(intake.InputsReady(2));
  EXPECT_TRUE(intake.latest().Has(2));
  // An older epoch is refused; a re-delivery of the current one is not a drop.
  in.jobs.Push(f.Job("job-1", 1));
  in.jobs.Push(f.Job("job-1", 2));
  intake.Poll(in.All());
  EXPECT_EQ(drops.by_topic().at("job"), 1u);
  // A newer model version replaces the step's network; an older one is refused.
  in.models.Push(f.Model("job-1", 2, 3, 7));
  in.models.Push(f.Model("job-1", 2, 2, 9));
  intake.Poll(in.All());
  EXPECT_EQ(drops.by_topic().at("model"), 1u);
  Mlp seven(1, {4});
  seven.InitializeNguyenWidrow(7);
  EXPECT_EQ(intake.latest().net(2).params(), seven.params());
  // Other content under a newer epoch starts over.
  Fixture g;
  g.config.vehicle.mass_kg += 1.0;
  g.digest = io::ConfigDigest(g.config);
  in.jobs.Push(g.Job("job-1", 3));
  EXPECT_TRUE(intake.Poll(in.All()));
  EXPECT_EQ(intake.reach_count(), 0);
  EXPECT_FALSE(intake.latest().Has(2));
}

TEST(JobIntakeTest, AControllerKeepsItsJobAndEachVersionApart) {
  const Fixture f;
  Inboxes in;
  runtime::DropCounter drops(NullLog());
  JobIntakeOptions o;
  o.job_id = "job-1";
  o.follow_epochs = false;
  o.keep_versions = true;
  JobIntake intake(o, &drops, NullLog());
  in.jobs.Push(f.Job("job-1", 1));
  for (int k = 0; k < 3; ++k) in.models.Push(f.Model("job-1", k, 2));
  in.models.Push(f.Model("job-1", 0, 1));
  in.models.Push(f.Model("job-1", 1, 1));
  intake.Poll(in.All());
  EXPECT_EQ(intake.version_steps(2), 3);
  EXPECT_EQ(intake.version_steps(1), 2);
  EXPECT_EQ(intake.most_version_steps(), 3);
  EXPECT_EQ(intake.newest_complete_version(), 2u);
  in.models.Push(f.Model("job-1", 2, 1));
  intake.Poll(in.All());
  EXPECT_EQ(intake.newest_complete_version(), 2u);  // version 1 complete too, but older
  EXPECT_NE(intake.version(1), nullptr);
  EXPECT_EQ(intake.version(7), nullptr);
  // A later announcement of other content, even a newer epoch, does not change the
  // controller's job: it is dropped and counted.
  Fixture g;
  g.config.vehicle.mass_kg += 1.0;
  in.jobs.Push(g.Job("job-1", 5));
  EXPECT_FALSE(intake.Poll(in.All()));
  EXPECT_EQ(intake.content().epoch, 1u);
  EXPECT_EQ(drops.total(), 1u);
  EXPECT_EQ(drops.by_topic().at("job"), 1u);
  // The same content under a newer epoch (a restarted coordinator) keeps every input and
  // moves the held epoch on, so an older epoch is then refused as such.
  in.jobs.Push(f.Job("job-1", 6));
  EXPECT_FALSE(intake.Poll(in.All()));
  EXPECT_EQ(intake.content().epoch, 6u);
  EXPECT_EQ(intake.newest_complete_version(), 2u);
  EXPECT_EQ(drops.total(), 1u);
  in.jobs.Push(f.Job("job-1", 2));
  EXPECT_FALSE(intake.Poll(in.All()));
  EXPECT_EQ(drops.by_topic().at("job"), 2u);
  // A malformed announcement after the job is fixed is counted too.
  msg::JobSpec bad = f.Job("job-1", 7);
  bad.epoch(0);
  in.jobs.Push(bad);
  EXPECT_FALSE(intake.Poll(in.All()));
  EXPECT_EQ(drops.by_topic().at("job"), 3u);
  EXPECT_EQ(intake.content().epoch, 6u);
}

TEST(JobIntakeTest, OptionsAreChecked) {
  runtime::DropCounter drops(NullLog());
  JobIntakeOptions o;
  o.max_early = 0;
  EXPECT_THROW(JobIntake(o, &drops, NullLog()), std::invalid_argument);
  o.max_early = 10;
  o.job_id = "bad id";
  EXPECT_THROW(JobIntake(o, &drops, NullLog()), std::invalid_argument);
  EXPECT_THROW(JobIntake({}, nullptr, NullLog()), std::invalid_argument);
}

}  // namespace
}  // namespace powerflex::service
