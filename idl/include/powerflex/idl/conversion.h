#pragma once
// The layer where DDS messages (idl/powerflex.idl, generated into powerflex::msg) and the
// core types meet (DESIGN.md section 5, idl/README.md).
//
// Two kinds of functions:
//   - To*Msg / From*Msg convert. To* take trusted local data. From* expect a message that
//     passed its Validate* function; they re-check the structure they rely on and throw
//     std::invalid_argument (with the Validate* reason) if it does not hold, so a skipped
//     validation is a loud error, never undefined behaviour.
//   - Validate* check a received message before anything uses it: sizes consistent with each
//     other and within Limits, values finite and in range, job id and step known, version not
//     older than the one held. They never throw and never crash, whatever the content (NaN,
//     negative or huge counts, empty strings, mismatched sequences); the reason names the
//     field, its value and what was expected, e.g.
//     "TaskMsg.states.size(): 299, expected 3 * count = 300".
//
// Identifiers (job ids, worker ids) are 1..64 characters from [A-Za-z0-9._-], so they fit the
// IDL bounds and can be put in topic names and content-filter parameters without quoting.
//
// One header per message (job.h, reach.h, task.h, result.h, model.h, status.h, request.h, each
// implemented in the source of the same name), the topic catalogue (catalogue.h) and what
// every validation shares (limits.h); this header includes them all.

#include "powerflex/idl/catalogue.h"
#include "powerflex/idl/job.h"
#include "powerflex/idl/limits.h"
#include "powerflex/idl/model.h"
#include "powerflex/idl/reach.h"
#include "powerflex/idl/request.h"
#include "powerflex/idl/result.h"
#include "powerflex/idl/status.h"
#include "powerflex/idl/task.h"
