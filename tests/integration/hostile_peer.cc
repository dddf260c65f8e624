// powerflex-hostile-peer: a test participant that joins a job's domain and topics and, until
// stopped, publishes malformed, oversized, non-finite, wrong-job, wrong-step, stale-version
// and duplicate messages on every topic (tests/integration/hostile_test.sh). It builds them
// from a job's real config, cycle and engine data, so most are one field away from valid, and
// it echoes the real results and models it sees as duplicates and stale versions.
//
// What it does not do (only DDS Security can stop that, see deploy/security/): forge a valid
// message before the real one, or impersonate a worker. Its "oversized" messages exceed the
// receivers' Limits by their declared sizes (a 1 MiB + 1 config, a 300-wide layer, a task
// count above 100000, 6 million cells); those above the IDL bounds (the config, the cells) are
// refused by every reader before it stores a byte of them (idl/powerflex.idl). Its writers are
// the project's (DYNAMIC memory: a sample of any size can be written).
//
//   powerflex-hostile-peer --config FILE --cycle FILE --from S --to S --mode M --job ID
//       --worker ID [--worker ID ...] --domain D --prefix P [--period S]
//       [--flood-rate R --flood-bytes B --flood-above-bound-every N]
// Prints one line per kind of message with how many it sent when stopped (SIGINT/SIGTERM), and
// with --stats FILE after every round. A write may block for up to the profile's 5 s when a
// receiver does not acknowledge one of its samples (e.g. one it refused); the real
// participants' own streams are not affected.

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <limits>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <optional>
#include <mutex>
#include <thread>

#include "powerflex/io/data_dir.h"
#include "powerflex/runtime/signals.h"
#include "powerflex/app/solve.h"
#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/digest.h"

namespace {

using namespace powerflex;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Sent {
  std::mutex mutex;
  std::map<std::string, int> count;
  void Add(const std::string& kind, bool ok) {
    std::lock_guard<std::mutex> lock(mutex);
    count[kind] += ok ? 1 : 0;
  }
  void Print(std::ostream& out) {
    std::lock_guard<std::mutex> lock(mutex);
    for (const auto& [kind, c] : count) out << "sent " << c << " x " << kind << "\n";
  }
};

}  // namespace

int main(int argc, char** argv) {
  std::string config_path, cycle_path, mode_s = "flexible", job_id;
  double from_s = 0, to_s = 0, period_s = 0.5;
  std::vector<std::string> workers;
  powerflex::dds::NodeOptions node_options;
  std::string log_level = "info";
  CLI::App cli{"powerflex-hostile-peer: publishes bad messages on every topic (tests only)"};
  cli.add_option("--config", config_path)->required();
  cli.add_option("--cycle", cycle_path)->required();
  cli.add_option("--from", from_s)->required();
  cli.add_option("--to", to_s)->required();
  cli.add_option("--mode", mode_s);
  cli.add_option("--job", job_id)->required();
  cli.add_option("--worker", workers)->required();
  cli.add_option("--period", period_s);
  bool oversized = true;
  std::string stats_path;
  cli.add_option("--stats", stats_path, "Rewrite the counts of what was sent to FILE after each round");
  cli.add_option("--oversized", oversized, "Also send messages above the receivers' limits");
  double flood_rate = 0;
  std::size_t flood_bytes = 1 << 20;
  std::uint64_t flood_above_bound_every = 0;
  cli.add_option("--flood-rate", flood_rate,
                 "Also flood: this many large samples per second, in turn on the model, result, "
                 "task, job and reach topics (0: no flood)")->check(CLI::NonNegativeNumber);
  cli.add_option("--flood-bytes", flood_bytes, "Bulk bytes of each flood sample (within the IDL bounds)")
      ->check(CLI::Range(std::size_t{8}, std::size_t{1} << 23));
  cli.add_option("--flood-above-bound-every", flood_above_bound_every,
                 "In every Nth round of the five topics, make the model and result samples "
                 "larger than their type's maximum serialized size (0: never)");
  cli.add_option("--domain", node_options.domain_id);
  cli.add_option("--prefix", node_options.topic_prefix);
  cli.add_option("--qos", node_options.profiles_file, "Fast DDS XML profiles file (as the processes')");
  CLI11_PARSE(cli, argc, argv);

  try {
    const ProblemConfig config = io::LoadConfigToml(config_path);
    const DriveCycle cycle = io::LoadDriveCycleCsv(cycle_path, {}).Segment(from_s, to_s);
    const EngineMapData engine = io::LoadBundledEngine(io::DefaultDataDir());
    const Mode mode = mode_s == "fixed" ? Mode::kFixed : Mode::kFlexible;
    const VehicleModel model(config, engine, cycle);
    const int n = model.steps();
    const ReachableSets reach = ReachableSets::Compute(model, mode, 1);
    const std::string digest = io::ConfigDigest(config);

    node_options.name = "hostile";
    powerflex::runtime::InstallSignalHandlers();
    powerflex::dds::Node node(node_options);
    // Its TRANSIENT_LOCAL writers keep the last 16 samples, not the service's 1000 or 100000:
    // a late joiner still gets some of them, without receiving every sample of the flood first.
    auto short_history = [](eprosima::fastdds::dds::DataWriterQos& q) {
      q.history().depth = 16;
      q.resource_limits().max_samples = 16;
      q.resource_limits().max_samples_per_instance = 16;
    };
    auto job_w = node.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic, short_history);
    auto reach_w = node.MakeWriter<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic,
                                                                                     short_history);
    auto model_w = node.MakeWriter<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic, short_history);
    auto task_w = node.MakeWriter<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
    auto result_w = node.MakeWriter<msg::ResultMsg, msg::ResultMsgPubSubType>(idl::kResultTopic);
    auto status_w =
        node.MakeWriter<msg::WorkerStatusMsg, msg::WorkerStatusMsgPubSubType>(idl::kWorkerStatusTopic);
    auto progress_w =
        node.MakeWriter<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
    auto result_r = node.MakeReader<msg::ResultMsg, msg::ResultMsgPubSubType>(idl::kResultTopic);
    auto model_r = node.MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);

    // A network of the right shape for step k, with finite parameters.
    AdpModelSet shaped(mode, n, config.adp.clamp_nonnegative, config.adp.target_log_scale_g);
    {
      Mlp net(AdpModelSet::Inputs(mode), config.adp.hidden_layers);
      net.SetParams(Eigen::VectorXd::Constant(net.num_params(), 0.25));
      for (int k = 0; k < n; ++k) shaped.Set(k, net, FitSummary{});
    }
    const msg::JobSpec real_job = idl::ToJobSpec(job_id, 1, config, cycle, engine, mode);
    Sent sent;
    // The GUID prefix of this participant: samples from it are its own echoes.
    std::string own_prefix;
    {
      std::ostringstream os;
      os << node.participant()->guid().guidPrefix;
      own_prefix = os.str();
    }
    std::set<std::pair<std::uint64_t, std::uint32_t>> echoed;
    // Steps whose model the coordinator has published: their results are stale from then on.
    std::mutex trained_mutex;
    std::set<int> trained;
    // One thread per group of messages, so that a write blocked on one topic (see the header)
    // does not stop the others.
    std::vector<std::thread> threads;
    auto group = [&](std::function<void(std::uint64_t round, int k)> body) {
      threads.emplace_back([&, body] {
        for (std::uint64_t round = 1; !powerflex::runtime::StopRequested(); ++round) {
          body(round, static_cast<int>(round % static_cast<std::uint64_t>(n)));
          std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(period_s * 1000)));
        }
      });
    };
    // ---- jobs (workers, controllers)
    group([&](std::uint64_t round, int k) {
      (void)round;
      (void)k;
        {
          msg::JobSpec m = real_job;
          m.epoch(0);
          sent.Add("job malformed (epoch 0)", job_w->Write(m));
          m = real_job;
          m.epoch(std::numeric_limits<std::uint64_t>::max());
          m.cycle_speeds_mps()[1] = kNaN;
          sent.Add("job non-finite speed", job_w->Write(m));
          m = real_job;
          m.epoch(std::numeric_limits<std::uint64_t>::max());
          m.config_digest(std::string(64, 'f'));
          sent.Add("job config digest mismatch", job_w->Write(m));
          m = real_job;
          m.job_id("intruder");
          sent.Add("job wrong job", job_w->Write(m));
          m = real_job;
          m.epoch(std::numeric_limits<std::uint64_t>::max());
          idl::SetConfigToml(m, std::string((1 << 20) + 1, '#'));  // one byte over Limits.max_config_bytes
          if (oversized) sent.Add("job oversized config", job_w->Write(m));
          m = real_job;
          m.epoch(1);  // older than any coordinator's (ms since 1970)
          sent.Add("job stale epoch", job_w->Write(m));
        }
    });
    // ---- reachable sets (workers, controllers)
    group([&](std::uint64_t round, int k) {
      (void)round;
      (void)k;
        {
          msg::ReachLayerMsg m = idl::ToReachLayerMsg(job_id, reach, k);
          m.soc_lo()[0] = static_cast<float>(kNaN);
          sent.Add("reach non-finite", reach_w->Write(m));
          m = idl::ToReachLayerMsg(job_id, reach, k);
          m.step(n + 5);
          sent.Add("reach wrong step", reach_w->Write(m));
          m = idl::ToReachLayerMsg(job_id, reach, k);
          m.nx(m.nx() + 1);
          sent.Add("reach malformed (sizes)", reach_w->Write(m));
          m = idl::ToReachLayerMsg("intruder", reach, k);
          sent.Add("reach wrong job", reach_w->Write(m));
          m = idl::ToReachLayerMsg(job_id, reach, k);
          m.nx(3000);
          m.nv(2000);
          if (oversized) sent.Add("reach oversized (cells)", reach_w->Write(m));
          if (oversized && round % 50 == 1) {  // 6 million cells of each, above MAX_CELLS: 48 MB
            m.soc_lo(std::vector<float>(6000000, 0.5f));
            m.soc_hi(std::vector<float>(6000000, 0.6f));
            sent.Add("reach above its IDL bound (cells)", reach_w->Write(m));
          }
        }
    });
    // ---- models (workers, controllers)
    group([&](std::uint64_t round, int k) {
      (void)round;
      (void)k;
        {
          msg::ModelMsg m = idl::ToModelMsg(job_id, shaped, k, 1000000, digest);
          m.params()[0] = kNaN;
          sent.Add("model non-finite", model_w->Write(m));
          m = idl::ToModelMsg(job_id, shaped, k, 1000000, std::string(64, '0'));
          sent.Add("model config digest mismatch", model_w->Write(m));
          m = idl::ToModelMsg("intruder", shaped, k, 1000000, digest);
          sent.Add("model wrong job", model_w->Write(m));
          m = idl::ToModelMsg(job_id, shaped, k, 1000000, digest);
          m.step(n + 3);
          sent.Add("model wrong step", model_w->Write(m));
          m = idl::ToModelMsg(job_id, shaped, k, 1000000, digest);
          m.params().push_back(1.0);
          sent.Add("model malformed (params size)", model_w->Write(m));
          {  // a hidden layer wider than Limits.max_layer_width (256)
            AdpModelSet wide(mode, n, config.adp.clamp_nonnegative, config.adp.target_log_scale_g);
            Mlp net(AdpModelSet::Inputs(mode), {300, 8});
            net.SetParams(Eigen::VectorXd::Constant(net.num_params(), 0.25));
            wide.Set(k, net, FitSummary{});
            m = idl::ToModelMsg(job_id, wide, k, 1000000, digest);
            if (oversized) sent.Add("model oversized (layer width)", model_w->Write(m));
          }
          m = idl::ToModelMsg(job_id, shaped, k, 1, digest);
          m.version(0);
          sent.Add("model malformed (version 0)", model_w->Write(m));
        }
    });
    // ---- tasks, addressed to the real workers
    group([&](std::uint64_t round, int k) {
      (void)round;
      (void)k;
        for (const std::string& w : workers) {
          const Eigen::Matrix3Xd states = Eigen::Matrix3Xd::Constant(3, 4, 0.0).colwise() +
                                          Eigen::Vector3d(0.0, 0.0, 0.6);
          msg::TaskMsg m = idl::ToTaskMsg("intruder", k, 7000000 + round, 0, w, 0, states);
          sent.Add("task wrong job", task_w->Write(m));
          m = idl::ToTaskMsg(job_id, k, 7000000 + round, 0, w, 0, states);
          m.states()[2] = kNaN;
          sent.Add("task non-finite", task_w->Write(m));
          m = idl::ToTaskMsg(job_id, k, 7000000 + round, 0, w, 0, states);
          m.step(n + 1);
          sent.Add("task wrong step", task_w->Write(m));
          m = idl::ToTaskMsg(job_id, k, 7000000 + round, 0, w, 0, states);
          m.count(5);
          sent.Add("task malformed (count)", task_w->Write(m));
          m = idl::ToTaskMsg(job_id, k, 7000000 + round, 0, w, 0, states);
          m.kind(7);
          sent.Add("task malformed (kind)", task_w->Write(m));
          m = idl::ToFitTaskMsg(job_id, k, 7000000 + round, 0, w, 0, states,
                                Eigen::VectorXd::Constant(4, 1.0),
                                std::vector<TargetStatus>(4, TargetStatus::kOk));
          m.targets().pop_back();
          sent.Add("fit task malformed (targets)", task_w->Write(m));
          m = idl::ToFitTaskMsg(job_id, k, 7000000 + round, 0, w, 15, states,
                                Eigen::VectorXd::Constant(4, 1.0),
                                std::vector<TargetStatus>(4, TargetStatus::kOk));
          sent.Add("fit task member beyond the ensemble", task_w->Write(m));
          if (oversized && round % 4 == 1) {
            m = idl::ToTaskMsg(job_id, k, 7000000 + round, 0, w, 0, states);
            m.count(100001);  // declared above Limits.max_states_per_task
            sent.Add("task oversized (count)", task_w->Write(m));
          }
        }
    });
    // ---- worker status (coordinator)
    group([&](std::uint64_t round, int k) {
      (void)round;
      (void)k;
        {
          msg::WorkerStatusMsg m;
          m.worker_id("ghost");
          m.threads(0);
          m.state("idle");
          sent.Add("status malformed (threads 0)", status_w->Write(m));
          m.threads(1000000000);
          sent.Add("status oversized (threads)", status_w->Write(m));
          m.threads(1);
          m.state("bogus");
          sent.Add("status malformed (state)", status_w->Write(m));
        }
    });
    // ---- progress (nobody should act on it)
    group([&](std::uint64_t round, int k) {
      (void)round;
      (void)k;
        {
          msg::JobProgressMsg m;
          m.job_id(job_id);
          m.step(-7);
          m.eta_s(kNaN);
          m.state("bogus");
          sent.Add("progress malformed", progress_w->Write(m));
        }
    });
    // ---- echoes of what the real processes sent, within milliseconds of the original (its
    // own loop, not a round): most arrive while their step still runs (duplicates), the rest
    // after it (stale). Every copy is invalid, or the same bits as the original, or (the altered
    // one) sent only once the step's model has been published: a valid forgery that could
    // arrive before the original (a lost datagram delays the original) is what only DDS
    // Security stops (the header), and would make this test depend on timing.
    threads.emplace_back([&] {
      std::vector<msg::ResultMsg> to_alter;
      while (!powerflex::runtime::StopRequested()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
        for (auto it = to_alter.begin(); it != to_alter.end();) {
          {
            std::lock_guard<std::mutex> lock(trained_mutex);
            if (trained.count(it->step()) == 0) {
              ++it;
              continue;
            }
          }
          it->targets()[0] += 1.0;  // a forgery of a finished step: stale
          sent.Add("result duplicate, altered", result_w->Write(*it));
          it = to_alter.erase(it);
        }
        msg::ResultMsg r;
        std::string from;
        while (result_r->Take(&r, &from)) {
          // Echo each real result once (the peer also reads its own echoes).
          if (from.rfind(own_prefix, 0) == 0 || !echoed.insert({r.task_id(), r.attempt()}).second) continue;
          msg::ResultMsg d = r;
          sent.Add("result duplicate", result_w->Write(d));
          if (d.status() == 0 && !d.targets().empty()) {
            to_alter.push_back(r);
            d = r;
            d.targets()[0] = kNaN;
            d.sample_status()[0] = 0;
            sent.Add("result non-finite", result_w->Write(d));
          }
          if (d.status() == 0 && !d.params().empty()) {
            d = r;
            d.params()[0] = kNaN;
            sent.Add("fit result non-finite", result_w->Write(d));
            d = r;
            d.kind(0);
            sent.Add("fit result wrong kind", result_w->Write(d));
            d = r;
            d.params().pop_back();
            sent.Add("fit result wrong size", result_w->Write(d));
          }
          d = r;
          d.attempt(r.attempt() + 1000);
          sent.Add("result attempt never issued", result_w->Write(d));
          d = r;
          d.job_id("intruder");
          sent.Add("result wrong job", result_w->Write(d));
          d = r;
          d.task_id(r.task_id() ^ (std::uint64_t{1} << 62));
          sent.Add("result task never issued", result_w->Write(d));
        }
      }
    });
    // ---- a flood of large samples: --flood-rate per second of --flood-bytes each, in turn on
    // five topics; in every --flood-above-bound-every-th round, the model and result samples
    // above their type's maximum (a reader refuses those before it stores a byte; the others
    // are stored, taken and dropped by validation)
    if (flood_rate > 0) {
      threads.emplace_back([&] {
        const auto gap = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
            std::chrono::duration<double>(1.0 / flood_rate));
        const std::size_t doubles = flood_bytes / 8;
        // One sequence alone larger than the whole type's maximum serialized size, which is
        // what a reader's slot holds: refused before a byte is stored (8 MB, 10.5 MB).
        const std::size_t max_model_doubles = msg::ModelMsgPubSubType().m_typeSize / 8 + 1;
        const std::size_t max_result_doubles = msg::ResultMsgPubSubType().m_typeSize / 8 + 1;
        auto next = std::chrono::steady_clock::now();
        for (std::uint64_t i = 0; !powerflex::runtime::StopRequested(); ++i) {
          // Every Nth round of the five topics, the model, result and job samples of that round.
          const std::uint64_t round5 = i / 5;
          const bool above = flood_above_bound_every > 0 &&
                             round5 % flood_above_bound_every == flood_above_bound_every - 1;
          const int k = static_cast<int>(i % static_cast<std::uint64_t>(n));
          const std::string tag = above ? " above its type's maximum" : "";
          switch (i % 5) {
            case 0: {
              msg::ModelMsg m = idl::ToModelMsg(job_id, shaped, k, 1000000, digest);
              m.params(std::vector<double>(above ? max_model_doubles : doubles, 0.5));
              sent.Add("flood model" + tag, model_w->Write(m));
              break;
            }
            case 1: {
              msg::ResultMsg m;
              m.job_id(job_id);
              m.step(k);
              m.task_id(9000000 + i);
              m.worker_id(workers.front());
              const std::size_t count = std::min<std::size_t>(doubles / 3, msg::MAX_STATES_PER_TASK);
              m.targets(std::vector<double>(count, 1.0));
              m.argmin_w_e(std::vector<double>(count, 100.0));
              m.argmin_dT(std::vector<double>(count, 0.0));
              m.sample_status(std::vector<std::uint8_t>(count, 0));
              if (above) m.params(std::vector<double>(max_result_doubles, 0.5));
              sent.Add("flood result" + tag, result_w->Write(m));
              break;
            }
            case 2: {
              const Eigen::Matrix3Xd states =
                  Eigen::Matrix3Xd::Constant(3, static_cast<Eigen::Index>(std::max<std::size_t>(1, doubles / 3)), 0.6);
              msg::TaskMsg m = idl::ToTaskMsg(job_id, k, 8000000 + i, 0,
                                              workers[i % workers.size()], 0, states);
              m.kind(7);  // invalid: memory, not work (a valid task is work only DDS Security stops)
              sent.Add("flood task", task_w->Write(m));
              break;
            }
            case 3: {
              msg::JobSpec m = real_job;
              m.epoch(std::numeric_limits<std::uint64_t>::max());
              m.cycle_speeds_mps(std::vector<double>(doubles, 1.0));
              sent.Add("flood job", job_w->Write(m));
              break;
            }
            default: {
              msg::ReachLayerMsg m = idl::ToReachLayerMsg(job_id, reach, k);
              m.soc_lo(std::vector<float>(doubles, 0.5f));
              m.soc_hi(std::vector<float>(doubles, 0.6f));
              sent.Add("flood reach", reach_w->Write(m));
              break;
            }
          }
          next += gap;
          std::this_thread::sleep_until(next);
        }
      });
    }
    // ---- stale copies of the real models
    group([&](std::uint64_t round, int k) {
      (void)round;
      (void)k;
        msg::ModelMsg mm;
        std::string from;
        while (model_r->Take(&mm, &from)) {
          if (from.rfind(own_prefix, 0) == 0) continue;  // its own (and its echoes)
          {
            std::lock_guard<std::mutex> lock(trained_mutex);
            if (std::string(mm.job_id()) == job_id) trained.insert(mm.step());
          }
          if (mm.version() < 2) continue;  // no older one exists
          msg::ModelMsg d = mm;
          d.version(mm.version() - 1);
          for (double& p : d.params()) p = -p;
          sent.Add("model stale version", model_w->Write(d));
        }
    });
    while (!powerflex::runtime::StopRequested()) {
      if (!stats_path.empty()) {
        std::ofstream out(stats_path + ".tmp");
        sent.Print(out);
        out.close();
        std::rename((stats_path + ".tmp").c_str(), stats_path.c_str());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(period_s * 1000)));
    }
    for (std::thread& t : threads) t.join();
    sent.Print(std::cout);
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "powerflex-hostile-peer: " << e.what() << "\n";
    return 1;
  }
}
