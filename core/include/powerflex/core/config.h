#pragma once
// The problem configuration: vehicle parameters (paper Table A.I), bounds, terminal set,
// input grid and the options of each algorithm. Defaults are the paper's values plus the
// project defaults of DESIGN.md section 1. Every struct validates itself up front with
// IsValid(), whose message names the key, its value and the violated constraint.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace powerflex {

/// A closed interval [lo, hi].
struct Interval {
  double lo = 0.0;
  double hi = 0.0;
  bool Contains(double x) const { return x >= lo && x <= hi; }
  double Width() const { return hi - lo; }
};

/// Vehicle, powertrain and battery parameters (paper Table A.I).
struct VehicleParams {
  double mass_kg = 1350.0;                 ///< m, (0, inf)
  double wheel_radius_m = 0.28;            ///< r, (0, inf)
  double ring_radius_m = 0.078;            ///< r_r, (0, inf)
  double sun_radius_m = 0.030;             ///< r_s, (0, inf)
  double rolling_coeff = 0.007;            ///< mu_R, [0, 1)
  double air_density_kg_m3 = 1.225;        ///< rho, [0, inf)
  double drag_coeff = 0.3;                 ///< C_d, [0, inf)
  double frontal_area_m2 = 2.2;            ///< A_f, [0, inf)
  double final_drive_ratio = 3.9;          ///< k_c, (0, inf)
  double generator_eff = 0.9;              ///< mu_g, (0, 1]
  double motor_eff = 0.9;                  ///< mu_m, (0, 1]
  double battery_voltage_V = 202.0;        ///< V_batt, (0, inf)
  double battery_capacity_As = 23400.0;    ///< Q_batt, (0, inf)
  double battery_resistance_ohm = 0.45;    ///< R_batt, (0, inf)
  double gravity_m_s2 = 9.81;              ///< g, (0, inf)

  /// Largest battery power for which Eq. (10) is real: V^2 / (4 R), in W.
  double MaxBatteryPower_W() const {
    return battery_voltage_V * battery_voltage_V / (4.0 * battery_resistance_ohm);
  }
  bool IsValid(std::string* error) const;
};

/// State box, input box, terminal set and terminal penalty (Eqs. (34)-(35), Table A.I).
struct ProblemBounds {
  Interval dx_m{-3.5, 3.5};          ///< state box of dx
  Interval dv_mps{-2.5, 2.5};        ///< state box of dv
  Interval soc{0.50, 0.70};          ///< state box of SoC, within [0, 1]
  Interval dT_Nm{-150.0, 150.0};     ///< input box of dT_d (wheel torque deviation)
  Interval w_e_rad_s{0.0, 450.0};    ///< input box of the engine speed; lo must be 0 (engine off)

  Interval terminal_dx_m{-2.0, 2.0};     ///< R(N), inside the state box
  Interval terminal_dv_mps{-1.5, 1.5};
  Interval terminal_soc{0.53, 0.67};
  Interval zero_cost_dx_m{-0.5, 0.5};    ///< zero-cost box, inside the terminal set
  Interval zero_cost_dv_mps{-0.5, 0.5};
  Interval zero_cost_soc{0.59, 0.63};
  double penalty_ceiling_g = 100.0;      ///< gamma of Eq. (35), (0, inf)
  /// The value of charge left at the end, g per unit SoC, >= 0: psi (Eq. (34)) gains
  /// final_soc_value * (terminal_soc.hi - SoC_N), so that J = fuel + psi is Fuel_comp
  /// (Eq. (37)) plus the paper's psi plus a constant. Not a config key: VehicleModel sets it
  /// to kappa when fuel_comp.in_objective is set, else 0 (the paper's psi).
  double final_soc_value_g_per_unit_soc = 0.0;

  /// Project choice: the actual speed v + dv may not become negative (a car does not
  /// reverse at a red light to save fuel). It narrows the dv box to [-v(k), ...] at step k.
  bool forbid_reverse = true;

  bool IsValid(std::string* error) const;
};

/// The input grid searched by the Bellman targets, DP and the controller.
struct InputGridOptions {
  double w_e_step_rad_s = 10.0;  ///< engine speed grid step, (0, w_e range]
  double dT_step_Nm = 10.0;      ///< torque deviation grid step, (0, dT range]
  bool IsValid(std::string* error) const;
};

/// How the engine map is adapted to the optimal-torque line (see data/PROVENANCE.md).
struct EngineOptions {
  /// ADVISOR-style scale: torque axis and fuel rate both times this factor (BSFC kept).
  /// 0 means automatic: the smallest factor that puts Eq. (13) under the scaled full-load
  /// curve over the map's speed range (about 1.10 for the Prius I map). Else in [0.5, 3].
  double torque_scale = 0.0;
  bool IsValid(std::string* error) const;
};

/// Reachable-set grid over (dx, dv): cells of this size; the SoC bounds are per cell.
struct ReachOptions {
  double cell_dx_m = 0.05;    ///< (0, 1]
  double cell_dv_mps = 0.05;  ///< (0, 1]
  bool IsValid(std::string* error) const;
};

/// Exact grid dynamic programming.
struct DpOptions {
  /// SoC grid step of the 3-D DP (flexible demand), (0, 0.05]. With the greedy closed loop,
  /// halving it moved the 60 s flexible optimum by up to 0.6 %; with rollout_candidates = 8
  /// it leaves the run unchanged on 16 of 18 suite windows (docs/results.md, grid study).
  double soc_step = 0.0005;
  /// SoC grid step of the 1-D DP (fixed demand), (0, 0.05]. Finer than the 3-D step: whole
  /// cycles need it (UDDS: 185.9 g at 5e-4, 173.15 g from 1e-4 down; docs/results.md).
  double fixed_soc_step = 0.0001;
  /// The DP's closed loop by rollout over this many best candidates (ClosedLoopOptions in
  /// controller.h) instead of the greedy decision on the interpolated tables; 0 = greedy.
  /// [0, 4096].
  int rollout_candidates = 0;
  double dx_step_m = 0.25;       ///< 3-D DP only, (0, 2]
  /// 3-D DP only, (0, 2]. The axis the flexible optimum is most sensitive to (grid study in
  /// docs/results.md: UDDS 190-250 s, J = 44.77 / 43.61 / 43.45 g at 0.25 / 0.125 / 0.0625).
  double dv_step_mps = 0.0625;
  bool IsValid(std::string* error) const;
};

/// Approximate dynamic programming (Algorithm 1) and its networks.
struct AdpOptions {
  int samples_per_step = 1000;              ///< h, [10, 1000000]
  std::vector<int> hidden_layers{8, 8};     ///< tanh hidden layer widths, each [1, 256], 1..4 layers
  int max_iterations = 200;                 ///< IterMax of Algorithm 1, [1, 100000]
  double param_change_tol = 1e-6;           ///< alpha of Algorithm 1 (RMS parameter change), (0, 1)
  /// Stall rule of the fit (LmTrainerOptions::stall_rmse_tol): stop when the training RMSE
  /// fell by at most this over stall_window LM steps. g (the fitted quantity's units: log
  /// units if target_log_scale_g > 0), [0, 1000]; 0 disables it.
  double stall_rmse_tol_g = 0.0;
  int stall_window = 10;                    ///< window of the stall rule, LM steps, [1, 100000]
  bool warm_start = true;                   ///< start phi_k from phi_{k+1}
  double holdout_fraction = 0.1;            ///< share of samples kept for the held-out error, [0, 0.5]
  bool refine_w_e = false;                  ///< golden-section refinement of the best w_e
  /// phi_k(X) = max(0, net(X)). Every stage cost and psi are >= 0, so V* >= 0; without the
  /// clamp the min over ~1000 candidates picks the networks' negative ripples on the zero-cost
  /// plateau and the bias compounds backward (measured: a third of the targets < 0, down to
  /// -11 g on UDDS 0-60 s).
  bool clamp_nonnegative = true;
  /// > 0: the networks fit z = log(1 + V / scale) and phi = scale * (exp(z) - 1), which
  /// compresses the terminal penalty's steep walls (up to gamma) so the interior, where the
  /// decisions are made, is fitted finely. 0: fit V itself. g, [0, 1000].
  double target_log_scale_g = 0.0;
  std::uint64_t seed = 1;                   ///< seeds samples and initial weights
  /// Algorithm 2 by rollout over this many best candidates (ClosedLoopOptions in
  /// controller.h); 0 = the paper's greedy decision. [0, 4096].
  int rollout_candidates = 0;
  /// Flexible demand only: `powerflex solve` also trains the fixed-demand models (same seed
  /// and config) and runs their controller first; its run (dT_d = 0, a feasible run of the
  /// flexible problem) is the base trajectory of the fortified rollout
  /// (ClosedLoopOptions::base_inputs), so that the flexible run never scores worse than it.
  bool fortify_with_fixed_demand = false;
  /// Sampling along the controller's own trajectory (a project option; the paper draws
  /// uniformly in R(k), which is focus_passes = 0). After the uniform training pass, run the
  /// controller (ClosedLoopOptionsFrom this config) from x0 with the models, and train all
  /// steps again with focus_fraction of each step's h samples drawn uniformly in R(k)
  /// intersected with a window of these half-widths around the run's state X_k (the rest
  /// uniformly in R(k) as before); repeat focus_passes times. [0, 8].
  int focus_passes = 0;
  double focus_fraction = 0.5;            ///< [0, 1]
  double focus_half_width_dx_m = 1.0;     ///< (0, inf)
  double focus_half_width_dv_mps = 0.5;   ///< (0, inf)
  double focus_half_width_soc = 0.02;     ///< (0, inf)
  /// Ensembles (a project option; the paper fits one network, ensemble_size = 1): phi_k is the
  /// mean of K networks of hidden_layers, each fitted by Algorithm 1 to the same targets from
  /// its own initialisation (seeded by (seed, k, member)) or, warm-started, from its own
  /// member of phi_{k+1}. The mean is stored as one network of widths K * hidden_layers with
  /// block-diagonal weights (EnsembleHiddenLayers), so models, files and messages keep their
  /// form. [1, 16]; K * every width <= 256.
  int ensemble_size = 1;
  /// Exact tail (a project option; the paper trains a network for every step, which is
  /// exact_tail_steps = 0): phi_k for the last min(exact_tail_steps, N) steps is the exact
  /// DP value V_k (SolveDp on the dp grid, from step N - M on), and Algorithm 1 trains
  /// networks for the steps before it only, with the targets of step N - M - 1 taken through
  /// V_{N-M}. Near the terminal set R(k) has its steepest walls, where the networks fit worst
  /// (docs/results.md, "The exact tail"); R(k) there is small, so its DP is quick (its
  /// tables take the whole grid: about 7.5 MB per step at the default flexible grid).
  /// [0, 100000].
  int exact_tail_steps = 0;
  /// The fit's arithmetic (LmTrainerOptions::fit_kernel): true, the fit kernel (vectorised
  /// forward passes and Jacobian with FastTanh, fit_kernel.h); false, the reference evaluation
  /// by Mlp with glibc tanh. They differ by rounding only, and both give the same bits with
  /// any thread count and on SSE2 and AVX2 alike; the kernel is about 1.7x faster
  /// (docs/performance.md). The suite of docs/results.md is measured with the kernel.
  bool fit_kernel = true;
  bool IsValid(std::string* error) const;
};

/// The hidden widths of the stored network: ensemble_size * each of hidden_layers.
std::vector<int> EnsembleHiddenLayers(const AdpOptions& adp);

/// Fuel compensation, Eq. (37).
struct FuelCompOptions {
  /// kappa in g per unit SoC (0.01 SoC = 1 %). Unset: fitted (see FitKappa).
  std::optional<double> kappa_g_per_unit_soc;
  /// The objective is Fuel_comp, not fuel: psi values the final SoC at kappa
  /// (ProblemBounds::final_soc_value_g_per_unit_soc), in DP, ADP and the controller alike.
  /// Needs kappa: the config's, or fitted first by `powerflex solve`, the suite and the
  /// coordinator. false: the paper's objective, fuel + psi with a zero-cost SoC band.
  bool in_objective = false;
  bool IsValid(std::string* error) const;
};

/// Everything that defines a job besides the drive cycle.
struct ProblemConfig {
  VehicleParams vehicle;
  ProblemBounds bounds;
  InputGridOptions input_grid;
  EngineOptions engine;
  ReachOptions reach;
  DpOptions dp;
  AdpOptions adp;
  FuelCompOptions fuel_comp;
  double time_step_s = 1.0;                          ///< dt, (0, 10]
  std::array<double, 3> initial_state{0.0, 0.0, 0.60};  ///< [dx, dv, SoC], inside the state box

  /// Validates every part; the message names the key as written in the config file
  /// (e.g. "vehicle.mass_kg = -1: must be > 0").
  bool IsValid(std::string* error) const;
};

}  // namespace powerflex
