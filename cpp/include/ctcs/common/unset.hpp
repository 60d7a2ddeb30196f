// Settings structs whose values live in the configuration hold none of their own: a
// default-constructed one is unset, and the constructor that uses it rejects an unset field by
// name. One marker for all of them, and one way to name a field once.
#pragma once

#include <limits>

namespace ctcs {

/// A number not set from the configuration (rejected by the constructors that validate).
inline constexpr double kUnset = std::numeric_limits<double>::quiet_NaN();
inline constexpr int kUnsetInt = std::numeric_limits<int>::min();

}  // namespace ctcs

/// {"field", obj.field}: a field and its name, written once (for the "is not set" checks).
#define CTCS_NAMED(obj, field) {#field, (obj).field}
