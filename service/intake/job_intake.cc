#include "powerflex/service/job_intake.h"

#include <algorithm>
#include <stdexcept>
#include <utility>

namespace powerflex::service {
JobIntake::JobIntake(JobIntakeOptions options, runtime::DropCounter* drops,
                     std::shared_ptr<spdlog::logger> log)
    : options_(std::move(options)), drops_(drops), log_(std::move(log)) {
  if (drops_ == nullptr || log_ == nullptr) {
    throw std::invalid_argument("JobIntake: the drop counter and the log must be given");
  }
  if (options_.max_early < 1 || options_.max_early > 10000000) {
    throw std::invalid_argument("JobIntakeOptions.max_early = " +
                                std::to_string(options_.max_early) +
                                ": must be in [1, 10000000]");
  }
  if (!options_.job_id.empty() && !idl::IsValidId(options_.job_id)) {
    throw std::invalid_argument("job id '" + options_.job_id +
                                "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
}

bool JobIntake::HasReach(int k) const {
  return job_ && k >= 0 && k <= steps() && job_->have_reach[static_cast<std::size_t>(k)];
}

bool JobIntake::InputsReady(int k) const {
  if (!job_ || k < 0 || k >= steps() || !HasReach(k + 1)) return false;
  return k + 1 == steps() || job_->latest->Has(k + 1);
}

const AdpModelSet* JobIntake::version(std::uint64_t v) const {
  if (!job_) return nullptr;
  const auto it = job_->versions.find(v);
  return it == job_->versions.end() ? nullptr : it->second.set.get();
}

int JobIntake::version_steps(std::uint64_t v) const {
  if (!job_) return 0;
  const auto it = job_->versions.find(v);
  return it == job_->versions.end() ? 0 : it->second.steps;
}

int JobIntake::most_version_steps() const {
  int most = 0;
  if (job_) {
    for (const auto& [v, vs] : job_->versions) most = std::max(most, vs.steps);
  }
  return most;
}

std::size_t JobIntake::MemoryBytes() const {
  if (!job_) return 0;
  const EngineMapData& e = job_->content.engine;
  std::size_t bytes = sizeof(double) * (job_->content.cycle.speed_mps.size() + e.speed_rad_s.size() +
                                        e.torque_Nm.size() + e.fuel_g_s.size() +
                                        e.full_load_speed_rad_s.size() + e.full_load_torque_Nm.size());
  if (job_->reach) {
    bytes += static_cast<std::size_t>(job_->reach_count) *
             static_cast<std::size_t>(job_->reach->grid().cells()) * 2 * sizeof(float);
  }
  bytes += job_->latest->MemoryBytes();
  for (const auto& [v, vs] : job_->versions) {
    if (vs.set) bytes += vs.set->MemoryBytes();
  }
  return bytes;
}

bool JobIntake::SameContent(const idl::JobContent& a, const idl::JobContent& b) {
  return a.job_id == b.job_id && a.config_digest == b.config_digest &&
         a.cycle_digest == b.cycle_digest && a.mode == b.mode &&
         a.engine.speed_rad_s == b.engine.speed_rad_s && a.engine.torque_Nm == b.engine.torque_Nm &&
         a.engine.fuel_g_s == b.engine.fuel_g_s &&
         a.engine.full_load_speed_rad_s == b.engine.full_load_speed_rad_s &&
         a.engine.full_load_torque_Nm == b.engine.full_load_torque_Nm;
}

bool JobIntake::TakeJobs(idl::Inbox<msg::JobSpec>& jobs) {
  bool taken = false;
  msg::JobSpec spec;
  std::string sender;
  while (jobs.Take(&spec, &sender)) {
    const bool same_id = job_ && job_->content.job_id == spec.job_id().to_string();
    if (same_id && spec.epoch() == job_->content.epoch) continue;  // a re-delivery
    idl::JobContent content;
    const idl::ValidationResult v = idl::ValidateJobSpec(
        spec, options_.job_id, same_id ? job_->content.epoch : 0, {}, &content);
    if (!v) {
      drops_->Drop("job", sender, v.reason);
      continue;
    }
    if (job_ && SameContent(job_->content, content)) {
      // The same job from a restarted coordinator: what we hold (R(k), phi_k) stays valid.
      log_->info("job {} re-announced (epoch {}), same content: keeping its inputs",
                 content.job_id, content.epoch);
      job_->content.epoch = content.epoch;
      continue;
    }
    if (job_ && !options_.follow_epochs) {
      // Still validated above, so that a peer's bad announcements are counted like any other.
      drops_->Drop("job", sender,
                   "JobSpec of job '" + content.job_id + "' (epoch " +
                       std::to_string(content.epoch) +
                       ") with other content than the job this controller drives (epoch " +
                       std::to_string(job_->content.epoch) + "): its job does not change");
      continue;
    }
    Job job;
    job.content = std::move(content);
    job.model = std::make_unique<VehicleModel>(job.content.config, job.content.engine,
                                               job.content.cycle);
    const int n = job.model->steps();
    job.have_reach.assign(static_cast<std::size_t>(n) + 1, false);
    job.latest = std::make_unique<AdpModelSet>(job.content.mode, n,
                                               job.content.config.adp.clamp_nonnegative,
                                               job.content.config.adp.target_log_scale_g);
    job.latest_versions.assign(static_cast<std::size_t>(n), 0);
    log_->info("job {} (epoch {}): {} demand, {} steps on {}", job.content.job_id,
               job.content.epoch, ToString(job.content.mode), n, job.content.cycle.name);
    job_ = std::move(job);
    newest_complete_ = 0;
    taken = true;
  }
  return taken;
}

void JobIntake::ApplyLayer(const msg::ReachLayerMsg& m, const std::string& sender) {
  const ReachGrid* grid = job_->reach ? &job_->reach->grid() : nullptr;
  const idl::ValidationResult v =
      idl::ValidateReachLayerMsg(m, job_->content.Context(), {}, grid);
  if (!v) {
    drops_->Drop("reach", sender, v.reason);
    return;
  }
  idl::ReachLayerStep layer = idl::FromReachLayerMsg(m);
  if (!job_->reach) {
    // The grid comes with the first layer.
    job_->reach = std::make_unique<ReachableSets>(
        ReachableSets::Empty(job_->content.mode, layer.grid, steps()));
  }
  job_->reach->SetLayer(layer.step, std::move(layer.layer));
  if (!job_->have_reach[static_cast<std::size_t>(layer.step)]) {
    job_->have_reach[static_cast<std::size_t>(layer.step)] = true;
    ++job_->reach_count;
  }
}

void JobIntake::ApplyModel(const msg::ModelMsg& m, const std::string& sender) {
  const int k = m.step();
  const idl::JobContext ctx = job_->content.Context();
  if (options_.keep_versions) {
    // Versions are independent sets, so each is validated against "none held".
    const idl::ValidationResult v = idl::ValidateModelMsg(m, ctx, 0);
    if (!v) {
      drops_->Drop("model", sender, v.reason);
      return;
    }
    VersionSet& vs = job_->versions[m.version()];
    if (!vs.set) vs.set = std::make_unique<AdpModelSet>(idl::MakeModelSet(m));
    const bool had = vs.set->Has(k);
    idl::ApplyModelMsg(m, vs.set.get());
    if (!had) ++vs.steps;
    if (vs.steps == steps() && m.version() > newest_complete_) {
      newest_complete_ = m.version();
      log_->info("model version {} complete ({} steps)", m.version(), steps());
    }
    return;
  }
  const std::uint64_t held =
      k >= 0 && k < steps() ? job_->latest_versions[static_cast<std::size_t>(k)] : 0;
  const idl::ValidationResult v = idl::ValidateModelMsg(m, ctx, held);
  if (!v) {
    drops_->Drop("model", sender, v.reason);
    return;
  }
  idl::ApplyModelMsg(m, job_->latest.get());
  job_->latest_versions[static_cast<std::size_t>(k)] = m.version();
}

bool JobIntake::Poll(const JobInboxes& in) {
  bool new_job = false;
  if (in.jobs != nullptr) new_job = TakeJobs(*in.jobs);
  // Layers and models: straight to the job when it is known, else held (up to the cap).
  auto take = [&](auto* inbox, auto& held, const char* topic, const char* type, auto apply) {
    if (inbox == nullptr) return;
    typename std::decay_t<decltype(held)>::value_type::first_type m;
    std::string sender;
    while (inbox->Take(&m, &sender)) {
      if (!options_.job_id.empty() && m.job_id().to_string() != options_.job_id) {
        // Of another job: never applied, so not held before the job is known either.
        drops_->Drop(topic, sender, std::string(type) + ".job_id: '" +
                                        m.job_id().to_string().substr(0, 64) + "', expected '" +
                                        options_.job_id + "'");
        continue;
      }
      if (job_) {
        apply(m, sender);
      } else if (held.size() >= options_.max_early) {
        drops_->Drop(topic, sender, "more than " + std::to_string(options_.max_early) +
                                        " held before the job is known");
      } else {
        held.emplace_back(std::move(m), std::move(sender));
      }
    }
  };
  // Held messages first, in arrival order, once the job is known.
  if (job_) {
    for (const auto& [m, sender] : early_reach_) ApplyLayer(m, sender);
    for (const auto& [m, sender] : early_models_) ApplyModel(m, sender);
    early_reach_.clear();
    early_models_.clear();
  }
  take(in.reach, early_reach_, "reach", "ReachLayerMsg",
       [this](const msg::ReachLayerMsg& m, const std::string& s) { ApplyLayer(m, s); });
  take(in.models, early_models_, "model", "ModelMsg",
       [this](const msg::ModelMsg& m, const std::string& s) { ApplyModel(m, s); });
  return new_job;
}

}  // namespace powerflex::service
