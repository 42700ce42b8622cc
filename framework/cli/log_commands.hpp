// `omniflow log info` and `omniflow log export`: reading MCAP recordings.
#pragma once

#include <string>

namespace omniflow::cli {

/// Prints channels, message counts, rates, duration and size. Returns the exit code:
/// 0 for a complete file, 5 for a file cut short or damaged (what was readable is shown).
int log_info(const std::string& file);

/// Writes one channel as CSV (every leaf field, sequences as their size) or, for planar and
/// 3-D poses, in the TUM trajectory format. `output` "" writes to standard output.
int log_export(const std::string& file, const std::string& channel, bool tum,
               const std::string& output);

/// Writes what is readable in `input` (a file cut short or damaged) as a complete MCAP file.
int log_repair(const std::string& input, const std::string& output);

}  // namespace omniflow::cli
