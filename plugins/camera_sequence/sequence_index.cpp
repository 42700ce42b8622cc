#include "sequence_index.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

namespace omniflow::sequence {
namespace fs = std::filesystem;
namespace {

[[noreturn]] void fail(const fs::path& file, int line, const std::string& cause) {
  if (line > 0) throw std::runtime_error(fmt::format("{}:{}: {}", file.string(), line, cause));
  throw std::runtime_error(fmt::format("{}: {}", file.string(), cause));
}

/// Lines of a text index, numbered from 1; '#' comments and blank lines are skipped.
struct IndexLine {
  int number;
  std::string text;
};

std::vector<IndexLine> read_lines(const fs::path& file) {
  std::error_code error;
  if (fs::is_directory(file, error)) fail(file, 0, "is a directory, not an index file");
  std::ifstream in(file);
  if (!in)
    fail(file, 0, fs::exists(file, error) ? "cannot read it (permission denied?)" : "no such file");
  std::vector<IndexLine> lines;
  std::string text;
  for (int number = 1; std::getline(in, text); ++number) {
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const auto first = text.find_first_not_of(" \t");
    if (first == std::string::npos || text[first] == '#') continue;
    lines.push_back({number, text});
  }
  return lines;
}

std::vector<std::string> split(const std::string& text, char separator) {
  std::vector<std::string> fields;
  if (separator == ' ') {
    std::istringstream in(text);
    for (std::string field; in >> field;)
      fields.push_back(field);
    return fields;
  }
  std::string field;
  std::istringstream in(text);
  while (std::getline(in, field, separator)) {
    const auto a = field.find_first_not_of(" \t");
    const auto b = field.find_last_not_of(" \t");
    fields.push_back(a == std::string::npos ? "" : field.substr(a, b - a + 1));
  }
  return fields;
}

double parse_double(const fs::path& file, int line, const std::string& text, const char* what) {
  double value = 0.0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (error != std::errc() || end != text.data() + text.size() || !std::isfinite(value)) {
    fail(file, line, fmt::format("{} '{}' is not a number", what, text));
  }
  return value;
}

std::int64_t parse_time(const fs::path& file, int line, const std::string& text) {
  const auto ns = parse_seconds_ns(text);
  if (!ns) fail(file, line, fmt::format("timestamp '{}' is not a number of seconds", text));
  return *ns;
}

void check_increasing(const fs::path& file, const std::vector<SequenceFrame>& frames, int line) {
  if (frames.size() >= 2 && frames.back().timestamp_ns <= frames[frames.size() - 2].timestamp_ns) {
    fail(file, line, "timestamps must increase from line to line");
  }
}

CameraPose normalised(CameraPose pose, const fs::path& file, int line) {
  auto& q = pose.orientation_wxyz;
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (std::abs(norm - 1.0) > 1e-3) {
    fail(file, line, fmt::format("the quaternion has norm {:.6f}, not 1", norm));
  }
  for (double& c : q)
    c /= norm;
  return pose;
}

CameraPose interpolate(const CameraPose& a, const CameraPose& b, double s) {
  CameraPose out;
  for (int i = 0; i < 3; ++i)
    out.position_m[i] = a.position_m[i] + s * (b.position_m[i] - a.position_m[i]);
  auto qa = a.orientation_wxyz;
  auto qb = b.orientation_wxyz;
  double dot = qa[0] * qb[0] + qa[1] * qb[1] + qa[2] * qb[2] + qa[3] * qb[3];
  if (dot < 0.0) {
    for (double& c : qb)
      c = -c;
    dot = -dot;
  }
  double wa = 1.0 - s, wb = s;
  if (dot < 0.9995) {
    const double angle = std::acos(std::min(dot, 1.0));
    wa = std::sin((1.0 - s) * angle) / std::sin(angle);
    wb = std::sin(s * angle) / std::sin(angle);
  }
  double norm = 0.0;
  for (int i = 0; i < 4; ++i) {
    out.orientation_wxyz[i] = wa * qa[i] + wb * qb[i];
    norm += out.orientation_wxyz[i] * out.orientation_wxyz[i];
  }
  for (double& c : out.orientation_wxyz)
    c /= std::sqrt(norm);
  return out;
}

Sequence open_tum(const fs::path& root, double tolerance_s) {
  Sequence sequence{SequenceFormat::kTum, root, {}, {}};
  const fs::path index = root / "rgb.txt";
  for (const auto& [number, text] : read_lines(index)) {
    const auto fields = split(text, ' ');
    if (fields.size() != 2) {
      fail(index, number,
           fmt::format("expected 'timestamp filename', got {} fields", fields.size()));
    }
    sequence.frames.push_back({parse_time(index, number, fields[0]), root / fields[1],
                               fmt::format("{}:{}", index.string(), number), std::nullopt});
    check_increasing(index, sequence.frames, number);
  }
  const fs::path truth = root / "groundtruth.txt";
  std::error_code error;
  if (!fs::exists(truth, error)) return sequence;
  sequence.ground_truth_source = truth.string();
  std::vector<std::pair<std::int64_t, CameraPose>> samples;
  for (const auto& [number, text] : read_lines(truth)) {
    const auto fields = split(text, ' ');
    if (fields.size() != 8) {
      fail(truth, number,
           fmt::format("expected 'timestamp tx ty tz qx qy qz qw', got {} fields", fields.size()));
    }
    CameraPose pose;
    for (int i = 0; i < 3; ++i)
      pose.position_m[i] = parse_double(truth, number, fields[1 + i], "position");
    // TUM writes qx qy qz qw; we keep w first.
    pose.orientation_wxyz = {parse_double(truth, number, fields[7], "quaternion"),
                             parse_double(truth, number, fields[4], "quaternion"),
                             parse_double(truth, number, fields[5], "quaternion"),
                             parse_double(truth, number, fields[6], "quaternion")};
    samples.emplace_back(parse_time(truth, number, fields[0]), normalised(pose, truth, number));
    if (samples.size() >= 2 && samples.back().first <= samples[samples.size() - 2].first) {
      fail(truth, number, "timestamps must increase from line to line");
    }
  }
  const auto tolerance_ns = static_cast<std::int64_t>(std::llround(tolerance_s * 1e9));
  for (SequenceFrame& frame : sequence.frames) {
    const auto after =
        std::lower_bound(samples.begin(), samples.end(), frame.timestamp_ns,
                         [](const auto& sample, std::int64_t t) { return sample.first < t; });
    if (after == samples.end() || after == samples.begin()) {
      if (after != samples.end() && after->first == frame.timestamp_ns)
        frame.ground_truth = after->second;
      continue;
    }
    const auto before = after - 1;
    if (frame.timestamp_ns - before->first > tolerance_ns ||
        after->first - frame.timestamp_ns > tolerance_ns)
      continue;
    const double s = static_cast<double>(frame.timestamp_ns - before->first) /
                     static_cast<double>(after->first - before->first);
    frame.ground_truth = interpolate(before->second, after->second, s);
  }
  return sequence;
}

Sequence open_euroc(const fs::path& root) {
  Sequence sequence{SequenceFormat::kEuroc, root, {}, {}};
  const fs::path index = root / "mav0" / "cam0" / "data.csv";
  for (const auto& [number, text] : read_lines(index)) {
    const auto fields = split(text, ',');
    if (fields.size() != 2) {
      fail(index, number,
           fmt::format("expected 'timestamp [ns],filename', got {} fields", fields.size()));
    }
    std::int64_t ns = 0;
    const auto [end, error] =
        std::from_chars(fields[0].data(), fields[0].data() + fields[0].size(), ns);
    if (error != std::errc() || end != fields[0].data() + fields[0].size() || ns < 0) {
      fail(index, number,
           fmt::format("timestamp '{}' is not a whole number of nanoseconds", fields[0]));
    }
    sequence.frames.push_back({ns, root / "mav0" / "cam0" / "data" / fields[1],
                               fmt::format("{}:{}", index.string(), number), std::nullopt});
    check_increasing(index, sequence.frames, number);
  }
  return sequence;
}

Sequence open_kitti(const fs::path& root) {
  Sequence sequence{SequenceFormat::kKitti, root, {}, {}};
  const fs::path index = root / "times.txt";
  std::error_code error;
  fs::path images = root / "image_0";
  if (!fs::is_directory(images, error)) images = root / "image_l";
  if (!fs::is_directory(images, error)) {
    fail(root, 0,
         "a KITTI sequence has its left images in image_0/ (or image_l/); neither is there");
  }
  for (const auto& [number, text] : read_lines(index)) {
    const auto fields = split(text, ' ');
    if (fields.size() != 1)
      fail(index, number,
           fmt::format("expected one time in seconds, got {} fields", fields.size()));
    const std::size_t k = sequence.frames.size();
    sequence.frames.push_back({parse_time(index, number, fields[0]),
                               images / fmt::format("{:06d}.png", k),
                               fmt::format("{}:{}", index.string(), number), std::nullopt});
    check_increasing(index, sequence.frames, number);
  }
  const fs::path truth = root / "poses.txt";
  if (!fs::exists(truth, error)) return sequence;
  sequence.ground_truth_source = truth.string();
  const auto lines = read_lines(truth);
  if (lines.size() != sequence.frames.size()) {
    fail(truth, 0,
         fmt::format("has {} poses for {} frames in {}", lines.size(), sequence.frames.size(),
                     index.string()));
  }
  for (std::size_t k = 0; k < lines.size(); ++k) {
    const auto fields = split(lines[k].text, ' ');
    if (fields.size() != 12) {
      fail(truth, lines[k].number,
           fmt::format("expected the 12 numbers of a 3x4 pose, got {}", fields.size()));
    }
    double m[12];
    for (int i = 0; i < 12; ++i)
      m[i] =
          parse_double(truth, lines[k].number, fields[static_cast<std::size_t>(i)], "pose entry");
    // Rotation matrix (rows 0-2, columns 0-2) to a quaternion (Shepperd's method).
    const double r00 = m[0], r01 = m[1], r02 = m[2], r10 = m[4], r11 = m[5], r12 = m[6], r20 = m[8],
                 r21 = m[9], r22 = m[10];
    CameraPose pose;
    pose.position_m = {m[3], m[7], m[11]};
    const double trace = r00 + r11 + r22;
    double w, x, y, z;
    if (trace > 0.0) {
      const double s = 2.0 * std::sqrt(1.0 + trace);
      w = 0.25 * s, x = (r21 - r12) / s, y = (r02 - r20) / s, z = (r10 - r01) / s;
    } else if (r00 > r11 && r00 > r22) {
      const double s = 2.0 * std::sqrt(1.0 + r00 - r11 - r22);
      w = (r21 - r12) / s, x = 0.25 * s, y = (r01 + r10) / s, z = (r02 + r20) / s;
    } else if (r11 > r22) {
      const double s = 2.0 * std::sqrt(1.0 + r11 - r00 - r22);
      w = (r02 - r20) / s, x = (r01 + r10) / s, y = 0.25 * s, z = (r12 + r21) / s;
    } else {
      const double s = 2.0 * std::sqrt(1.0 + r22 - r00 - r11);
      w = (r10 - r01) / s, x = (r02 + r20) / s, y = (r12 + r21) / s, z = 0.25 * s;
    }
    pose.orientation_wxyz = {w, x, y, z};
    sequence.frames[k].ground_truth = normalised(pose, truth, lines[k].number);
  }
  return sequence;
}

}  // namespace

std::optional<std::int64_t> parse_seconds_ns(const std::string& text) {
  // Digits and the position of the decimal point, moved by the exponent (KITTI writes
  // "1.044989e-01"), then read as whole seconds and nine fractional digits.
  const auto exponent_at = text.find_first_of("eE");
  const std::string mantissa = text.substr(0, exponent_at);
  int exponent = 0;
  if (exponent_at != std::string::npos) {
    std::string power = text.substr(exponent_at + 1);
    if (!power.empty() && power[0] == '+') power.erase(0, 1);
    const auto [end, error] = std::from_chars(power.data(), power.data() + power.size(), exponent);
    if (power.empty() || error != std::errc() || end != power.data() + power.size() ||
        std::abs(exponent) > 30) {
      return std::nullopt;
    }
  }
  const auto dot = mantissa.find('.');
  std::string digits = mantissa.substr(0, dot);
  int point = static_cast<int>(digits.size());
  if (dot != std::string::npos) digits += mantissa.substr(dot + 1);
  if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos)
    return std::nullopt;
  point += exponent;
  if (point < 0) {
    digits.insert(0, static_cast<std::size_t>(-point), '0');
    point = 0;
  }
  if (point > static_cast<int>(digits.size()))
    digits.append(static_cast<std::size_t>(point) - digits.size(), '0');
  const std::string whole = digits.substr(0, static_cast<std::size_t>(point));
  std::string fraction = digits.substr(static_cast<std::size_t>(point));
  fraction.resize(9, '0');  // beyond a nanosecond: truncated (the formats have at most 9 digits)
  std::int64_t seconds = 0, nanoseconds = 0;
  if (!whole.empty()) {
    const auto [end, error] = std::from_chars(whole.data(), whole.data() + whole.size(), seconds);
    if (error != std::errc() || seconds > 9'000'000'000LL) return std::nullopt;
  }
  std::from_chars(fraction.data(), fraction.data() + 9, nanoseconds);
  return seconds * 1'000'000'000LL + nanoseconds;
}

std::optional<SequenceFormat> parse_format(const std::string& name) {
  if (name == "tum") return SequenceFormat::kTum;
  if (name == "euroc") return SequenceFormat::kEuroc;
  if (name == "kitti") return SequenceFormat::kKitti;
  return std::nullopt;
}

const char* to_string(SequenceFormat format) {
  switch (format) {
    case SequenceFormat::kTum:
      return "tum";
    case SequenceFormat::kEuroc:
      return "euroc";
    case SequenceFormat::kKitti:
      return "kitti";
  }
  return "?";
}

SequenceFormat detect_format(const fs::path& root) {
  std::error_code error;
  if (!fs::is_directory(root, error)) {
    fail(
        root, 0,
        fs::exists(root, error) ? "is not a directory (a sequence is a folder)" : "no such folder");
  }
  if (fs::exists(root / "rgb.txt", error)) return SequenceFormat::kTum;
  if (fs::exists(root / "mav0" / "cam0" / "data.csv", error)) return SequenceFormat::kEuroc;
  if (fs::exists(root / "times.txt", error)) return SequenceFormat::kKitti;
  fail(root, 0,
       "not a sequence: no rgb.txt (TUM), mav0/cam0/data.csv (EuRoC) or times.txt (KITTI)");
}

Sequence open_sequence(const fs::path& root, SequenceFormat format, double tolerance_s) {
  Sequence sequence;
  switch (format) {
    case SequenceFormat::kTum:
      sequence = open_tum(root, tolerance_s);
      break;
    case SequenceFormat::kEuroc:
      sequence = open_euroc(root);
      break;
    case SequenceFormat::kKitti:
      sequence = open_kitti(root);
      break;
  }
  if (sequence.frames.empty()) fail(root, 0, "the sequence's index lists no frames");
  return sequence;
}

}  // namespace omniflow::sequence
