// TrainingPool: several jobs at once over one pool of in-memory workers. Each job's models are
// bit-identical to its own in-process TrainAdp (io::ModelSetDigest), whatever else runs in the
// pool: jobs of both modes and an ensemble together, a worker killed while it holds tasks of
// two jobs, a job cancelled or failing mid-way. No worker holds more than its limit over all
// jobs, and the jobs take turns. Time is a ManualClock advanced by the transport.

#include "powerflex/service/training_pool.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/model_set_io.h"
#include "powerflex/service/in_memory_transport.h"
#include "test_util.h"

namespace powerflex::service {
namespace {

// A small job on its own UDDS window, with its in-process reference.
struct Problem {
  Problem(Mode m, double from, int ensemble = 1, std::uint64_t seed = 1)
      : mode(m),
        model(Config(ensemble, seed), test::PriusEngine(),
              io::LoadDriveCycleCsv(test::DataPath("cycle_udds.csv")).Segment(from, from + 5)),
        reach(ReachableSets::Compute(model, mode, 2)),
        digest(io::ModelSetDigest(TrainAdp(model, reach, mode, 2, nullptr))) {}
  static ProblemConfig Config(int ensemble, std::uint64_t seed) {
    ProblemConfig cfg;
    cfg.adp.samples_per_step = 50;
    cfg.adp.hidden_layers = {5};
    cfg.adp.max_iterations = 30;
    cfg.adp.ensemble_size = ensemble;
    cfg.adp.seed = seed;
    cfg.reach.cell_dx_m = 0.1;
    cfg.reach.cell_dv_mps = 0.1;
    return cfg;
  }
  Mode mode;
  VehicleModel model;
  ReachableSets reach;
  std::string digest;
};

const std::map<std::string, Problem>& Problems() {
  static const auto* p = [] {
    auto* m = new std::map<std::string, Problem>();
    m->emplace(std::piecewise_construct, std::forward_as_tuple("flex-a"),
               std::forward_as_tuple(Mode::kFlexible, 190.0));
    m->emplace(std::piecewise_construct, std::forward_as_tuple("fixed-b"),
               std::forward_as_tuple(Mode::kFixed, 200.0));
    m->emplace(std::piecewise_construct, std::forward_as_tuple("ens-c"),
               std::forward_as_tuple(Mode::kFlexible, 210.0, 3));
    m->emplace(std::piecewise_construct, std::forward_as_tuple("flex-d"),
               std::forward_as_tuple(Mode::kFlexible, 190.0, 1, 99));
    return m;
  }();
  return *p;
}

DistributedTrainingOptions Options(const std::string& id) {
  DistributedTrainingOptions o;
  o.job_id = id;
  o.scheduler.task_size = 9;
  o.scheduler.in_flight_per_thread = 1;
  o.scheduler.task_deadline = std::chrono::seconds(30);
  return o;
}

// A pool over the in-memory transport with every job of Problems() added.
struct Harness {
  explicit Harness(std::vector<std::string> ids = {"flex-a", "fixed-b", "ens-c", "flex-d"})
      : transport(Problems().at(ids.front()).model, Problems().at(ids.front()).reach,
                  Problems().at(ids.front()).mode, &clock),
        pool({&transport, &transport, &transport}, std::chrono::milliseconds(100)) {
    for (const std::string& id : ids) {
      const Problem& p = Problems().at(id);
      transport.AddJob(id, p.model, p.reach, p.mode);
      pool.Add(std::make_unique<JobTraining>(p.model, p.reach, p.mode, Options(id), &transport,
                                             clock),
               [this, id](const StepProgress& progress) {
                 last[id] = progress;
                 if (on_dispatch) on_dispatch(id);
               });
    }
  }
  // Polls until every job has left or finished; the events by job.
  std::map<std::string, PoolEvent> RunAll(const std::function<void()>& each_round = {}) {
    std::map<std::string, PoolEvent> events;
    for (int round = 0; round < 50000; ++round) {
      for (const PoolEvent& e : pool.Poll()) events[e.job_id] = e;
      if (each_round) each_round();
      bool all = true;
      for (const std::string& id : pool.JobIds()) all = all && pool.Find(id)->Done();
      if (all) break;
    }
    return events;
  }
  void ExpectBitIdentical(const std::string& id) {
    JobTraining* job = pool.Find(id);
    ASSERT_NE(job, nullptr) << id;
    ASSERT_TRUE(job->Done()) << id;
    EXPECT_EQ(io::ModelSetDigest(job->set()), Problems().at(id).digest) << id;
    EXPECT_EQ(io::ModelSetDigest(transport.published(id)), Problems().at(id).digest) << id;
  }
  // Tasks of each job in flight on `worker` now (jobs still training).
  std::map<std::string, int> InFlightOn(const std::string& worker) {
    std::map<std::string, int> out;
    for (const std::string& id : pool.JobIds()) {
      const JobTraining* job = pool.Find(id);
      if (job->Done()) continue;
      const auto by_worker = job->scheduler().InFlightByWorker();
      if (by_worker.count(worker) != 0) out[id] = by_worker.at(worker);
    }
    return out;
  }
  ManualClock clock;
  InMemoryTransport transport;
  TrainingPool pool;
  std::map<std::string, StepProgress> last;
  /// Called after each round's dispatch, before the wait for results (once per job).
  std::function<void(const std::string& job_id)> on_dispatch;
};

TEST(TrainingPoolTest, FourJobsAtOnceAreEachBitIdenticalToTheirOwnTrainAdp) {
  Harness h;
  h.transport.AddWorker("w1", 1);
  h.transport.AddWorker("w2", 2);
  // Over all jobs a worker holds at most in_flight_per_thread (1) x threads tasks, and the
  // jobs run side by side (tasks of several jobs in flight in the same round).
  int max_w1 = 0, max_w2 = 0;
  std::size_t most_jobs_in_flight = 0;
  h.on_dispatch = [&](const std::string&) {
    int w1 = 0, w2 = 0;
    std::set<std::string> jobs;
    for (const auto& [id, n] : h.InFlightOn("w1")) {
      w1 += n;
      jobs.insert(id);
    }
    for (const auto& [id, n] : h.InFlightOn("w2")) {
      w2 += n;
      jobs.insert(id);
    }
    max_w1 = std::max(max_w1, w1);
    max_w2 = std::max(max_w2, w2);
    most_jobs_in_flight = std::max(most_jobs_in_flight, jobs.size());
  };
  const auto events = h.RunAll();
  for (const auto& [id, p] : Problems()) {
    ASSERT_EQ(events.count(id), 1u) << id;
    EXPECT_FALSE(events.at(id).failed) << id << ": " << events.at(id).failure;
    h.ExpectBitIdentical(id);
  }
  EXPECT_LE(max_w1, 1);
  EXPECT_LE(max_w2, 2);
  EXPECT_EQ(max_w1 + max_w2, 3) << "the pool was used to its limit";
  EXPECT_GE(most_jobs_in_flight, 2u);
  // Each ensemble step of ens-c had three fit tasks.
  int fits = 0;
  for (const TaskAssignment& t : h.transport.sent()) {
    if (t.kind == TaskKind::kFit && t.job_id == "ens-c") ++fits;
  }
  EXPECT_EQ(fits, 3 * Problems().at("ens-c").model.steps());
}

TEST(TrainingPoolTest, JobsTakeTurnsForASingleSlot) {
  Harness h({"flex-a", "flex-d", "fixed-b"});
  h.transport.AddWorker("only", 1);  // one task at a time over the whole pool
  h.RunAll();
  // While all three were training, no job got a second task before the others had one.
  std::vector<std::string> order;
  for (const TaskAssignment& t : h.transport.sent()) order.push_back(t.job_id);
  ASSERT_GE(order.size(), 6u);
  for (std::size_t i = 0; i + 2 < 6; i += 3) {
    const std::set<std::string> window(order.begin() + static_cast<std::ptrdiff_t>(i),
                                       order.begin() + static_cast<std::ptrdiff_t>(i + 3));
    EXPECT_EQ(window.size(), 3u) << "tasks " << i << ".." << i + 2;
  }
  for (const char* id : {"flex-a", "flex-d", "fixed-b"}) h.ExpectBitIdentical(id);
}

TEST(TrainingPoolTest, AWorkerKilledWhileItHoldsTasksOfTwoJobsChangesNoBit) {
  Harness h({"flex-a", "ens-c"});
  h.transport.AddWorker("w1", 2);
  h.transport.AddWorker("w2", 1);
  bool killed = false;
  h.on_dispatch = [&](const std::string&) {
    // Kill w1 once it holds tasks of both jobs (after a step or two of each).
    if (!killed && h.InFlightOn("w1").size() == 2 && h.pool.Find("flex-a")->steps_trained() >= 1) {
      h.transport.KillWorker("w1");
      killed = true;
    }
  };
  const auto events = h.RunAll();
  ASSERT_TRUE(killed);
  for (const char* id : {"flex-a", "ens-c"}) {
    EXPECT_FALSE(events.at(id).failed) << events.at(id).failure;
    h.ExpectBitIdentical(id);
    EXPECT_GT(h.last.at(id).counters.reassigned_lost, 0) << id;
  }
}

TEST(TrainingPoolTest, ACancelledJobLeavesTheOthersUntouched) {
  Harness h({"flex-a", "fixed-b", "flex-d"});
  h.transport.AddWorker("w1", 1);
  h.transport.AddWorker("w2", 1);
  bool cancelled = false;
  h.RunAll([&] {
    if (!cancelled && h.pool.Find("fixed-b") != nullptr &&
        h.pool.Find("fixed-b")->steps_trained() == 2) {
      EXPECT_NE(h.pool.Remove("fixed-b"), nullptr);
      cancelled = true;
    }
  });
  ASSERT_TRUE(cancelled);
  EXPECT_EQ(h.pool.Find("fixed-b"), nullptr);
  EXPECT_EQ(h.pool.Remove("fixed-b"), nullptr);
  for (const char* id : {"flex-a", "flex-d"}) h.ExpectBitIdentical(id);
  EXPECT_EQ(h.pool.JobIds(), (std::vector<std::string>{"flex-a", "flex-d"}));
}

TEST(TrainingPoolTest, AFailingJobIsTakenOutWithItsReasonAndTheOthersFinish) {
  Harness h({"flex-a", "flex-d"});
  h.transport.AddWorker("w1", 1);
  bool injected = false;
  h.on_dispatch = [&](const std::string& job_id) {
    if (injected || job_id != "flex-d" || h.transport.sent().empty()) return;
    // Answer flex-d's task just sent (in flight) with errors until its limit (20) is reached.
    const TaskAssignment& t = h.transport.sent().back();
    if (t.job_id == "flex-d") {
      for (int i = 0; i < 20; ++i) {
        TaskOutcome o;
        o.job_id = t.job_id;
        o.step = t.step;
        o.task_id = t.task_id;
        o.attempt = t.attempt;
        o.worker_id = "w1";
        o.first_sample = t.first_sample;
        o.status_code = 2;
        o.error = "injected";
        h.transport.InjectOutcome(o);
      }
      injected = true;
    }
  };
  const auto events = h.RunAll();
  ASSERT_TRUE(injected);
  ASSERT_EQ(events.count("flex-d"), 1u);
  EXPECT_TRUE(events.at("flex-d").failed);
  EXPECT_NE(events.at("flex-d").failure.find("failed 20 times"), std::string::npos)
      << events.at("flex-d").failure;
  EXPECT_EQ(h.pool.Find("flex-d"), nullptr);
  h.ExpectBitIdentical("flex-a");
}

TEST(TrainingPoolTest, AddRefusesADuplicateAndNulls) {
  Harness h({"flex-a"});
  const Problem& p = Problems().at("flex-a");
  EXPECT_THROW(h.pool.Add(std::make_unique<JobTraining>(p.model, p.reach, p.mode,
                                                        Options("flex-a"), &h.transport, h.clock)),
               std::invalid_argument);
  EXPECT_THROW(h.pool.Add(nullptr), std::invalid_argument);
  EXPECT_THROW(TrainingPool({nullptr, &h.transport, &h.transport}, std::chrono::seconds(1)),
               std::invalid_argument);
}

}  // namespace
}  // namespace powerflex::service
