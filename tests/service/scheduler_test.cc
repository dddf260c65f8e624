// StepScheduler: task cutting, assignment by load, reassignment on worker loss, deadline and
// error, result de-duplication and assembly by sample index, waiting for workers. Results here
// are synthetic (a known function of the sample index), so the assembly is checked exactly.

#include "powerflex/service/scheduler.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <map>
#include <set>
#include <stdexcept>

namespace powerflex::service {
namespace {

using std::chrono::seconds;

// Sample l of the step: column (l, -l, 0.5 + l / 1000).
Eigen::Matrix3Xd MakeStates(int h) {
  Eigen::Matrix3Xd X(3, h);
  for (int l = 0; l < h; ++l) X.col(l) << l, -l, 0.5 + l / 1000.0;
  return X;
}

// The answer a correct worker gives: target of sample l is 10 l + 1 (l taken from the state).
TaskOutcome Answer(const TaskAssignment& a, const std::string& worker = "") {
  TaskOutcome o;
  o.job_id = a.job_id;
  o.step = a.step;
  o.task_id = a.task_id;
  o.attempt = a.attempt;
  o.worker_id = worker.empty() ? a.worker_id : worker;
  o.first_sample = a.first_sample;
  const auto n = a.states.cols();
  o.targets.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    o.targets(i) = 10.0 * a.states(0, i) + 1.0;
    o.argmin.push_back(Input{a.states(0, i), 1.0});
    o.status.push_back(TargetStatus::kOk);
  }
  return o;
}

WorkerInfo Worker(const std::string& id, int threads, const std::string& state = "idle") {
  WorkerInfo w;
  w.id = id;
  w.threads = threads;
  w.state = state;
  return w;
}

void ExpectAssembled(const StepScheduler& s, int h) {
  ASSERT_TRUE(s.Complete());
  ASSERT_EQ(s.targets().size(), h);
  for (int l = 0; l < h; ++l) {
    EXPECT_EQ(s.targets()(l), 10.0 * l + 1.0) << "sample " << l;
    EXPECT_EQ(s.argmin()[static_cast<std::size_t>(l)].w_e_rad_s, l);
    EXPECT_EQ(s.status()[static_cast<std::size_t>(l)], TargetStatus::kOk);
  }
}

SchedulerOptions Options(int task_size, int per_thread = 2) {
  SchedulerOptions o;
  o.task_size = task_size;
  o.in_flight_per_thread = per_thread;
  o.task_deadline = seconds(10);
  return o;
}

TEST(SchedulerOptionsTest, IsValidNamesTheField) {
  std::string error;
  EXPECT_TRUE(SchedulerOptions{}.IsValid(&error));
  SchedulerOptions o;
  o.task_size = 0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_EQ(error, "SchedulerOptions.task_size = 0: must be in [1, 100000]");
  o = SchedulerOptions{};
  o.task_deadline = seconds(0);
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_THAT(error, ::testing::HasSubstr("task_deadline"));
  ManualClock clock;
  o.in_flight_per_thread = 0;
  EXPECT_THROW(StepScheduler(o, clock), std::invalid_argument);
}

TEST(SchedulerTest, TaskCuttingCoversEverySampleExactlyOnce) {
  ManualClock clock;
  StepScheduler s(Options(5, 100), clock);
  const int h = 23;
  s.BeginStep("job", 4, MakeStates(h));
  s.UpdateWorkers({Worker("a", 1)});
  const std::vector<TaskAssignment> tasks = s.Dispatch();
  ASSERT_EQ(tasks.size(), 5u);  // 5 + 5 + 5 + 5 + 3
  std::vector<int> seen(h, 0);
  std::set<std::uint64_t> ids;
  for (const TaskAssignment& t : tasks) {
    EXPECT_EQ(t.job_id, "job");
    EXPECT_EQ(t.step, 4);
    EXPECT_EQ(t.attempt, 0);
    EXPECT_EQ(t.worker_id, "a");
    EXPECT_LE(t.states.cols(), 5);
    ids.insert(t.task_id);
    for (Eigen::Index i = 0; i < t.states.cols(); ++i) {
      const int l = t.first_sample + static_cast<int>(i);
      ASSERT_LT(l, h);
      ++seen[static_cast<std::size_t>(l)];
      EXPECT_EQ(t.states(0, i), l);  // the state is sample l's column
    }
  }
  EXPECT_EQ(ids.size(), tasks.size());
  EXPECT_THAT(seen, ::testing::Each(1));
  EXPECT_EQ(tasks.back().states.cols(), 3);
  for (const TaskAssignment& t : tasks) EXPECT_EQ(s.OnResult(Answer(t)), ResultDisposition::kAccepted);
  ExpectAssembled(s, h);
  EXPECT_TRUE(s.Dispatch().empty());
}

TEST(SchedulerTest, TaskIdsAreUniqueAcrossSteps) {
  ManualClock clock;
  StepScheduler s(Options(4, 100), clock);
  s.UpdateWorkers({Worker("a", 1)});
  std::set<std::uint64_t> ids;
  for (int k = 3; k >= 0; --k) {
    s.BeginStep("job", k, MakeStates(10));
    for (const TaskAssignment& t : s.Dispatch()) {
      EXPECT_TRUE(ids.insert(t.task_id).second);
      s.OnResult(Answer(t));
    }
    EXPECT_TRUE(s.Complete());
  }
  EXPECT_EQ(ids.size(), 12u);
}

TEST(SchedulerTest, TaskIdsStartAtFirstTaskIdAndAForeignIdIsMismatched) {
  ManualClock clock;
  SchedulerOptions o = Options(4, 100);
  o.first_task_id = (std::uint64_t{0xABCD} << 32) + 1;
  StepScheduler s(o, clock);
  s.UpdateWorkers({Worker("a", 1)});
  s.BeginStep("job", 0, MakeStates(8));
  const std::vector<TaskAssignment> tasks = s.Dispatch();
  ASSERT_EQ(tasks.size(), 2u);
  EXPECT_EQ(tasks[0].task_id, o.first_task_id);
  EXPECT_EQ(tasks[1].task_id, o.first_task_id + 1);
  // The same task from a coordinator whose ids start at 1 (e.g. before a restart) is not ours.
  TaskOutcome foreign = Answer(tasks[0]);
  foreign.task_id = 1;
  EXPECT_EQ(s.OnResult(foreign), ResultDisposition::kMismatched);
  SchedulerOptions bad;
  bad.first_task_id = 0;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_EQ(error, "SchedulerOptions.first_task_id = 0: must be in [1, 2^63]");
}

TEST(SchedulerTest, AssignmentRespectsMaxInFlightAndBalancesByLoad) {
  ManualClock clock;
  StepScheduler s(Options(1, 2), clock);
  s.BeginStep("job", 0, MakeStates(20));
  s.UpdateWorkers({Worker("a", 1), Worker("b", 3)});  // at most 2 and 6 in flight
  std::vector<TaskAssignment> first = s.Dispatch();
  ASSERT_EQ(first.size(), 8u);
  std::map<std::string, int> per_worker;
  for (const auto& t : first) ++per_worker[t.worker_id];
  EXPECT_EQ(per_worker["a"], 2);
  EXPECT_EQ(per_worker["b"], 6);
  // By load: b (0/6) and a (0/2) tie at 0, then the lower load wins each time; a's first task
  // comes before its second only once b has caught up in proportion.
  EXPECT_EQ(first[0].worker_id, "a");  // tie at load 0: fewer in flight (equal), then id
  EXPECT_EQ(first[1].worker_id, "b");  // a at 1/2 > b at 0/6
  StepProgress p = s.Progress();
  EXPECT_EQ(p.tasks_in_flight, 8);
  EXPECT_EQ(p.tasks_pending, 12);
  EXPECT_EQ(p.workers["a"].max_in_flight, 2);
  EXPECT_EQ(p.workers["b"].max_in_flight, 6);
  EXPECT_FALSE(p.waiting_for_workers);
  EXPECT_TRUE(s.Dispatch().empty());  // everyone is full

  // One of b's results frees one slot of b: the next task goes to b.
  for (const auto& t : first) {
    if (t.worker_id == "b") {
      ASSERT_EQ(s.OnResult(Answer(t)), ResultDisposition::kAccepted);
      break;
    }
  }
  std::vector<TaskAssignment> next = s.Dispatch();
  ASSERT_EQ(next.size(), 1u);
  EXPECT_EQ(next[0].worker_id, "b");

  // Two equal workers alternate.
  StepScheduler eq(Options(1, 2), clock);
  eq.BeginStep("job", 0, MakeStates(10));
  eq.UpdateWorkers({Worker("x", 1), Worker("y", 1)});
  std::vector<TaskAssignment> alt = eq.Dispatch();
  ASSERT_EQ(alt.size(), 4u);
  EXPECT_EQ(alt[0].worker_id, "x");
  EXPECT_EQ(alt[1].worker_id, "y");
  EXPECT_EQ(alt[2].worker_id, "x");
  EXPECT_EQ(alt[3].worker_id, "y");
}

TEST(SchedulerTest, StoppingWorkerGetsNoTask) {
  ManualClock clock;
  StepScheduler s(Options(2), clock);
  s.BeginStep("job", 0, MakeStates(10));
  s.UpdateWorkers({Worker("a", 1, "stopping"), Worker("b", 1)});
  for (const auto& t : s.Dispatch()) EXPECT_EQ(t.worker_id, "b");
  s.UpdateWorkers({Worker("a", 1, "stopping")});
  EXPECT_TRUE(s.Dispatch().empty());
  EXPECT_TRUE(s.Progress().waiting_for_workers);
}

TEST(SchedulerTest, LostWorkersTasksAreReassignedAndTheStepCompletes) {
  ManualClock clock;
  StepScheduler s(Options(3, 2), clock);
  const int h = 30;
  s.BeginStep("job", 2, MakeStates(h));
  s.UpdateWorkers({Worker("a", 1), Worker("b", 1)});
  std::vector<TaskAssignment> first = s.Dispatch();
  ASSERT_EQ(first.size(), 4u);
  std::set<std::uint64_t> held_by_a;
  for (const auto& t : first) {
    if (t.worker_id == "a") held_by_a.insert(t.task_id);
  }
  ASSERT_EQ(held_by_a.size(), 2u);
  // b answers its tasks; a's liveliness is lost.
  for (const auto& t : first) {
    if (t.worker_id == "b") s.OnResult(Answer(t));
  }
  s.OnWorkerLost("a");
  EXPECT_EQ(s.Progress().counters.reassigned_lost, 2);
  EXPECT_EQ(s.Progress().workers.count("a"), 0u);
  std::vector<TaskAssignment> again = s.Dispatch();
  ASSERT_EQ(again.size(), 2u);
  for (const auto& t : again) {
    EXPECT_EQ(t.worker_id, "b");
    EXPECT_EQ(held_by_a.count(t.task_id), 1u) << "a's tasks go first (lowest id)";
    EXPECT_EQ(t.attempt, 1);
  }
  // The rest, b alone; a comes back (same id, a new process) and gets work again.
  s.UpdateWorkers({Worker("a", 1), Worker("b", 1)});
  int rounds = 0;
  std::vector<TaskAssignment> in_flight = again;
  bool a_worked = false;
  while (!s.Complete() && rounds++ < 100) {
    for (const auto& t : s.Dispatch()) {
      in_flight.push_back(t);
      a_worked = a_worked || t.worker_id == "a";
    }
    for (const auto& t : in_flight) s.OnResult(Answer(t));
    in_flight.clear();
  }
  EXPECT_TRUE(a_worked);
  ExpectAssembled(s, h);
  // A worker missing from the directory's list counts as lost too.
  s.BeginStep("job", 1, MakeStates(6));
  s.UpdateWorkers({Worker("a", 1), Worker("b", 1)});
  const auto d = s.Dispatch();
  s.UpdateWorkers({Worker("b", 1)});
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(s.Progress().counters.reassigned_lost, 3);
  EXPECT_EQ(s.Progress().tasks_pending, 1);
}

TEST(SchedulerTest, DeadlineExpiryReassignsWithTheNextAttempt) {
  ManualClock clock;
  StepScheduler s(Options(5, 1), clock);  // deadline 10 s
  s.BeginStep("job", 0, MakeStates(10));
  s.UpdateWorkers({Worker("slow", 1), Worker("fast", 1)});
  std::vector<TaskAssignment> first = s.Dispatch();
  ASSERT_EQ(first.size(), 2u);
  const TaskAssignment slow_task = first[0].worker_id == "slow" ? first[0] : first[1];
  const TaskAssignment fast_task = first[0].worker_id == "slow" ? first[1] : first[0];
  s.OnResult(Answer(fast_task));
  clock.Advance(seconds(9));
  EXPECT_TRUE(s.Dispatch().empty());  // not yet
  clock.Advance(seconds(1));
  std::vector<TaskAssignment> again = s.Dispatch();
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].task_id, slow_task.task_id);
  EXPECT_EQ(again[0].attempt, 1);
  EXPECT_EQ(again[0].worker_id, "fast");  // not back to the worker that missed the deadline
  EXPECT_EQ(s.Progress().counters.reassigned_deadline, 1);
  // The slow worker's answer of attempt 0 comes first: accepted (same computation); the
  // answer of attempt 1 is then a duplicate.
  EXPECT_EQ(s.OnResult(Answer(slow_task)), ResultDisposition::kAccepted);
  EXPECT_EQ(s.OnResult(Answer(again[0])), ResultDisposition::kDuplicate);
  const StepProgress p = s.Progress();
  EXPECT_EQ(p.counters.older_attempts_accepted, 1);
  EXPECT_EQ(p.counters.duplicates, 1);
  ExpectAssembled(s, 10);
  EXPECT_EQ(p.workers.at("slow").in_flight + p.workers.at("fast").in_flight, 0);
}

TEST(SchedulerTest, ATaskThatMissedItsDeadlineDoesNotGoBackToThatWorker) {
  ManualClock clock;
  StepScheduler s(Options(5, 1), clock);
  s.BeginStep("job", 0, MakeStates(10));
  s.UpdateWorkers({Worker("a-hung", 1), Worker("b", 1)});
  std::vector<TaskAssignment> t = s.Dispatch();
  ASSERT_EQ(t.size(), 2u);
  ASSERT_EQ(t[0].worker_id, "a-hung");  // tie at load 0: by id
  ASSERT_EQ(t[1].worker_id, "b");
  EXPECT_EQ(s.OnResult(Answer(t[1])), ResultDisposition::kAccepted);
  // Both are idle now; by load and id a-hung would win, but it missed the deadline.
  clock.Advance(seconds(10));
  t = s.Dispatch();
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].worker_id, "b");
  EXPECT_EQ(t[0].attempt, 1);
  // b misses it too: with no other worker left, either may have it again.
  clock.Advance(seconds(10));
  t = s.Dispatch();
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].attempt, 2);
  EXPECT_EQ(s.OnResult(Answer(t[0])), ResultDisposition::kAccepted);
  ExpectAssembled(s, 10);
  EXPECT_EQ(s.Progress().counters.reassigned_deadline, 2);
}

TEST(SchedulerTest, OlderAttemptDroppedWhenNotAccepted) {
  ManualClock clock;
  SchedulerOptions o = Options(5, 1);
  o.accept_older_attempts = false;
  StepScheduler s(o, clock);
  s.BeginStep("job", 0, MakeStates(5));
  s.UpdateWorkers({Worker("a", 1)});
  const TaskAssignment t0 = s.Dispatch().at(0);
  clock.Advance(seconds(11));
  const TaskAssignment t1 = s.Dispatch().at(0);
  EXPECT_EQ(s.OnResult(Answer(t0)), ResultDisposition::kStale);
  EXPECT_FALSE(s.Complete());
  EXPECT_EQ(s.OnResult(Answer(t1)), ResultDisposition::kAccepted);
  ExpectAssembled(s, 5);
}

TEST(SchedulerTest, DuplicateLateAndMismatchedResultsAreDroppedAndCounted) {
  ManualClock clock;
  StepScheduler s(Options(4, 10), clock);
  const int h = 12;
  s.BeginStep("job", 1, MakeStates(h));
  s.UpdateWorkers({Worker("a", 1)});
  const std::vector<TaskAssignment> tasks = s.Dispatch();
  ASSERT_EQ(tasks.size(), 3u);

  TaskOutcome wrong_job = Answer(tasks[0]);
  wrong_job.job_id = "other";
  TaskOutcome wrong_step = Answer(tasks[0]);
  wrong_step.step = 2;  // a late result of the previous step
  TaskOutcome unknown_id = Answer(tasks[0]);
  unknown_id.task_id = 999;
  TaskOutcome future_attempt = Answer(tasks[0]);
  future_attempt.attempt = 1;
  TaskOutcome shifted = Answer(tasks[0]);
  shifted.first_sample = 1;
  TaskOutcome short_targets = Answer(tasks[0]);
  short_targets.targets.conservativeResize(3);
  TaskOutcome short_status = Answer(tasks[0]);
  short_status.status.pop_back();
  EXPECT_EQ(s.OnResult(wrong_job), ResultDisposition::kMismatched);
  EXPECT_EQ(s.OnResult(wrong_step), ResultDisposition::kStale);
  EXPECT_EQ(s.OnResult(unknown_id), ResultDisposition::kMismatched);
  EXPECT_EQ(s.OnResult(future_attempt), ResultDisposition::kMismatched);
  EXPECT_EQ(s.OnResult(shifted), ResultDisposition::kMismatched);
  EXPECT_EQ(s.OnResult(short_targets), ResultDisposition::kMismatched);
  EXPECT_EQ(s.OnResult(short_status), ResultDisposition::kMismatched);
  EXPECT_EQ(s.Progress().tasks_done, 0);

  for (const auto& t : tasks) EXPECT_EQ(s.OnResult(Answer(t)), ResultDisposition::kAccepted);
  // Duplicates, one of them with different numbers: dropped, the assembly unchanged.
  for (const auto& t : tasks) {
    TaskOutcome dup = Answer(t, "b");
    dup.targets.setConstant(-1.0);
    EXPECT_EQ(s.OnResult(dup), ResultDisposition::kDuplicate);
    EXPECT_EQ(s.OnResult(Answer(t)), ResultDisposition::kDuplicate);
  }
  const SchedulerCounters c = s.Progress().counters;
  EXPECT_EQ(c.results_accepted, 3);
  EXPECT_EQ(c.duplicates, 6);
  EXPECT_EQ(c.stale, 1);
  EXPECT_EQ(c.mismatched, 6);
  ExpectAssembled(s, h);
  // After the next step begins, this step's results are stale.
  s.BeginStep("job", 0, MakeStates(h));
  EXPECT_EQ(s.OnResult(Answer(tasks[0])), ResultDisposition::kStale);
}

TEST(SchedulerTest, ErrorResultsAreReassignedAndFailTheStepAfterTheLimit) {
  ManualClock clock;
  SchedulerOptions o = Options(4, 1);
  o.max_task_errors = 3;
  StepScheduler s(o, clock);
  s.BeginStep("job", 0, MakeStates(4));
  s.UpdateWorkers({Worker("a", 1)});
  for (int i = 0; i < 3; ++i) {
    std::vector<TaskAssignment> t = s.Dispatch();
    ASSERT_EQ(t.size(), 1u);
    EXPECT_EQ(t[0].attempt, i);
    TaskOutcome err = Answer(t[0]);
    err.status_code = 1;
    err.error = "phi_1 not received";
    err.targets.resize(0);
    err.argmin.clear();
    err.status.clear();
    EXPECT_EQ(s.OnResult(err), ResultDisposition::kErrorReassigned);
  }
  EXPECT_TRUE(s.Failed());
  EXPECT_THAT(s.failure(), ::testing::HasSubstr("phi_1 not received"));
  EXPECT_THAT(s.failure(), ::testing::HasSubstr("failed 3 times"));
  EXPECT_TRUE(s.Dispatch().empty());
  EXPECT_EQ(s.Progress().counters.error_results, 3);
}

TEST(SchedulerTest, NoWorkerMeansWaitingThenCompletesWhenOneJoins) {
  ManualClock clock;
  StepScheduler s(Options(5), clock);
  s.BeginStep("job", 3, MakeStates(12));
  for (int i = 0; i < 5; ++i) {
    EXPECT_TRUE(s.Dispatch().empty());
    clock.Advance(seconds(60));  // no deadline runs: nothing is in flight
  }
  StepProgress p = s.Progress();
  EXPECT_TRUE(p.waiting_for_workers);
  EXPECT_EQ(p.Describe(), "step 3: 0/3 tasks, waiting for workers");
  s.UpdateWorkers({Worker("late", 2)});
  std::vector<TaskAssignment> tasks = s.Dispatch();
  ASSERT_EQ(tasks.size(), 3u);
  EXPECT_FALSE(s.Progress().waiting_for_workers);
  EXPECT_EQ(s.Progress().Describe(), "step 3: 0/3 tasks, 3 in flight, 1 worker");
  for (const auto& t : tasks) s.OnResult(Answer(t));
  ExpectAssembled(s, 12);
  EXPECT_EQ(s.Progress().workers.at("late").tasks_done, 3);
  EXPECT_FALSE(s.Progress().waiting_for_workers);
}

// The answer to a fit task: member m's parameters are (m, m, ..., m) + 0.5.
TaskOutcome FitAnswer(const TaskAssignment& a, int params) {
  TaskOutcome o;
  o.job_id = a.job_id;
  o.step = a.step;
  o.task_id = a.task_id;
  o.attempt = a.attempt;
  o.worker_id = a.worker_id;
  o.kind = TaskKind::kFit;
  o.first_sample = a.first_sample;
  o.member = a.member;
  o.params = Eigen::VectorXd::Constant(params, a.member + 0.5);
  o.fit.iterations = 10 + a.member;
  return o;
}

// Completes the targets phase of a step with the correct answers; returns what was sent.
std::vector<TaskAssignment> CompleteTargets(StepScheduler* s) {
  std::vector<TaskAssignment> sent;
  for (int round = 0; round < 100 && !s->Complete(); ++round) {
    for (const auto& t : s->Dispatch()) {
      sent.push_back(t);
      s->OnResult(Answer(t));
    }
  }
  return sent;
}

TEST(SchedulerFitTest, BeginFitBeforeTheTargetsAreCompleteThrows) {
  ManualClock clock;
  StepScheduler s(Options(4), clock);
  s.BeginStep("job", 3, MakeStates(10));
  s.UpdateWorkers({Worker("a", 1)});
  EXPECT_THROW(s.BeginFit(2, 5), std::logic_error);
  CompleteTargets(&s);
  EXPECT_THROW(s.BeginFit(0, 5), std::invalid_argument);
  EXPECT_THROW(s.BeginFit(2, 0), std::invalid_argument);
}

TEST(SchedulerFitTest, OneTaskPerMemberWithTheWholeStepSpreadOverWorkersAndKeptByMember) {
  ManualClock clock;
  StepScheduler s(Options(4, 1), clock);
  const int h = 10;
  s.BeginStep("job", 3, MakeStates(h));
  s.UpdateWorkers({Worker("a", 1), Worker("b", 1), Worker("c", 1)});
  const std::vector<TaskAssignment> targets = CompleteTargets(&s);
  s.BeginFit(3, 7);
  EXPECT_EQ(s.phase(), TaskKind::kFit);
  EXPECT_FALSE(s.Complete());
  const std::vector<TaskAssignment> fits = s.Dispatch();
  ASSERT_EQ(fits.size(), 3u);
  std::set<std::string> workers;
  std::set<int> members;
  for (const auto& t : fits) {
    EXPECT_EQ(t.kind, TaskKind::kFit);
    EXPECT_EQ(t.first_sample, 0);
    ASSERT_EQ(t.states.cols(), h);
    ASSERT_EQ(t.targets.size(), h);
    ASSERT_EQ(t.status.size(), static_cast<std::size_t>(h));
    for (int l = 0; l < h; ++l) EXPECT_EQ(t.targets(l), 10.0 * l + 1.0);
    for (const auto& u : targets) EXPECT_NE(t.task_id, u.task_id) << "fit tasks get new ids";
    workers.insert(t.worker_id);
    members.insert(t.member);
  }
  EXPECT_EQ(workers.size(), 3u) << "one member per worker when each takes one task";
  EXPECT_EQ(members, (std::set<int>{0, 1, 2}));
  EXPECT_EQ(s.Progress().Describe(), "step 3 fit: 0/3 members, 3 in flight, 3 workers");
  // Answered in reverse order: kept by member, not by arrival.
  for (auto it = fits.rbegin(); it != fits.rend(); ++it) {
    EXPECT_EQ(s.OnResult(FitAnswer(*it, 7)), ResultDisposition::kAccepted);
  }
  ASSERT_TRUE(s.Complete());
  for (int m = 0; m < 3; ++m) {
    EXPECT_EQ(s.member_params()[static_cast<std::size_t>(m)], Eigen::VectorXd::Constant(7, m + 0.5));
    EXPECT_EQ(s.member_fits()[static_cast<std::size_t>(m)].iterations, 10 + m);
  }
}

TEST(SchedulerFitTest, WrongMemberSizeOrKindAreMismatchedAndLateTargetsAreDuplicates) {
  ManualClock clock;
  StepScheduler s(Options(5), clock);
  s.BeginStep("job", 1, MakeStates(10));
  s.UpdateWorkers({Worker("a", 2)});
  const std::vector<TaskAssignment> targets = CompleteTargets(&s);
  s.BeginFit(2, 4);
  const std::vector<TaskAssignment> fits = s.Dispatch();
  ASSERT_EQ(fits.size(), 2u);
  // A late copy of a targets result of this step.
  EXPECT_EQ(s.OnResult(Answer(targets.front())), ResultDisposition::kDuplicate);
  TaskOutcome wrong_member = FitAnswer(fits[0], 4);
  wrong_member.member = 1 - fits[0].member;
  EXPECT_EQ(s.OnResult(wrong_member), ResultDisposition::kMismatched);
  EXPECT_EQ(s.OnResult(FitAnswer(fits[0], 5)), ResultDisposition::kMismatched);
  TaskOutcome as_targets = Answer(fits[0]);  // a targets answer to a fit task
  EXPECT_EQ(s.OnResult(as_targets), ResultDisposition::kMismatched);
  EXPECT_EQ(s.Progress().counters.mismatched, 3);
  EXPECT_EQ(s.Progress().counters.duplicates, 1);
  EXPECT_EQ(s.OnResult(FitAnswer(fits[0], 4)), ResultDisposition::kAccepted);
  EXPECT_EQ(s.OnResult(FitAnswer(fits[0], 4)), ResultDisposition::kDuplicate);
  EXPECT_FALSE(s.Complete());
}

TEST(SchedulerFitTest, AFitTaskOfALostWorkerGoesToAnotherWithTheNextAttempt) {
  ManualClock clock;
  StepScheduler s(Options(5, 1), clock);
  s.BeginStep("job", 0, MakeStates(10));
  s.UpdateWorkers({Worker("a", 1), Worker("b", 1)});
  CompleteTargets(&s);
  s.BeginFit(2, 3);
  std::vector<TaskAssignment> fits = s.Dispatch();
  ASSERT_EQ(fits.size(), 2u);
  const TaskAssignment held_by_a = fits[0].worker_id == "a" ? fits[0] : fits[1];
  const TaskAssignment held_by_b = fits[0].worker_id == "a" ? fits[1] : fits[0];
  s.OnWorkerLost("a");
  EXPECT_EQ(s.OnResult(FitAnswer(held_by_b, 3)), ResultDisposition::kAccepted);
  const std::vector<TaskAssignment> again = s.Dispatch();
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].worker_id, "b");
  EXPECT_EQ(again[0].task_id, held_by_a.task_id);
  EXPECT_EQ(again[0].member, held_by_a.member);
  EXPECT_EQ(again[0].attempt, 1);
  EXPECT_EQ(s.OnResult(FitAnswer(again[0], 3)), ResultDisposition::kAccepted);
  EXPECT_TRUE(s.Complete());
  EXPECT_EQ(s.Progress().counters.reassigned_lost, 1);
}

}  // namespace
}  // namespace powerflex::service
