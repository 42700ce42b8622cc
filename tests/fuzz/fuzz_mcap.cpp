// Fuzz target: the MCAP reader (`omniflow log`, replay). Any bytes must give what is readable
// and a list of problems, or a clear "not an MCAP file", never a crash or a huge allocation.
#include <cstdint>
#include <stdexcept>

#include "omniflow/mcap.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const auto contents = omniflow::mcap::read_bytes({data, size}, "fuzzed.mcap");
    // What the reader promises: complete means nothing to report, and data is never marked
    // as lost (whole_until_ns) without a problem or a gap saying so.
    if (contents.complete && !contents.problems.empty()) __builtin_trap();
    if (contents.whole_until_ns != UINT64_MAX && contents.problems.empty() && contents.gaps.empty())
      __builtin_trap();
  } catch (const std::runtime_error&) {
    // "not an MCAP file": the documented way out.
  }
  return 0;
}
