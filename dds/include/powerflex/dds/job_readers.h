#pragma once
// The readers of a job's inputs (its announcement, R(k), its models), as a worker and a
// controller both read them: taken as they arrive (Delivery::kOnArrival: under a flood of large
// samples, a reader that waits for the next poll keeps one PREALLOCATED slot resident per sample
// held; issue 16, docs/fastdds.md "Memory").

#include <memory>

#include "powerflex/dds/node.h"
#include "powerflex/idl/powerflexPubSubTypes.h"

namespace powerflex::dds {

struct JobInputReaders {
  std::unique_ptr<Reader<msg::JobSpec>> job;
  std::unique_ptr<Reader<msg::ReachLayerMsg>> reach;
  std::unique_ptr<Reader<msg::ModelMsg>> model;
};

inline JobInputReaders MakeJobInputReaders(Node& node) {
  JobInputReaders r;
  r.job = node.MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic, "",
                                                               Delivery::kOnArrival);
  r.reach = node.MakeReader<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(
      idl::kReachTopic, "", Delivery::kOnArrival);
  r.model = node.MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic, "",
                                                                   Delivery::kOnArrival);
  return r;
}

}  // namespace powerflex::dds
