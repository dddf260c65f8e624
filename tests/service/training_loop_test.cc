// RunDistributedTraining over the in-memory transport: the models are bit-identical to the
// in-process TrainAdp (same io::ModelSetDigest) with 1, 2 and 3 workers, with results
// shuffled, delayed and duplicated, with a worker killed in the middle of a step, a hung
// worker caught by the deadline, all workers gone for a while, and a resumed job. Time is a
// ManualClock advanced by the transport: nothing here sleeps or measures wall time.

#include "powerflex/service/training_loop.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <set>
#include <stdexcept>
#include <vector>

#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/model_set_io.h"
#include "powerflex/service/in_memory_transport.h"
#include "test_util.h"

namespace powerflex::service {
namespace {

ProblemConfig SmallConfig() {
  ProblemConfig cfg;
  cfg.adp.samples_per_step = 60;
  cfg.adp.hidden_layers = {6};
  cfg.adp.max_iterations = 40;
  cfg.reach.cell_dx_m = 0.1;
  cfg.reach.cell_dv_mps = 0.1;
  return cfg;
}

// One problem per mode, with its in-process reference, shared by the tests.
struct Problem {
  explicit Problem(Mode m, const ProblemConfig& config = SmallConfig())
      : mode(m),
        model(config, test::PriusEngine(),
              io::LoadDriveCycleCsv(test::DataPath("cycle_udds.csv")).Segment(190, 196)),
        reach(ReachableSets::Compute(model, mode, 2)),
        reference(TrainAdp(model, reach, mode, 2, &reference_reports)),
        digest(io::ModelSetDigest(reference)) {}
  Mode mode;
  VehicleModel model;
  ReachableSets reach;
  std::vector<AdpStepReport> reference_reports;
  AdpModelSet reference;
  std::string digest;
};

const Problem& Flexible() {
  static const Problem p(Mode::kFlexible);
  return p;
}
const Problem& Fixed() {
  static const Problem p(Mode::kFixed);
  return p;
}
// An ensemble of three members per step (AdpOptions::ensemble_size).
const Problem& Ensemble() {
  static const Problem p(Mode::kFlexible, [] {
    ProblemConfig cfg = SmallConfig();
    cfg.adp.ensemble_size = 3;
    return cfg;
  }());
  return p;
}

DistributedTrainingOptions Options(int task_size = 7) {
  DistributedTrainingOptions o;
  o.job_id = "job-test";
  o.scheduler.task_size = task_size;
  o.scheduler.in_flight_per_thread = 2;
  o.scheduler.task_deadline = std::chrono::seconds(30);
  o.poll_interval = std::chrono::milliseconds(100);
  return o;
}

// A transport, its clock, and what the loop reported.
struct Harness {
  explicit Harness(const Problem& p, const InMemoryTransportOptions& topt = {})
      : problem(p), transport(p.model, p.reach, p.mode, &clock, topt) {}

  AdpModelSet Run(const DistributedTrainingOptions& options, DistributedCallbacks callbacks = {},
                  const AdpModelSet* resume = nullptr) {
    auto user_poll = callbacks.on_poll;
    callbacks.on_poll = [&, user_poll](const StepProgress& progress) {
      last = progress;
      ++polls;
      if (progress.waiting_for_workers) ++waiting_polls;
      if (user_poll) user_poll(progress);
    };
    // A bound instead of a hang if the loop stopped making progress (the test then fails).
    auto user_stop = callbacks.should_stop;
    callbacks.should_stop = [&, user_stop] {
      return polls > kMaxPolls || (user_stop && user_stop());
    };
    ServiceTransport t{&transport, &transport, &transport, &transport};
    return RunDistributedTraining(problem.model, problem.reach, problem.mode, options, t, clock,
                                  &reports, callbacks, resume);
  }

  static constexpr int kMaxPolls = 20000;
  const Problem& problem;
  ManualClock clock;
  InMemoryTransport transport;
  std::vector<AdpStepReport> reports;
  StepProgress last;
  int polls = 0;
  int waiting_polls = 0;
};

void ExpectSameAsReference(const Harness& h, const AdpModelSet& set) {
  const Problem& p = h.problem;
  ASSERT_TRUE(set.Complete());
  EXPECT_EQ(io::ModelSetDigest(set), p.digest);
  // What the workers received through the publisher is the same set.
  EXPECT_EQ(io::ModelSetDigest(h.transport.published()), p.digest);
  ASSERT_EQ(h.reports.size(), p.reference_reports.size());
  for (std::size_t i = 0; i < h.reports.size(); ++i) {
    EXPECT_EQ(h.reports[i].step, p.reference_reports[i].step);
    EXPECT_EQ(h.reports[i].dropped, p.reference_reports[i].dropped);
    EXPECT_EQ(h.reports[i].target_mean, p.reference_reports[i].target_mean);
    EXPECT_EQ(h.reports[i].fit.iterations, p.reference_reports[i].fit.iterations);
  }
}

class WorkerCountTest : public ::testing::TestWithParam<int> {};

TEST_P(WorkerCountTest, BitIdenticalToTrainAdp) {
  Harness h(Flexible());
  for (int i = 1; i <= GetParam(); ++i) h.transport.AddWorker("w" + std::to_string(i), i);
  const AdpModelSet set = h.Run(Options());
  ExpectSameAsReference(h, set);
  EXPECT_EQ(h.last.counters.duplicates, 0);
  EXPECT_EQ(h.last.counters.reassigned_lost, 0);
  // Every worker did some of the work.
  for (int i = 1; i <= GetParam(); ++i) {
    EXPECT_GT(h.transport.tasks_received("w" + std::to_string(i)), 0) << "w" << i;
  }
}

INSTANTIATE_TEST_SUITE_P(Workers, WorkerCountTest, ::testing::Values(1, 2, 3));

TEST(DistributedTrainingTest, FixedModeBitIdenticalWithTwoWorkers) {
  Harness h(Fixed());
  h.transport.AddWorker("a", 1);
  h.transport.AddWorker("b", 1);
  const AdpModelSet set = h.Run(Options(11));
  ExpectSameAsReference(h, set);
}

TEST(DistributedTrainingTest, ShuffledDelayedDuplicatedResultsAndAWorkerKilledMidStep) {
  InMemoryTransportOptions topt;
  topt.seed = 7;
  topt.shuffle_results = true;
  topt.max_delay_polls = 3;
  topt.duplicate_probability = 0.3;
  Harness h(Flexible(), topt);
  h.transport.AddWorker("w1", 1);
  h.transport.AddWorker("w2", 2);
  h.transport.AddWorker("w3", 1);
  // w2 dies on its 13th task: the third step it works on, with tasks in flight.
  h.transport.KillWorkerAfterTasks("w2", 13);
  const AdpModelSet set = h.Run(Options(5));
  ExpectSameAsReference(h, set);
  EXPECT_GT(h.transport.duplicates_delivered(), 0);
  EXPECT_GT(h.last.counters.duplicates, 0);
  EXPECT_GT(h.last.counters.reassigned_lost, 0);
  EXPECT_EQ(h.last.workers.count("w2"), 0u);
  EXPECT_EQ(h.last.counters.mismatched, 0);
}

TEST(DistributedTrainingTest, HungWorkerIsCaughtByTheDeadlineAndItsLateResultsDropped) {
  Harness h(Flexible());
  h.transport.AddWorker("hung", 1);
  h.transport.AddWorker("ok", 1);
  h.transport.SetHung("hung", true);
  DistributedCallbacks cb;
  // It wakes up during step 2 and delivers everything it held: late, some already done.
  cb.on_poll = [&](const StepProgress& p) {
    if (p.step == 2) h.transport.SetHung("hung", false);
  };
  DistributedTrainingOptions o = Options();
  o.scheduler.task_deadline = std::chrono::seconds(2);
  const AdpModelSet set = h.Run(o, cb);
  ExpectSameAsReference(h, set);
  EXPECT_GT(h.last.counters.reassigned_deadline, 0);
  EXPECT_GT(h.last.counters.duplicates + h.last.counters.stale +
                h.last.counters.older_attempts_accepted,
            0);
}

TEST(DistributedTrainingTest, WaitsWithoutWorkersAndContinuesWhenOneComes) {
  Harness h(Flexible());
  DistributedCallbacks cb;
  bool killed = false;
  int waited_since_kill = 0;
  cb.on_poll = [&](const StepProgress& p) {
    // Nobody at the start: a worker joins after 5 polls of waiting.
    if (!killed && p.waiting_for_workers && h.waiting_polls == 5) h.transport.AddWorker("a", 1);
    // In step 3, with some tasks done, every worker dies; a new one comes 5 polls later.
    if (!killed && p.step == 3 && p.tasks_done >= 2) {
      h.transport.KillWorker("a");
      killed = true;
    }
    if (killed && p.waiting_for_workers && ++waited_since_kill == 5) {
      h.transport.AddWorker("b", 2);
    }
  };
  const AdpModelSet set = h.Run(Options(), cb);
  ExpectSameAsReference(h, set);
  EXPECT_TRUE(killed);
  EXPECT_GE(h.waiting_polls, 10);
  EXPECT_GT(h.transport.tasks_received("b"), 0);
}

TEST(DistributedTrainingTest, InjectedBadAndStaleOutcomesAreDropped) {
  Harness h(Flexible());
  h.transport.AddWorker("a", 1);
  DistributedCallbacks cb;
  cb.on_poll = [&](const StepProgress& p) {
    if (p.step != 2 || h.transport.sent().empty()) return;
    const TaskAssignment& t = h.transport.sent().back();
    TaskOutcome bad;
    bad.job_id = t.job_id;
    bad.step = t.step;
    bad.task_id = t.task_id;
    bad.attempt = t.attempt;
    bad.worker_id = "intruder";
    bad.first_sample = t.first_sample;
    bad.targets = Eigen::VectorXd::Zero(t.states.cols() + 1);  // wrong size
    bad.argmin.resize(static_cast<std::size_t>(t.states.cols()) + 1);
    bad.status.resize(static_cast<std::size_t>(t.states.cols()) + 1, TargetStatus::kOk);
    h.transport.InjectOutcome(bad);
    TaskOutcome other_job = bad;
    other_job.job_id = "other-job";
    h.transport.InjectOutcome(other_job);
    TaskOutcome old_step = bad;
    old_step.step = 3;
    h.transport.InjectOutcome(old_step);
  };
  const AdpModelSet set = h.Run(Options(), cb);
  ExpectSameAsReference(h, set);
  EXPECT_GT(h.last.counters.mismatched, 0);
  EXPECT_GT(h.last.counters.stale, 0);
}

TEST(DistributedTrainingTest, ResumedJobRepublishesAndEndsBitIdentical) {
  const Problem& p = Flexible();
  const int n = p.model.steps();
  AdpModelSet partial(p.mode, n, p.model.config().adp.clamp_nonnegative,
                      p.model.config().adp.target_log_scale_g);
  for (int k = n - 1; k >= 3; --k) partial.Set(k, p.reference.net(k), p.reference.fit(k));
  Harness h(p);
  h.transport.AddWorker("a", 1);
  const AdpModelSet set = h.Run(Options(), {}, &partial);
  ASSERT_TRUE(set.Complete());
  EXPECT_EQ(io::ModelSetDigest(set), p.digest);
  EXPECT_EQ(io::ModelSetDigest(h.transport.published()), p.digest);
  EXPECT_EQ(h.transport.publish_count(), n);
  EXPECT_EQ(h.reports.size(), 3u);  // steps 2, 1, 0 trained
}

TEST(DistributedTrainingTest, StopReturnsThePartialSet) {
  Harness h(Flexible());
  h.transport.AddWorker("a", 1);
  DistributedCallbacks cb;
  int steps_done = 0;
  cb.on_step = [&](const AdpStepReport&, int) { ++steps_done; };
  cb.should_stop = [&] { return steps_done == 2; };
  const AdpModelSet set = h.Run(Options(), cb);
  EXPECT_FALSE(set.Complete());
  const int n = h.problem.model.steps();
  EXPECT_TRUE(set.Has(n - 1));
  EXPECT_TRUE(set.Has(n - 2));
  EXPECT_FALSE(set.Has(n - 3));
}

// The coordinator writes a step's fits.csv row in on_step and its checkpoint on publish: the row
// must come first, or a kill between the two leaves a checkpointed step without its row.
TEST(DistributedTrainingTest, EachStepIsReportedBeforeItIsPublished) {
  Harness h(Flexible());
  h.transport.AddWorker("a", 1);
  const int n = h.problem.model.steps();
  std::vector<int> published_at_report;
  DistributedCallbacks cb;
  cb.on_step = [&](const AdpStepReport& r, int) {
    EXPECT_FALSE(h.transport.published().Has(r.step)) << "step " << r.step;
    published_at_report.push_back(h.transport.publish_count());
  };
  const AdpModelSet set = h.Run(Options(), cb);
  ASSERT_TRUE(set.Complete());
  std::vector<int> expected(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) expected[static_cast<std::size_t>(i)] = i;  // 0, 1, ... before
  EXPECT_EQ(published_at_report, expected);
  EXPECT_EQ(h.transport.publish_count(), n);
}

// An ensemble (adp.ensemble_size) is fitted by the coordinator's FitAndStoreStep exactly as
// in process: the same stored networks, bit for bit.
TEST(DistributedTrainingTest, EnsembleBitIdenticalToTrainAdp) {
  ProblemConfig cfg = SmallConfig();
  cfg.adp.ensemble_size = 3;
  const Problem p(Mode::kFlexible, cfg);
  Harness h(p);
  h.transport.AddWorker("a", 1);
  h.transport.AddWorker("b", 2);
  const AdpModelSet set = h.Run(Options());
  ExpectSameAsReference(h, set);
  EXPECT_EQ(set.net(0).hidden(), (std::vector<int>{18}));
}

// Sampling along the controller's run (adp.focus_passes) and the exact tail
// (adp.exact_tail_steps) are not distributed features yet: they are refused, naming the key,
// not silently trained as the plain method.
TEST(DistributedTrainingTest, RefusesInProcessOnlyOptions) {
  ProblemConfig focus = SmallConfig();
  focus.adp.focus_passes = 1;
  ProblemConfig tail = SmallConfig();
  tail.adp.exact_tail_steps = 2;
  EXPECT_EQ(InProcessOnlyOption(SmallConfig()), "");
  for (const auto& [cfg, key] : {std::pair{focus, "adp.focus_passes = 1"},
                                 std::pair{tail, "adp.exact_tail_steps = 2"}}) {
    EXPECT_THAT(InProcessOnlyOption(cfg), ::testing::HasSubstr(key));
    const VehicleModel model(cfg, test::PriusEngine(),
                             io::LoadDriveCycleCsv(test::DataPath("cycle_udds.csv")).Segment(190, 196));
    Harness h(Flexible());
    ServiceTransport t{&h.transport, &h.transport, &h.transport, &h.transport};
    try {
      RunDistributedTraining(model, h.problem.reach, Mode::kFlexible, Options(), t, h.clock);
      FAIL() << "no exception for " << key;
    } catch (const std::invalid_argument& e) {
      EXPECT_THAT(e.what(), ::testing::HasSubstr(key));
    }
  }
}

TEST(DistributedTrainingTest, RejectsInvalidOptionsAndMissingTransport) {
  Harness h(Flexible());
  DistributedTrainingOptions o = Options();
  o.job_id.clear();
  EXPECT_THROW(h.Run(o), std::invalid_argument);
  o = Options();
  o.scheduler.task_size = 0;
  try {
    h.Run(o);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("task_size = 0"));
  }
  ServiceTransport missing{&h.transport, nullptr, &h.transport, &h.transport};
  EXPECT_THROW(RunDistributedTraining(h.problem.model, h.problem.reach, h.problem.mode, Options(),
                                      missing, h.clock),
               std::invalid_argument);
}

TEST(DistributedFitTest, EnsembleMembersAreFittedOnDifferentWorkersBitIdentically) {
  Harness h(Ensemble());
  for (const char* id : {"a", "b", "c"}) h.transport.AddWorker(id, 1);
  const AdpModelSet set = h.Run(Options());
  ExpectSameAsReference(h, set);
  // Every step had one fit task per member, and its three members went to three workers.
  std::map<int, std::map<int, std::string>> fitter;  // step -> member -> worker
  for (const TaskAssignment& t : h.transport.sent()) {
    if (t.kind == TaskKind::kFit) fitter[t.step][t.member] = t.worker_id;
  }
  ASSERT_EQ(static_cast<int>(fitter.size()), Ensemble().model.steps());
  for (const auto& [step, members] : fitter) {
    ASSERT_EQ(members.size(), 3u) << "step " << step;
    std::set<std::string> workers;
    for (const auto& [m, w] : members) workers.insert(w);
    EXPECT_EQ(workers.size(), 3u) << "step " << step;
  }
}

TEST(DistributedFitTest, AWorkerKilledWhileItHoldsAFitTaskChangesNoBit) {
  Harness h(Ensemble());
  h.transport.AddWorker("a", 1);
  h.transport.AddWorker("b", 1);
  DistributedCallbacks cb;
  bool killed = false;
  cb.on_poll = [&](const StepProgress& p) {
    if (!killed && p.step == 3 && p.phase == TaskKind::kFit && p.tasks_in_flight > 0) {
      h.transport.KillWorker("a");
      killed = true;
    }
  };
  const AdpModelSet set = h.Run(Options(), cb);
  EXPECT_TRUE(killed);
  ExpectSameAsReference(h, set);
  EXPECT_GT(h.last.counters.reassigned_lost, 0);
}

TEST(DistributedFitTest, TheCoordinatorFitsWhenAskedAndSendsNoFitTask) {
  Harness h(Ensemble());
  h.transport.AddWorker("a", 2);
  DistributedTrainingOptions o = Options();
  o.fits_on_workers = false;
  o.fit_threads = 2;
  const AdpModelSet set = h.Run(o);
  ExpectSameAsReference(h, set);
  for (const TaskAssignment& t : h.transport.sent()) EXPECT_EQ(t.kind, TaskKind::kTargets);
}

}  // namespace
}  // namespace powerflex::service
