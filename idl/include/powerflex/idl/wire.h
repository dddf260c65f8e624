#pragma once
// The TopicDataType every powerflex participant registers for a message type (dds::Node) and
// that decodes a payload stored as CDR bytes (the service's request.cdr, the fuzz targets).
//
// Why not the generated XxxPubSubType itself: its deserialize() catches only
// eprosima::fastcdr::exception::NotEnoughMemoryException (a truncated payload), but Fast CDR
// 1.0 also throws BadParamException for a payload whose 4-byte encapsulation header is not
// plain CDR (first byte not 0, or a kind other than CDR_BE/CDR_LE/PL_CDR_BE/PL_CDR_LE, e.g.
// the XCDR2 0x0007 of another implementation) and for a boolean octet other than 0 or 1
// (ModelMsg.clamp_nonnegative). Fast DDS 2.9.1 does not catch it either: it escapes
// DataReader::take_next_sample and a worker aborted on one such ModelMsg (found with the
// message fuzz targets; tests/fuzz/regressions/README.md). WireType<P> is P with a
// deserialize() that turns any Fast CDR exception into false, which Fast DDS treats as a
// sample not delivered (DataReaderImpl skips it; compute_key_for_change ignores the answer
// and keys the sample by whatever was decoded).
//
// Use WireType<msg::XxxPubSubType> wherever bytes from outside are decoded; dds::Node
// registers it for every topic.

#include <fastcdr/exceptions/Exception.h>
#include <fastdds/rtps/common/SerializedPayload.h>

namespace powerflex::idl {

template <class P>
class WireType : public P {
 public:
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override {
    bool ok = false;
    try {
      ok = P::deserialize(payload, data);
    } catch (const eprosima::fastcdr::exception::Exception&) {
      ok = false;
    }
    // A refused payload may have left a large sequence in the sample: Fast CDR checks a
    // declared length against the bytes left, not against length * sizeof(element), so a
    // 16 MiB payload can make it resize a sequence<double> to 128 MiB before it refuses. The
    // caller's sample (reused across take()s) is reset so that none of it stays allocated.
    if (!ok && data != nullptr) {
      *static_cast<typename P::type*>(data) = typename P::type();
    }
    return ok;
  }
};

}  // namespace powerflex::idl
