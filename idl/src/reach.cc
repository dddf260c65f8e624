// ReachLayerMsg: conversion and validation.
#include "powerflex/idl/conversion.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "checks.h"

namespace powerflex::idl {
namespace internal {

ValidationResult CheckReachStructure(const msg::ReachLayerMsg& m, const Limits& limits) {
  if (m.nx() < 1 || m.nv() < 1) {
    return ValidationResult::Fail("ReachLayerMsg.nx/nv: " + std::to_string(m.nx()) + " x " +
                                  std::to_string(m.nv()) + ", expected both >= 1");
  }
  const std::int64_t cells = static_cast<std::int64_t>(m.nx()) * static_cast<std::int64_t>(m.nv());
  if (cells > limits.max_cells) {
    return ValidationResult::Fail(Why("ReachLayerMsg.nx * nv", cells,
                                      "expected at most " + std::to_string(limits.max_cells)));
  }
  if (!std::isfinite(m.dx_lo_m()) || !std::isfinite(m.dv_lo_mps())) {
    return ValidationResult::Fail("ReachLayerMsg.dx_lo_m/dv_lo_mps: not finite");
  }
  if (!(std::isfinite(m.cell_dx_m()) && m.cell_dx_m() > 0.0)) {
    return ValidationResult::Fail(
        Why("ReachLayerMsg.cell_dx_m", m.cell_dx_m(), "expected finite > 0"));
  }
  if (!(std::isfinite(m.cell_dv_mps()) && m.cell_dv_mps() > 0.0)) {
    return ValidationResult::Fail(
        Why("ReachLayerMsg.cell_dv_mps", m.cell_dv_mps(), "expected finite > 0"));
  }
  if (static_cast<std::int64_t>(m.soc_lo().size()) != cells) {
    return ValidationResult::Fail(Why("ReachLayerMsg.soc_lo.size()", m.soc_lo().size(),
                                      "expected nx * nv = " + std::to_string(cells)));
  }
  if (static_cast<std::int64_t>(m.soc_hi().size()) != cells) {
    return ValidationResult::Fail(Why("ReachLayerMsg.soc_hi.size()", m.soc_hi().size(),
                                      "expected nx * nv = " + std::to_string(cells)));
  }
  std::size_t bad = 0;
  if (!AllFinite(m.soc_lo(), &bad))
    return ValidationResult::Fail(
        NotFinite("ReachLayerMsg.soc_lo", bad, static_cast<double>(m.soc_lo()[bad])));
  if (!AllFinite(m.soc_hi(), &bad))
    return ValidationResult::Fail(
        NotFinite("ReachLayerMsg.soc_hi", bad, static_cast<double>(m.soc_hi()[bad])));
  return ValidationResult::Ok();
}

}  // namespace internal

// ---------------------------------------------------------------------------------------------
// ReachLayerMsg.

msg::ReachLayerMsg ToReachLayerMsg(const std::string& job_id, const ReachableSets& reach, int k) {
  if (!IsValidId(job_id))
    throw std::invalid_argument("ToReachLayerMsg: job id " + Quoted(job_id) + " is not valid");
  if (k < 0 || k > reach.steps()) {
    throw std::invalid_argument("ToReachLayerMsg: step " + std::to_string(k) + " outside [0, " +
                                std::to_string(reach.steps()) + "]");
  }
  const ReachGrid& g = reach.grid();
  const ReachLayer& layer = reach.layer(k);
  msg::ReachLayerMsg m;
  m.job_id(job_id);
  m.step(k);
  m.nx(g.nx);
  m.nv(g.nv);
  m.dx_lo_m(g.dx_lo_m);
  m.dv_lo_mps(g.dv_lo_mps);
  m.cell_dx_m(g.cell_dx_m);
  m.cell_dv_mps(g.cell_dv_mps);
  m.soc_lo(layer.soc_lo);
  m.soc_hi(layer.soc_hi);
  return m;
}

ValidationResult ValidateReachLayerMsg(const msg::ReachLayerMsg& m, const JobContext& job,
                                       const Limits& limits, const ReachGrid* expected_grid) {
  return internal::Guarded("ReachLayerMsg", [&]() -> ValidationResult {
    if (auto r = CheckJobId("ReachLayerMsg.job_id", Str(m.job_id()), job.job_id); !r) return r;
    if (m.step() < 0 || m.step() > job.steps) {
      return ValidationResult::Fail(Why("ReachLayerMsg.step", m.step(),
                                        "expected [0, N = " + std::to_string(job.steps) + "]"));
    }
    if (auto r = internal::CheckReachStructure(m, limits); !r) return r;
    if (job.mode == Mode::kFixed && (m.nx() != 1 || m.nv() != 1)) {
      return ValidationResult::Fail("ReachLayerMsg.nx/nv: " + std::to_string(m.nx()) + " x " +
                                    std::to_string(m.nv()) + ", expected 1 x 1 in fixed mode");
    }
    if (expected_grid) {
      const ReachGrid& g = *expected_grid;
      if (m.nx() != g.nx || m.nv() != g.nv || m.dx_lo_m() != g.dx_lo_m ||
          m.dv_lo_mps() != g.dv_lo_mps || m.cell_dx_m() != g.cell_dx_m ||
          m.cell_dv_mps() != g.cell_dv_mps) {
        return ValidationResult::Fail("ReachLayerMsg grid: " + std::to_string(m.nx()) + " x " +
                                      std::to_string(m.nv()) +
                                      " cells, differs from the job's grid " +
                                      std::to_string(g.nx) + " x " + std::to_string(g.nv));
      }
    }
    return ValidationResult::Ok();
  });
}

ReachLayerStep FromReachLayerMsg(const msg::ReachLayerMsg& m) {
  Limits unlimited;
  unlimited.max_cells = std::numeric_limits<std::int32_t>::max();  // ReachGrid::cells() is an int
  if (auto r = internal::CheckReachStructure(m, unlimited); !r) {
    throw std::invalid_argument("FromReachLayerMsg: " + r.reason);
  }
  ReachLayerStep out;
  out.step = m.step();
  out.grid.nx = m.nx();
  out.grid.nv = m.nv();
  out.grid.dx_lo_m = m.dx_lo_m();
  out.grid.dv_lo_mps = m.dv_lo_mps();
  out.grid.cell_dx_m = m.cell_dx_m();
  out.grid.cell_dv_mps = m.cell_dv_mps();
  out.layer.soc_lo = m.soc_lo();
  out.layer.soc_hi = m.soc_hi();
  return out;
}

}  // namespace powerflex::idl
