#include "powerflex/core/online.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "powerflex/core/rng.h"
#include "powerflex/core/terminal_penalty.h"

namespace powerflex {
namespace {

// A standard normal draw (Box-Muller on two counter-based uniforms): a pure function of its
// (seed, stream, index).
double StandardNormal(std::uint64_t seed, std::uint64_t stream, std::uint64_t index) {
  CounterRng rng(seed, stream, index);
  const double u1 = 1.0 - rng.Uniform();  // (0, 1]
  const double u2 = rng.Uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

constexpr std::uint64_t kPlanStream = 0x706c616e;  // "plan"

}  // namespace

bool OnlineOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error != nullptr) *error = why;
    return false;
  };
  if (horizon_steps < 1 || horizon_steps > 100000) {
    return fail("online horizon = " + std::to_string(horizon_steps) +
                " steps: must be in [1, 100000]");
  }
  if (renew_steps < 1 || renew_steps > horizon_steps) {
    return fail("online renewal = " + std::to_string(renew_steps) + " steps: must be in [1, " +
                std::to_string(horizon_steps) + "] (the horizon)");
  }
  if (!std::isfinite(plan_noise) || plan_noise < 0.0 || plan_noise > 1.0) {
    return fail("online plan noise = " + std::to_string(plan_noise) + ": must be in [0, 1]");
  }
  return true;
}

int HorizonCount(int road_steps, const OnlineOptions& o) {
  if (road_steps <= 0) return 0;
  if (o.horizon_steps >= road_steps) return 1;
  // The first r with r * T + H >= N.
  const int remaining = road_steps - o.horizon_steps;
  return (remaining + o.renew_steps - 1) / o.renew_steps + 1;
}

HorizonPlan PlanHorizon(const DriveCycle& road, const OnlineOptions& o, int index) {
  std::string invalid;
  if (!o.IsValid(&invalid)) throw std::invalid_argument(invalid);
  const int n = road.Steps();
  if (index < 0 || index >= HorizonCount(n, o)) {
    throw std::invalid_argument("horizon " + std::to_string(index) + ": the drive of " +
                                std::to_string(n) + " steps has " +
                                std::to_string(HorizonCount(n, o)) + " horizons");
  }
  HorizonPlan h;
  h.index = index;
  h.start = index * o.renew_steps;
  const int steps = std::min(o.horizon_steps, n - h.start);
  h.plan.name = road.name;
  h.plan.time_step_s = road.time_step_s;
  h.plan.speed_mps.resize(static_cast<std::size_t>(steps) + 1);
  const double scale = o.plan_noise / std::sqrt(static_cast<double>(o.horizon_steps));
  double error = 0.0;
  for (int j = 0; j <= steps; ++j) {
    if (j > 0 && o.plan_noise > 0.0) {
      error += scale * StandardNormal(o.plan_seed, kPlanStream + static_cast<std::uint64_t>(index),
                                      static_cast<std::uint64_t>(j));
    }
    const double v = road.speed_mps[static_cast<std::size_t>(h.start + j)];
    h.plan.speed_mps[static_cast<std::size_t>(j)] = std::max(0.0, v * (1.0 + error));
  }
  return h;
}

const char* ToString(HorizonEnd e) {
  switch (e) {
    case HorizonEnd::kValue: return "value";
    case HorizonEnd::kDrivePenalty: return "drive-penalty";
  }
  return "?";
}

ProblemConfig HorizonConfig(const ProblemConfig& drive, const HorizonPlan& plan, int road_steps,
                            HorizonEnd end) {
  ProblemConfig c = drive;
  const bool last = plan.start + plan.plan.Steps() >= road_steps;
  if (!last && end == HorizonEnd::kValue) {
    ProblemBounds& b = c.bounds;
    b.zero_cost_dx_m = b.terminal_dx_m;
    b.zero_cost_dv_mps = b.terminal_dv_mps;
    b.zero_cost_soc = b.terminal_soc;
  }
  return c;
}

const char* ToString(OnlineSource s) {
  switch (s) {
    case OnlineSource::kModels: return "models";
    case OnlineSource::kNoModels: return "no_models";
    case OnlineSource::kOutsideSet: return "outside_set";
    case OnlineSource::kRoadRejects: return "road_rejects";
  }
  return "?";
}

OnlineDrive::OnlineDrive(const VehicleModel& road, Mode mode, const State& x0,
                         const ClosedLoopOptions& loop, double lambda)
    : road_(road), mode_(mode), loop_(loop), lambda_(lambda), x_(x0) {
  std::string invalid;
  if (!loop.IsValid(&invalid)) throw std::invalid_argument(invalid);
  if (!loop.base_inputs.empty()) {
    throw std::invalid_argument("OnlineDrive: ClosedLoopOptions.base_inputs must be empty");
  }
  if (!std::isfinite(lambda) || lambda < 0.0) {
    throw std::invalid_argument("OnlineDrive: fallback lambda = " + std::to_string(lambda) +
                                " g per unit SoC: must be finite and >= 0");
  }
  if (!road.InStateBox(0, x0)) {
    throw std::invalid_argument("OnlineDrive: the initial state is outside the state box");
  }
  result_.trajectory.reserve(static_cast<std::size_t>(road.steps()) + 1);
}

void OnlineDrive::Offer(HorizonModels m) {
  if (m.model == nullptr || m.reach == nullptr || m.phi == nullptr) {
    throw std::invalid_argument("OnlineDrive::Offer: horizon " + std::to_string(m.index) +
                                " lacks its model, R(k) or phi");
  }
  if (m.start < 0 || m.start + m.steps() > road_.steps()) {
    throw std::invalid_argument("OnlineDrive::Offer: horizon " + std::to_string(m.index) +
                                " covers steps " + std::to_string(m.start) + "-" +
                                std::to_string(m.start + m.steps()) + ", outside the drive's 0-" +
                                std::to_string(road_.steps()));
  }
  if (m.reach->steps() != m.steps()) {
    throw std::invalid_argument("OnlineDrive::Offer: horizon " + std::to_string(m.index) +
                                ": R(k) of another length than its plan");
  }
  const auto at = std::find_if(held_.begin(), held_.end(),
                               [&](const HorizonModels& h) { return h.index <= m.index; });
  if (at != held_.end() && at->index == m.index) {
    *at = std::move(m);
  } else {
    held_.insert(at, std::move(m));
  }
}

int OnlineDrive::steps_on(int index) const {
  const auto it = per_horizon_.find(index);
  return it == per_horizon_.end() ? 0 : it->second;
}

bool OnlineDrive::Fallback(const State& x, StepResult* out, Input* u) const {
  // dT_d: the grid value whose next dv is nearest -dx / tau (fixed demand, dT_d = 0, when
  // there is no deviation), then the nearer to 0; the first with a feasible input is used.
  struct Torque {
    double dT;
    double miss;
  };
  std::vector<Torque> torques{{0.0, 0.0}};
  if (mode_ == Mode::kFlexible) {
    const double target = -x.dx_m / kFallbackReturnTime_s;
    torques.clear();
    for (double d : road_.torque_deviation_grid()) {
      double dx_next = 0.0, dv_next = 0.0;
      road_.StepFlexible(t_, x.dx_m, x.dv_mps, d, &dx_next, &dv_next);
      torques.push_back({d, std::abs(dv_next - target)});
    }
    std::stable_sort(torques.begin(), torques.end(), [](const Torque& a, const Torque& b) {
      return a.miss < b.miss || (a.miss == b.miss && std::abs(a.dT) < std::abs(b.dT));
    });
  }
  for (const Torque& tq : torques) {
    double best = std::numeric_limits<double>::infinity();
    for (double w : road_.engine_speed_grid()) {
      const Input cand{w, tq.dT};
      const StepResult r = road_.Step(t_, x, cand);
      if (!r.feasible()) continue;
      const double cost = r.fuel_g - lambda_ * (r.next.soc - x.soc);  // ECMS, ecms.h
      if (cost < best) {
        best = cost;
        *out = r;
        *u = cand;
      }
    }
    if (std::isfinite(best)) return true;
  }
  return false;
}

const OnlineStep& OnlineDrive::Step() {
  if (done()) throw std::logic_error("OnlineDrive::Step: the drive is over");
  // Sets that ended before this step are of no more use.
  held_.erase(std::remove_if(held_.begin(), held_.end(),
                             [&](const HorizonModels& h) { return h.start + h.steps() <= t_; }),
              held_.end());
  OnlineStep step;
  step.t = t_;
  step.source = OnlineSource::kNoModels;
  StepResult r;
  Input u;
  bool decided = false;
  for (const HorizonModels& h : held_) {
    if (h.start > t_) continue;
    const int k = t_ - h.start;
    step.source = OnlineSource::kOutsideSet;
    if (!h.reach->Contains(k, x_)) continue;
    step.source = OnlineSource::kRoadRejects;
    const Decision d = DecideStep(*h.model, *h.reach, mode_, k, x_, *h.phi, loop_, &scratch_, &pool_);
    if (d.found) {
      r = road_.Step(t_, x_, d.u);  // the road, not the plan, decides what happens
      if (r.feasible()) {
        u = d.u;
        step.source = OnlineSource::kModels;
        step.horizon = h.index;
        decided = true;
      }
    }
    break;  // the newest set that holds the state decides, or the road refuses it
  }
  TrajectoryPoint tp;
  tp.t_s = t_ * road_.dt_s();
  tp.v_mps = road_.plan()[static_cast<std::size_t>(t_)].v_mps;
  tp.x = x_;
  tp.fuel_cum_g = fuel_;
  if (!decided && !Fallback(x_, &r, &u)) {
    std::ostringstream os;
    os << "no feasible input at step " << t_ << " from state [" << x_.dx_m << ", " << x_.dv_mps
       << ", " << x_.soc << "], neither from the models nor by the fallback";
    failed_ = true;
    result_.reason = os.str();
    result_.trajectory.push_back(tp);
    result_.terminal = x_;
    result_.fuel_g = fuel_;
    result_.terminal_penalty_g = std::numeric_limits<double>::infinity();
    steps_.push_back(step);
    return steps_.back();
  }
  tp.u = u;
  tp.T_e_Nm = r.pt.T_e_Nm;
  tp.P_e_W = r.pt.P_e_W;
  tp.P_batt_W = r.pt.P_batt_W;
  result_.trajectory.push_back(tp);
  fuel_ += r.fuel_g;
  x_ = r.next;
  ++counts_[static_cast<int>(step.source)];
  if (step.horizon >= 0) ++per_horizon_[step.horizon];
  steps_.push_back(step);
  ++t_;
  result_.fuel_g = fuel_;
  result_.terminal = x_;
  if (t_ == road_.steps()) {
    TrajectoryPoint last;
    last.t_s = t_ * road_.dt_s();
    last.v_mps = road_.cycle().speed_mps.back();
    last.x = x_;
    last.fuel_cum_g = fuel_;
    result_.trajectory.push_back(last);
    result_.terminal_penalty_g = TerminalPenalty(x_, road_.bounds(), mode_);
    result_.feasible = std::isfinite(result_.terminal_penalty_g);
    if (!result_.feasible) {
      std::ostringstream os;
      os << "the final state [" << x_.dx_m << ", " << x_.dv_mps << ", " << x_.soc
         << "] is outside the terminal set";
      result_.reason = os.str();
    }
  }
  return steps_.back();
}

}  // namespace powerflex
