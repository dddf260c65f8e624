#pragma once
// The checks every message's validation shares (internal to idl/src): reasons that name the
// field, its value and what was expected, and Guarded, which keeps any exception of a
// validation from escaping (a received message is never a crash).

#include <cmath>
#include <exception>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "powerflex/idl/conversion.h"

namespace powerflex::idl::internal {


// Builds a reason: Why("TaskMsg.count", m.count(), "must be in [1, 100000]").
template <typename T>
inline std::string Why(const char* field, const T& value, const std::string& expected) {
  std::ostringstream os;
  os.precision(17);
  os << field << ": " << value << ", " << expected;
  return os.str();
}

inline std::string Quoted(const std::string& s) {
  // Received strings may hold anything; show at most 80 printable characters.
  std::string out = "'";
  for (std::size_t i = 0; i < s.size() && i < 80; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (s.size() > 80) out += "...";
  return out + "'";
}

template <std::size_t N>
inline std::string Str(const eprosima::fastrtps::fixed_string<N>& s) {
  return s.to_string();
}

inline bool AllFinite(const std::vector<double>& v, std::size_t* bad) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      *bad = i;
      return false;
    }
  }
  return true;
}

inline bool AllFinite(const std::vector<float>& v, std::size_t* bad) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      *bad = i;
      return false;
    }
  }
  return true;
}

// "<msg>.<field>[i] = value: not finite".
inline std::string NotFinite(const char* field, std::size_t index, double value) {
  std::ostringstream os;
  os.precision(17);
  os << field << "[" << index << "] = " << value << ", expected a finite value";
  return os.str();
}

inline ValidationResult CheckJobId(const char* field, const std::string& got,
                            const std::string& expected) {
  if (got != expected) {
    return ValidationResult::Fail(std::string(field) + ": " + Quoted(got) +
                                  ", expected the known job " + Quoted(expected));
  }
  return ValidationResult::Ok();
}

inline ValidationResult CheckId(const char* field, const std::string& id) {
  if (!IsValidId(id)) {
    return ValidationResult::Fail(std::string(field) + ": " + Quoted(id) +
                                  ", expected 1..64 characters from [A-Za-z0-9._-]");
  }
  return ValidationResult::Ok();
}

inline bool FitReal(double x) { return !std::isinf(x); }  // NaN = "not available"
inline bool FitRmse(double x) { return std::isnan(x) || (std::isfinite(x) && x >= 0.0); }

// The fit summary's fields of a ModelMsg or a fit ResultMsg (the same names in both), written
// and read.
template <class Msg>
inline void SetFitFields(const FitSummary& fit, Msg* m) {
  m->fit_iterations(fit.iterations);
  m->fit_termination(ToString(fit.termination));
  m->fit_train_rmse(fit.train_rmse);
  m->fit_holdout_rmse(fit.holdout_rmse);
  m->fit_effective_params(fit.effective_params);
  m->fit_alpha(fit.alpha);
  m->fit_beta(fit.beta);
}
// False if the termination is unknown (the other fields are read anyway).
template <class Msg>
inline bool GetFitFields(const Msg& m, FitSummary* fit) {
  fit->iterations = m.fit_iterations();
  fit->train_rmse = m.fit_train_rmse();
  fit->holdout_rmse = m.fit_holdout_rmse();
  fit->effective_params = m.fit_effective_params();
  fit->alpha = m.fit_alpha();
  fit->beta = m.fit_beta();
  return TerminationFromString(Str(m.fit_termination()), &fit->termination);
}

// The fit summary a ModelMsg or a fit ResultMsg carries ("<msg>.fit_iterations", ...).
inline ValidationResult CheckFitFields(const std::string& msg, std::int64_t iterations,
                                       const std::string& termination, double train_rmse,
                                       double holdout_rmse, double effective_params,
                                       double alpha, double beta) {
  if (iterations < 0) {
    return ValidationResult::Fail(Why((msg + ".fit_iterations").c_str(), iterations, "expected >= 0"));
  }
  FitSummary::Termination parsed{};
  if (!TerminationFromString(termination, &parsed)) {
    return ValidationResult::Fail(msg + ".fit_termination: " + Quoted(termination) +
                                  ", expected param_change, max_iterations, mu_limit, gradient or rmse_stall");
  }
  if (!FitRmse(train_rmse)) {
    return ValidationResult::Fail(
        Why((msg + ".fit_train_rmse").c_str(), train_rmse, "expected NaN or finite >= 0"));
  }
  if (!FitRmse(holdout_rmse)) {
    return ValidationResult::Fail(
        Why((msg + ".fit_holdout_rmse").c_str(), holdout_rmse, "expected NaN or finite >= 0"));
  }
  if (!FitReal(effective_params) || !FitReal(alpha) || !FitReal(beta)) {
    return ValidationResult::Fail(msg + ".fit_effective_params/fit_alpha/fit_beta: infinite, "
                                        "expected finite or NaN");
  }
  return ValidationResult::Ok();
}

// Runs a validation so that nothing escapes: a received message is never a crash, also when
// an allocation for a reason string fails.
template <typename F>
inline ValidationResult Guarded(const char* what, F&& f) {
  try {
    return f();
  } catch (const std::exception& e) {
    return ValidationResult::Fail(std::string(what) + ": exception while validating: " + e.what());
  } catch (...) {
    return ValidationResult::Fail(std::string(what) + ": unknown exception while validating");
  }
}


}  // namespace powerflex::idl::internal

namespace powerflex::idl {
using internal::CheckId;
using internal::CheckJobId;
using internal::NotFinite;
using internal::Quoted;
using internal::Str;
using internal::Why;
}  // namespace powerflex::idl
