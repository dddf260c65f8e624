#include "powerflex/core/controller.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "powerflex/core/check.h"
#include "powerflex/core/parallel_for.h"
#include "powerflex/core/phi_screen.h"
#include "powerflex/core/plant_tables.h"

namespace powerflex {

State InitialState(const ProblemConfig& config, Mode mode) {
  State x{config.initial_state[0], config.initial_state[1], config.initial_state[2]};
  if (mode == Mode::kFixed) {
    x.dx_m = 0.0;
    x.dv_mps = 0.0;
  }
  return x;
}

void GenerateCandidates(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                        const State& x, CandidateSet* out) {
  out->inputs.clear();
  out->fuel_g.clear();
  const std::vector<double>& w_grid = model.engine_speed_grid();
  static const std::vector<double> kZero{0.0};
  const std::vector<double>& t_grid = mode == Mode::kFlexible ? model.torque_deviation_grid() : kZero;
  const std::size_t capacity = w_grid.size() * t_grid.size();
  if (static_cast<std::size_t>(out->next.cols()) < capacity) {
    out->next.resize(3, static_cast<Eigen::Index>(capacity));
    out->value.resize(static_cast<Eigen::Index>(capacity));
  }
  out->inputs.reserve(capacity);
  out->fuel_g.reserve(capacity);
  for (double dT : t_grid) {
    double dx1 = 0.0;
    double dv1 = 0.0;
    if (mode == Mode::kFlexible) model.StepFlexible(k, x.dx_m, x.dv_mps, dT, &dx1, &dv1);
    double lo = 0.0;
    double hi = 0.0;
    if (!reach.SocInterval(k + 1, dx1, dv1, &lo, &hi)) continue;
    for (double w : w_grid) {
      const Input u{w, dT};
      double dsoc = 0.0;
      double fuel = 0.0;
      if (model.SocDeltaAndFuel(k, x.dv_mps, u, &dsoc, &fuel) != Infeasibility::kNone) continue;
      const double soc1 = x.soc + dsoc;
      if (!(soc1 >= lo && soc1 <= hi)) continue;
      const Eigen::Index c = static_cast<Eigen::Index>(out->inputs.size());
      out->inputs.push_back(u);
      out->fuel_g.push_back(fuel);
      out->next(0, c) = dx1;
      out->next(1, c) = dv1;
      out->next(2, c) = soc1;
    }
  }
}

namespace internal {
namespace {

// Fills scratch->value(c) by the screen of phi_screen.h (one group: the state's candidates):
// exact for every candidate that can be, or tie, the argmin, +inf for the others. False if the
// screen does not apply (phi_{k1} has no network view, or a log-scaled one).
bool ScreenedValues(const CostToGo& phi, int k1, int n, CandidateSet* scratch) {
  const std::size_t begin[2] = {0, static_cast<std::size_t>(n)};
  ScreenCandidates c;
  c.dx = scratch->next.data();
  c.dv = scratch->next.data() + 1;
  c.soc = scratch->next.data() + 2;
  c.stride = 3;
  c.fuel = scratch->fuel_g.data();
  c.group_begin = begin;
  c.groups = 1;
  return ScreenedPhiValues(phi, k1, c, scratch->value.data());
}

// The admissible candidates into `scratch` by the hoisted plant (plant_tables.h, shared with
// the Bellman kernel): the same candidates as GenerateCandidates, bit for bit
// (bellman_kernel_test.cc).
void HoistedCandidates(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                       const State& x, CandidateSet* scratch) {
  thread_local std::vector<int> index;
  thread_local std::vector<double> dx, dv, soc;
  index.clear();
  dx.clear();
  dv.clear();
  soc.clear();
  scratch->inputs.clear();
  scratch->fuel_g.clear();
  const PlantTables tables = MakePlantTables(model, mode, k);
  AppendCandidates(model, reach, mode, k, tables, x, &index, &scratch->fuel_g, &dx, &dv, &soc);
  const Eigen::Index m = static_cast<Eigen::Index>(index.size());
  if (scratch->next.cols() < m) {
    scratch->next.resize(3, m);
    scratch->value.resize(m);
  }
  const std::size_t nw = tables.w_e.size();
  for (Eigen::Index c = 0; c < m; ++c) {
    const std::size_t u = static_cast<std::size_t>(index[static_cast<std::size_t>(c)]);
    scratch->inputs.push_back(Input{tables.w_e[u % nw], tables.dT[u / nw]});
    const std::size_t cc = static_cast<std::size_t>(c);
    scratch->next.col(c) << dx[cc], dv[cc], soc[cc];
  }
}

// The first minimum of fuel + value over the candidates, in candidate order.
Decision Pick(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
              const State& x, const CostToGo* phi, const CandidateSet& s) {
  Decision d;
  const int n = s.size();
  double best = std::numeric_limits<double>::infinity();
  int arg = -1;
  for (int c = 0; c < n; ++c) {
    const double cost = s.fuel_g[static_cast<std::size_t>(c)] + s.value(c);
    if (cost < best) {
      best = cost;
      arg = c;
    }
  }
  if (arg < 0) return d;  // every candidate had an infinite or NaN cost-to-go
  d.found = true;
  d.u = s.inputs[static_cast<std::size_t>(arg)];
  d.cost = best;
  d.fuel_g = s.fuel_g[static_cast<std::size_t>(arg)];
  d.next = State{s.next(0, arg), s.next(1, arg), s.next(2, arg)};
  if (model.config().adp.refine_w_e && d.u.w_e_rad_s > 0.0) {
    RefineEngineSpeed(model, reach, mode, k, x, phi, &d);
  }
  return d;
}

// Every candidate's value, in double: psi at k + 1 == N, else phi.
void AllValues(const VehicleModel& model, Mode mode, int k, const CostToGo* phi,
               CandidateSet* scratch) {
  const int n = scratch->size();
  if (k + 1 == model.steps()) {
    for (int c = 0; c < n; ++c) {
      const State s{scratch->next(0, c), scratch->next(1, c), scratch->next(2, c)};
      scratch->value(c) = TerminalPenalty(s, model.bounds(), mode);  // phi_N = psi, Eq. (36)
    }
  } else {
    PF_CHECK(phi != nullptr);
    phi->Evaluate(k + 1, scratch->next.leftCols(n), scratch->value.head(n));
  }
}

}  // namespace

Decision DecideReference(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                         const State& x, const CostToGo* phi, CandidateSet* scratch) {
  HoistedCandidates(model, reach, mode, k, x, scratch);
  if (scratch->size() == 0) return Decision{};
  AllValues(model, mode, k, phi, scratch);
  return Pick(model, reach, mode, k, x, phi, *scratch);
}

}  // namespace internal

Decision Decide(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                const State& x, const CostToGo* phi, CandidateSet* scratch) {
  internal::HoistedCandidates(model, reach, mode, k, x, scratch);
  const int n = scratch->size();
  if (n == 0) return Decision{};
  // phi_{k+1} a network (CostToGo::NetworkAt): the screen; psi next, or no screen: every
  // candidate in double.
  const bool screened = k + 1 < model.steps() && phi != nullptr &&
                        internal::ScreenedValues(*phi, k + 1, n, scratch);
  if (!screened) internal::AllValues(model, mode, k, phi, scratch);
  return internal::Pick(model, reach, mode, k, x, phi, *scratch);
}

namespace {

// Cost of (w_e, dT) from x at step k, +inf when inadmissible (X' must stay in R(k+1)).
double InputCost(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                 const State& x, const CostToGo* phi, const Input& u, State* next, double* fuel) {
  const StepResult r = model.Step(k, x, u);
  if (!r.feasible() || !reach.Contains(k + 1, r.next)) {
    return std::numeric_limits<double>::infinity();
  }
  double v = 0.0;
  if (k + 1 == model.steps()) {
    v = TerminalPenalty(r.next, model.bounds(), mode);
  } else {
    Eigen::Matrix3Xd one(3, 1);
    one << r.next.dx_m, r.next.dv_mps, r.next.soc;
    Eigen::VectorXd out(1);
    phi->Evaluate(k + 1, one, out);
    v = out(0);
  }
  *next = r.next;
  *fuel = r.fuel_g;
  return r.fuel_g + v;
}

}  // namespace

void RefineEngineSpeed(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                       const State& x, const CostToGo* phi, Decision* d) {
  // Golden-section search on w_e within one grid step of the best grid value, dT_d fixed.
  // The cost need not be unimodal there; the result is kept only if it beats the grid point.
  const double step = model.config().input_grid.w_e_step_rad_s;
  double a = std::max(d->u.w_e_rad_s - step, model.engine().min_speed_rad_s());
  double b = std::min(d->u.w_e_rad_s + step, model.engine().max_speed_rad_s());
  if (!(b > a)) return;
  constexpr double kInvPhi = 0.6180339887498949;
  State next;
  double fuel = 0.0;
  auto f = [&](double w) {
    return InputCost(model, reach, mode, k, x, phi, Input{w, d->u.dT_Nm}, &next, &fuel);
  };
  double c = b - kInvPhi * (b - a);
  double e = a + kInvPhi * (b - a);
  double fc = f(c);
  double fe = f(e);
  for (int it = 0; it < 24 && b - a > 1e-3; ++it) {
    if (fc < fe) {
      b = e;
      e = c;
      fe = fc;
      c = b - kInvPhi * (b - a);
      fc = f(c);
    } else {
      a = c;
      c = e;
      fc = fe;
      e = a + kInvPhi * (b - a);
      fe = f(e);
    }
  }
  const double w = fc < fe ? c : e;
  const double cost = f(w);
  if (cost < d->cost) {
    d->u.w_e_rad_s = w;
    d->cost = cost;
    d->next = next;
    d->fuel_g = fuel;
  }
}

bool ClosedLoopOptions::IsValid(std::string* error) const {
  if (!(rollout_candidates >= 0 && rollout_candidates <= 4096)) {
    if (error != nullptr) {
      *error = "rollout_candidates = " + std::to_string(rollout_candidates) +
               ": must be in [0, 4096]";
    }
    return false;
  }
  if (!(threads >= 0 && threads <= 1024)) {
    if (error != nullptr) {
      *error = "threads = " + std::to_string(threads) + ": must be in [0, 1024]";
    }
    return false;
  }
  return true;
}

ClosedLoopOptions ClosedLoopOptionsFrom(const ProblemConfig& config) {
  ClosedLoopOptions o;
  o.rollout_candidates = config.adp.rollout_candidates;
  return o;
}

std::vector<Input> AppliedInputs(const RolloutResult& run, int steps) {
  std::vector<Input> u;
  if (steps < 0 || run.trajectory.size() != static_cast<std::size_t>(steps) + 1) return u;
  u.reserve(static_cast<std::size_t>(steps));
  for (int k = 0; k < steps; ++k) u.push_back(run.trajectory[static_cast<std::size_t>(k)].u);
  return u;
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The rest of a trajectory from step k0: the input applied at each step k0 .. N-1, the fuel
// it burns, and psi(X_N).
struct Tail {
  int k0 = 0;
  std::vector<Input> u;
  std::vector<double> fuel;
  double terminal = kInf;

  void Reset(int k) {
    k0 = k;
    u.clear();
    fuel.clear();
    terminal = kInf;
  }
  // J of the rest from step k >= k0 (fuel summed from k, as the run spends it).
  double CostFrom(int k) const {
    double f = 0.0;
    for (std::size_t j = static_cast<std::size_t>(k - k0); j < fuel.size(); ++j) f += fuel[j];
    return f + terminal;
  }
};

// The greedy Algorithm 2 run from x at step k to N on the plant: its J (+inf when it fails to
// reach the terminal set), with its inputs appended to `tail` when not null.
double GreedyTail(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                  const State& x, const CostToGo& phi, CandidateSet* scratch, Tail* tail) {
  const int n = model.steps();
  State s = x;
  double fuel = 0.0;
  for (int j = k; j < n; ++j) {
    if (!reach.Contains(j, s)) return kInf;
    const Decision d = Decide(model, reach, mode, j, s, &phi, scratch);
    if (!d.found) return kInf;
    const StepResult r = model.Step(j, s, d.u);  // the plant, as in RunClosedLoop
    PF_CHECK(r.feasible());
    fuel += r.fuel_g;
    if (tail != nullptr) {
      tail->u.push_back(d.u);
      tail->fuel.push_back(r.fuel_g);
    }
    s = r.next;
  }
  const double end = TerminalPenalty(s, model.bounds(), mode);
  if (tail != nullptr) tail->terminal = end;
  return fuel + end;
}

}  // namespace

double GreedyCostToGo(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                      const State& x, const CostToGo& phi, CandidateSet* scratch) {
  return GreedyTail(model, reach, mode, k, x, phi, scratch, nullptr);
}

namespace {

// The rollout decision of ClosedLoopOptions at step k from x: the greedy argmin `greedy` and
// the other best candidates by fuel + phi, each scored by its fuel plus the J of the greedy
// run from its next state. Fills `best` with the winner's trajectory from k; returns its J.
double RolloutChoice(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                     const State& x, const CostToGo& phi, const Decision& greedy, int candidates,
                     int threads, CandidateSet* scratch, std::vector<CandidateSet>* pool,
                     Tail* best) {
  CandidateSet& all = *scratch;
  internal::DecideReference(model, reach, mode, k, x, &phi, &all);  // every value in double
  const int n = all.size();
  auto q = [&](int c) { return all.fuel_g[static_cast<std::size_t>(c)] + all.value(c); };
  std::vector<int> order;
  order.reserve(static_cast<std::size_t>(n));
  for (int c = 0; c < n; ++c) {
    if (std::isfinite(q(c))) order.push_back(c);
  }
  const std::size_t keep = std::min(order.size(), static_cast<std::size_t>(candidates));
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(keep), order.end(),
                    [&](int a, int b) { return q(a) < q(b) || (q(a) == q(b) && a < b); });
  order.resize(keep);
  // The candidates leave `all` before the simulations reuse the scratch buffers.
  struct Candidate {
    Input u;
    double fuel;
    State next;
  };
  std::vector<Candidate> chosen;
  chosen.reserve(keep);
  for (int c : order) {
    chosen.push_back(Candidate{all.inputs[static_cast<std::size_t>(c)],
                               all.fuel_g[static_cast<std::size_t>(c)],
                               State{all.next(0, c), all.next(1, c), all.next(2, c)}});
  }
  // The greedy choice is always scored (with refine_w_e it may be off the grid), first, so
  // it wins ties. The candidates' greedy runs are independent: they run side by side on
  // `threads`, each with its own scratch, and are compared in this order afterwards, so the
  // choice does not depend on the threads.
  struct Scored {
    Input u;
    double fuel;
    State next;
  };
  std::vector<Scored> runs{{greedy.u, greedy.fuel_g, greedy.next}};
  for (const Candidate& c : chosen) {
    if (c.u.w_e_rad_s == greedy.u.w_e_rad_s && c.u.dT_Nm == greedy.u.dT_Nm) continue;
    runs.push_back(Scored{c.u, c.fuel, c.next});
  }
  std::vector<Tail> tails(runs.size());
  std::vector<double> scores(runs.size(), kInf);
  const int workers = std::min(ThreadCount(threads), static_cast<int>(runs.size()));
  if (pool->size() < static_cast<std::size_t>(workers)) {
    pool->resize(static_cast<std::size_t>(workers));
  }
  ParallelForWithThread(0, static_cast<std::int64_t>(runs.size()), workers,
                        [&](int t, std::int64_t i) {
    const std::size_t r = static_cast<std::size_t>(i);
    Tail& trial = tails[r];
    trial.Reset(k);
    trial.u.push_back(runs[r].u);
    trial.fuel.push_back(runs[r].fuel);
    CandidateSet* own = t == 0 ? &all : &(*pool)[static_cast<std::size_t>(t)];
    scores[r] =
        runs[r].fuel + GreedyTail(model, reach, mode, k + 1, runs[r].next, phi, own, &trial);
  });
  std::size_t winner = 0;
  for (std::size_t i = 1; i < runs.size(); ++i) {
    if (scores[i] < scores[winner]) winner = i;
  }
  std::swap(*best, tails[winner]);
  return scores[winner];
}

}  // namespace

Decision DecideStep(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                    const State& x, const CostToGo& phi, const ClosedLoopOptions& options,
                    CandidateSet* scratch, std::vector<CandidateSet>* pool) {
  std::string invalid;
  if (!options.IsValid(&invalid)) throw std::invalid_argument(invalid);
  if (!options.base_inputs.empty()) {
    throw std::invalid_argument("DecideStep: ClosedLoopOptions.base_inputs must be empty "
                                "(the fortified rollout needs RunClosedLoop)");
  }
  Decision d = Decide(model, reach, mode, k, x, &phi, scratch);
  if (!d.found || options.rollout_candidates == 0) return d;
  Tail best;
  d.cost = RolloutChoice(model, reach, mode, k, x, phi, d, options.rollout_candidates,
                         options.threads, scratch, pool, &best);
  d.u = best.u.front();
  d.fuel_g = best.fuel.front();
  const StepResult r = model.Step(k, x, d.u);
  PF_CHECK(r.feasible());
  d.next = r.next;
  return d;
}

namespace {

// The base trajectory of ClosedLoopOptions::base_inputs replayed on the plant from x0: false,
// with the reason in `report`, when it leaves R(k) or misses the terminal set.
bool ReplayBase(const VehicleModel& model, const ReachableSets& reach, Mode mode, const State& x0,
                const std::vector<Input>& inputs, Tail* tail, FortifyReport* report) {
  const int n = model.steps();
  report->base_given = true;
  std::ostringstream why;
  if (inputs.size() != static_cast<std::size_t>(n)) {
    why << "base_inputs has " << inputs.size() << " inputs for " << n << " steps";
    report->base_reason = why.str();
    return false;
  }
  tail->Reset(0);
  State s = x0;
  for (int k = 0; k < n; ++k) {
    const Input& u = inputs[static_cast<std::size_t>(k)];
    const StepResult r = model.Step(k, s, u);
    if (!r.feasible() || !reach.Contains(k + 1, r.next)) {
      why << "base input " << k << " (w_e " << u.w_e_rad_s << " rad/s, dT_d " << u.dT_Nm
          << " N m) " << (r.feasible() ? "leaves R(k+1)" : "is infeasible on the plant")
          << " from state [" << s.dx_m << ", " << s.dv_mps << ", " << s.soc << "]";
      report->base_reason = why.str();
      return false;
    }
    tail->u.push_back(u);
    tail->fuel.push_back(r.fuel_g);
    s = r.next;
  }
  tail->terminal = TerminalPenalty(s, model.bounds(), mode);
  if (!std::isfinite(tail->terminal)) {
    report->base_reason = "base trajectory ends outside the terminal set";
    return false;
  }
  report->base_feasible = true;
  report->base_cost_g = tail->CostFrom(0);
  return true;
}

}  // namespace

RolloutResult RunClosedLoop(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                            const State& x0, const CostToGo& phi,
                            const ClosedLoopOptions& options) {
  return RunClosedLoop(model, reach, mode, x0, [&phi](int) { return &phi; }, options);
}

RolloutResult RunClosedLoop(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                            const State& x0,
                            const std::function<const CostToGo*(int k)>& phi_for_step,
                            const ClosedLoopOptions& options) {
  std::string invalid;
  if (!options.IsValid(&invalid)) throw std::invalid_argument(invalid);
  RolloutResult r;
  const int n = model.steps();
  State x = x0;
  double fuel = 0.0;
  CandidateSet scratch;
  std::vector<CandidateSet> pool;  // the rollout's other threads' scratch (slot 0 unused)
  r.trajectory.reserve(static_cast<std::size_t>(n) + 1);
  if (!reach.Contains(0, x)) {
    std::ostringstream os;
    os << "initial state [" << x.dx_m << ", " << x.dv_mps << ", " << x.soc
       << "] is not in R(0): no admissible control sequence reaches the terminal set";
    r.reason = os.str();
    r.terminal = x;
    return r;
  }
  // The fortified rollout's tentative best trajectory (ClosedLoopOptions::base_inputs): the
  // base run at first; the rest of it from step k costs best.CostFrom(k).
  const bool fortified = options.rollout_candidates > 0 || !options.base_inputs.empty();
  Tail best;
  Tail own;
  bool have_best = false;
  const CostToGo* best_is_greedy_of = nullptr;  // best's rest is the greedy run under it
  if (!options.base_inputs.empty()) {
    have_best = ReplayBase(model, reach, mode, x0, options.base_inputs, &best, &r.fortify);
  }
  bool on_base = have_best;
  for (int k = 0; k < n; ++k) {
    TrajectoryPoint tp;
    tp.t_s = k * model.dt_s();
    tp.v_mps = model.plan()[static_cast<std::size_t>(k)].v_mps;
    tp.x = x;
    tp.fuel_cum_g = fuel;
    const CostToGo* phi = phi_for_step(k);
    if (phi == nullptr) {
      r.reason = "stopped";
      r.terminal = x;
      r.fuel_g = fuel;
      return r;
    }
    const Decision d = Decide(model, reach, mode, k, x, phi, &scratch);
    if (!d.found && !have_best) {
      std::ostringstream os;
      os << "no admissible input at step " << k << " from state [" << x.dx_m << ", " << x.dv_mps
         << ", " << x.soc << "]";
      r.reason = os.str();
      r.trajectory.push_back(tp);
      r.terminal = x;
      r.fuel_g = fuel;
      return r;
    }
    Input u = d.u;
    if (fortified) {
      // This step's own choice and its simulated trajectory: the rollout's, or the greedy
      // run's (not simulated again while the tentative trajectory is that run under this phi).
      bool have_own = false;
      double own_score = kInf;
      if (d.found && options.rollout_candidates > 0) {
        own_score = RolloutChoice(model, reach, mode, k, x, *phi, d, options.rollout_candidates,
                                  options.threads, &scratch, &pool, &own);
        have_own = true;
      } else if (d.found && !(have_best && best_is_greedy_of == phi)) {
        own.Reset(k);
        own.u.push_back(d.u);
        own.fuel.push_back(d.fuel_g);
        own_score =
            d.fuel_g + GreedyTail(model, reach, mode, k + 1, d.next, *phi, &scratch, &own);
        have_own = true;
      }
      const double best_score = have_best ? best.CostFrom(k) : kInf;
      if (have_own && (!have_best || own_score < best_score)) {
        std::swap(best, own);
        have_best = std::isfinite(own_score);
        best_is_greedy_of = phi;
        on_base = false;
        u = best.u.front();
      } else if (have_best) {
        u = best.u[static_cast<std::size_t>(k - best.k0)];
        if (have_own && own_score > best_score) {
          ++r.fortify.steps_kept;
          if (on_base) ++r.fortify.steps_on_base;
        }
      }
    }
    const StepResult s = model.Step(k, x, u);  // the plant, not phi, decides what happens
    PF_CHECK(s.feasible());
    tp.u = u;
    tp.T_e_Nm = s.pt.T_e_Nm;
    tp.P_e_W = s.pt.P_e_W;
    tp.P_batt_W = s.pt.P_batt_W;
    r.trajectory.push_back(tp);
    fuel += s.fuel_g;
    x = s.next;
    if (options.progress) options.progress(k + 1, n);
  }
  TrajectoryPoint last;
  last.t_s = n * model.dt_s();
  last.v_mps = model.cycle().speed_mps.back();
  last.x = x;
  last.fuel_cum_g = fuel;
  r.trajectory.push_back(last);
  r.terminal = x;
  r.fuel_g = fuel;
  r.terminal_penalty_g = TerminalPenalty(x, model.bounds(), mode);
  r.feasible = std::isfinite(r.terminal_penalty_g);
  if (!r.feasible) r.reason = "terminal state outside the terminal set";
  return r;
}

}  // namespace powerflex
