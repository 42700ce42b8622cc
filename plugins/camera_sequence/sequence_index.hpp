// Recorded image sequences on disk: TUM RGB-D, EuRoC and KITTI odometry layouts, with the
// ground truth each has. Reading the index is cheap and happens in configure(); images are
// read later, ahead of the graph, by the node's reader thread.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace omniflow::sequence {

enum class SequenceFormat { kTum, kEuroc, kKitti };

/// A pose of the camera (optical frame) in the sequence's world frame.
struct CameraPose {
  std::array<double, 3> position_m{};
  std::array<double, 4> orientation_wxyz{1.0, 0.0, 0.0, 0.0};
};

struct SequenceFrame {
  std::int64_t timestamp_ns = 0;  ///< The sequence's own clock.
  std::filesystem::path image;
  std::string index_location;  ///< "file:line" of the index entry, for errors about this frame.
  std::optional<CameraPose> ground_truth;
};

struct Sequence {
  SequenceFormat format = SequenceFormat::kTum;
  std::filesystem::path root;
  std::vector<SequenceFrame> frames;  ///< In time order.
  std::string ground_truth_source;    ///< The file, or empty when the sequence has none.
};

/// "auto", "tum", "euroc" or "kitti".
std::optional<SequenceFormat> parse_format(const std::string& name);
const char* to_string(SequenceFormat format);

/// The layout found in `root`: rgb.txt (TUM), mav0/cam0/data.csv (EuRoC), times.txt (KITTI).
/// Throws std::runtime_error listing what was looked for when none is there.
SequenceFormat detect_format(const std::filesystem::path& root);

/// Reads the index and the ground truth. TUM ground truth (groundtruth.txt, 100 Hz) is
/// interpolated to each image time (position linearly, orientation by slerp) between the two
/// samples around it when they are at most `ground_truth_tolerance_s` from it, as TUM's own
/// associate.py pairs by that tolerance; a frame with no such pair has none. KITTI poses.txt has
/// one pose per frame. Throws std::runtime_error naming the file, line and cause for a bad line,
/// a missing image folder, non-increasing timestamps or a pose count that differs from the frame
/// count. Image files themselves are checked when read.
Sequence open_sequence(const std::filesystem::path& root, SequenceFormat format,
                       double ground_truth_tolerance_s = 0.02);

/// Parses a decimal number of seconds ("1305031102.175304") into integer nanoseconds without
/// going through floating point, so timestamps are exact and the same on every machine.
std::optional<std::int64_t> parse_seconds_ns(const std::string& text);

}  // namespace omniflow::sequence
