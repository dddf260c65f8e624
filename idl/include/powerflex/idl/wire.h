#pragma once
// The TopicDataType every powerflex participant registers for a message type.

namespace powerflex::idl {

/// For now the generated XxxPubSubType itself.
template <class P>
using WireType = P;

}  // namespace powerflex::idl
