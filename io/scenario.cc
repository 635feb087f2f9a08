#include "marangoni/io/scenario.h"

#include "marangoni/kernels/parallel_for.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <map>
#include <mutex>
#include <stdexcept>
#include <tuple>
#include <cstdlib>
#include <set>
#include <optional>
#include <sstream>
#include <string_view>
#include <toml++/toml.h>

#include "marangoni/io/csv.h"

namespace marangoni::io {

namespace {
// The most nodes a disc or mesh domain may have: 2e6, or MARANGONI_MAX_MESH_NODES
// (the scenario fuzzer lowers it so that each input parses within libFuzzer's
// 10 s under ASan).
double max_mesh_nodes() {
  static const double cap = [] {
    const char* v = std::getenv("MARANGONI_MAX_MESH_NODES");
    const double x = v ? std::strtod(v, nullptr) : 0.0;
    return x >= 10.0 && x <= 2e6 ? x : 2e6;
  }();
  return cap;
}
}  // namespace
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct Invalid {  // thrown inside this file only; parse_scenario returns it
  int line;
  std::string key;
  std::string message;
};

// Allowed interval of a number, printed in messages.
struct Range {
  double lo = -kInf, hi = kInf;
  bool lo_open = false, hi_open = false;
  bool contains(double v) const {
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  std::string text() const {
    if (lo == -kInf && hi == kInf) return "any finite number";
    if (hi == kInf) return fmt::format("{} {}", lo_open ? ">" : ">=", lo);
    if (lo == -kInf) return fmt::format("{} {}", hi_open ? "<" : "<=", hi);
    return fmt::format("in {}{}, {}{}", lo_open ? "(" : "[", lo, hi, hi_open ? ")" : "]");
  }
};
const Range kAny{};
constexpr double kMaxSteps = 1e9;  // plant steps of one run

// Checked before toml++ sees the text. Its parser and the tables it builds
// recurse once per level, so a few kB of `[a.a.a...]`, of dotted key parts or
// of nested arrays overflow the stack; and toml++ 3.3 reaches
// __builtin_unreachable on some non-ASCII code points wherever it tests them
// for whitespace (upstream issues #190, #295; tests/fuzz/crashes/). So:
//  - no control character but tab, LF and CR anywhere (TOML allows none);
//  - non-ASCII bytes only inside one-line strings (kept) and comments (each
//    byte becomes '?' in the text handed to toml++: a comment means nothing,
//    and line numbers stay); a one-line string must close on its line;
//  - at most kMaxNesting open [ and {, kMaxKeyParts parts in a key or header.
// A scenario needs depth 3 and a handful of key parts.
constexpr std::size_t kMaxScenarioBytes = 4u << 20;  // 4 MiB
constexpr int kMaxNesting = 32;                      // [ and { open at once
constexpr int kMaxKeyParts = 16;                     // a.b.c of one key or header

bool check_structure(const std::string& text, std::string* clean, int* line, std::string* message) {
  if (text.size() > kMaxScenarioBytes) {
    *line = 0;
    *message = fmt::format("the file has {} bytes; a scenario may have at most {} (4 MiB)",
                           text.size(), kMaxScenarioBytes);
    return false;
  }
  *clean = text;
  std::size_t first = 0;
  if (text.compare(0, 3, "\xEF\xBB\xBF") == 0) {  // a UTF-8 byte-order mark (Windows editors)
    clean->replace(0, 3, "   ");
    first = 3;
  }
  std::string open;    // the containers open now: '[' or '{'
  bool in_key = true;  // reading a key or a table header (dots separate parts)
  int parts = 1;
  int ln = 1;
  const std::size_t n = text.size();
  auto fail = [&](const std::string& m) {
    *line = ln;
    *message = m;
    return false;
  };
  auto byte = [&](std::size_t at) { return static_cast<unsigned char>(text[at]); };
  auto control = [&](std::size_t at) {
    const unsigned char b = byte(at);
    return (b < 0x20 && b != '\t' && b != '\n' && b != '\r') || b == 0x7f;
  };
  auto refuse_byte = [&](std::size_t at, const char* where) {
    return fail(fmt::format("{} byte 0x{:02x} {}", control(at) ? "a control" : "a non-ASCII", byte(at), where));
  };
  auto start_key = [&] {
    in_key = true;
    parts = 1;
  };
  for (std::size_t i = first; i < n; ++i) {
    const char c = text[i];
    if (control(i)) return refuse_byte(i, "(TOML allows none; in a string write it as a \\u escape, e.g. \\u0009)");
    if (byte(i) >= 0x80)
      return refuse_byte(i, "outside a one-line string or a comment: keys and values are ASCII");
    if (c == '\n') {
      ++ln;
      if (open.empty() || open.back() == '{') start_key();  // a new key-value pair or header
      if (!open.empty() && open.back() == '[' && in_key) open.pop_back();  // an unclosed header
      continue;
    }
    if (c == '#') {  // a comment, to the end of the line
      for (; i + 1 < n && text[i + 1] != '\n'; ++i) {
        if (control(i + 1)) return refuse_byte(i + 1, "in a comment (TOML allows none)");
        if (byte(i + 1) >= 0x80) (*clean)[i + 1] = '?';
      }
      continue;
    }
    if (c == '"' || c == '\'') {  // a string: skipped, counting lines
      // toml++ reads a quote glued to a bare word (`1"..."`) as part of that
      // word, not as a string: the lexers would part ways here.
      if (i > 0 && std::string_view(" \t\r\n=[{,").find(text[i - 1]) == std::string_view::npos &&
          !(in_key && text[i - 1] == '.'))  // a."b".c: a dotted key's quoted part
        return fail(fmt::format("a quote right after '{}': a string starts after '=', '[', '{{', ',', "
                                "'.' or a space", text[i - 1]));
      const bool multi = i + 2 < n && text[i + 1] == c && text[i + 2] == c;
      const std::size_t width = multi ? 3 : 1;
      std::size_t j = i + width;
      for (;; ++j) {
        if (j >= n || (!multi && text[j] == '\n'))
          return fail(fmt::format("a {}string that does not close{}", multi ? "multi-line " : "",
                                  multi ? "" : " on its line"));
        if (control(j)) return refuse_byte(j, "in a string (write it as a \\u escape, e.g. \\u0009)");
        if (byte(j) >= 0x80 && multi)
          return refuse_byte(j, "in a multi-line string: non-ASCII text goes in one-line strings");
        if (c == '"' && text[j] == '\\') {  // an escape: its character is not a quote
          ++j;
          if (j < n && text[j] == '\n') ++ln;
          continue;
        }
        if (text[j] == '\n') ++ln;
        if (text.compare(j, width, std::string(width, c)) == 0) break;
      }
      // TOML lets a multi-line string end in up to two more quotes.
      while (multi && j + width < n && text[j + width] == c) ++j;
      i = j + width - 1;
      continue;
    }
    if (c == '.' && in_key && ++parts > kMaxKeyParts)
      return fail(fmt::format("a key or table header has more than {} dotted parts", kMaxKeyParts));
    if (c == '=' && in_key) in_key = false;
    if (c == '[' || c == '{') {
      if (int(open.size()) >= kMaxNesting)
        return fail(fmt::format("arrays, inline tables and headers nest more than {} deep", kMaxNesting));
      open.push_back(c);
      if (c == '{') start_key();
    } else if ((c == ']' || c == '}') && !open.empty()) {
      open.pop_back();
      if (c == '}') in_key = false;  // the inline table was a value
    } else if (c == ',' && !open.empty() && open.back() == '{') {
      start_key();
    }
  }
  return true;
}

int line_of(const toml::node& n) { return static_cast<int>(n.source().begin.line); }

// One TOML table being read: remembers which keys were consumed so that every
// other key is reported as unknown (typos must not be silently ignored).
class Section {
 public:
  Section(const toml::table* table, std::string path, int line)
      : table_(table), path_(std::move(path)), line_(line) {}

  bool present() const { return table_ != nullptr; }
  bool has(const std::string& key) const { return table_ && table_->get(key); }
  std::string key_path(const std::string& key) const {
    return path_.empty() ? key : path_ + "." + key;
  }
  [[noreturn]] void fail(const std::string& key, const std::string& message) const {
    const toml::node* n = table_ ? table_->get(key) : nullptr;
    throw Invalid{n ? line_of(*n) : line_, key_path(key), message};
  }

  const toml::node* node(const std::string& key, bool required) {
    used_.insert(key);
    const toml::node* n = table_ ? table_->get(key) : nullptr;
    if (!n && required) {
      // A required key that is missing is most often a typo of it: say so.
      if (table_) {
        for (auto&& [k, v] : *table_) {
          const std::string other(k.str());
          // Close in spelling and not a short key of its own ('y' is not a typo of 'x').
          const std::size_t d = edit_distance(other, key);
          if (!used_.count(other) && d <= 2 && 2 * d < std::max(other.size(), key.size())) {
            throw Invalid{line_of(v), key_path(other),
                          fmt::format("unknown key (did you mean '{}'?)", key)};
          }
        }
      }
      throw Invalid{line_, key_path(key), fmt::format("required key is missing (in [{}])",
                                                      path_.empty() ? "top level" : path_)};
    }
    return n;
  }

  double number(const std::string& key, const Range& range, const std::string& unit,
                std::optional<double> fallback = std::nullopt) {
    const toml::node* n = node(key, !fallback);
    if (!n) return *fallback;
    return check_number(key, *n, range, unit);
  }

  double check_number(const std::string& key, const toml::node& n, const Range& range,
                      const std::string& unit) const {
    if (!n.is_number()) fail(key, fmt::format("must be a number ({}), got {}", unit, type_of(n)));
    // toml++ gives no double for an integer it cannot hold exactly (> 2^53).
    const std::optional<double> exact = n.value<double>();
    if (!exact) fail(key, fmt::format("= {} is too large an integer to be exact ({}); write it as a float",
                                      n.as_integer() ? n.as_integer()->get() : 0, unit));
    const double v = *exact;
    if (!std::isfinite(v)) fail(key, fmt::format("must be finite ({}), got {}", unit, v));
    if (!range.contains(v)) {
      fail(key, fmt::format("= {} is out of range: must be {} ({})", v, range.text(), unit));
    }
    return v;
  }

  long integer(const std::string& key, long lo, long hi, long fallback) {
    const toml::node* n = node(key, false);
    if (!n) return fallback;
    if (!n->is_integer()) fail(key, fmt::format("must be an integer, got {}", type_of(*n)));
    const long v = static_cast<long>(*n->value<int64_t>());
    if (v < lo || v > hi) fail(key, fmt::format("= {} is out of range: must be in [{}, {}]", v, lo, hi));
    return v;
  }

  bool boolean(const std::string& key, bool fallback) {
    const toml::node* n = node(key, false);
    if (!n) return fallback;
    if (!n->is_boolean()) fail(key, fmt::format("must be true or false, got {}", type_of(*n)));
    return *n->value<bool>();
  }

  std::string string(const std::string& key, std::optional<std::string> fallback = std::nullopt) {
    const toml::node* n = node(key, !fallback);
    if (!n) return *fallback;
    if (!n->is_string()) fail(key, fmt::format("must be a string, got {}", type_of(*n)));
    return *n->value<std::string>();
  }

  // One of `allowed` (the first is listed first in the message).
  std::string choice(const std::string& key, const std::vector<std::string>& allowed,
                     std::optional<std::string> fallback = std::nullopt) {
    const std::string v = string(key, fallback);
    for (const auto& a : allowed)
      if (v == a) return v;
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "\"" : ", \"") + a + "\"";
    fail(key, fmt::format("= \"{}\" is not allowed: must be one of {}", v, list));
  }

  Vec2 vec2(const std::string& key, const Range& range, const std::string& unit,
            const Vec2* fallback = nullptr) {
    const toml::node* n = node(key, fallback == nullptr);
    if (!n) return *fallback;
    return check_vec2(key, *n, range, unit);
  }

  Vec2 check_vec2(const std::string& key, const toml::node& n, const Range& range,
                  const std::string& unit) const {
    const toml::array* a = n.as_array();
    if (!a || a->size() != 2) fail(key, fmt::format("must be an array of two numbers [x, y] ({})", unit));
    return {check_number(key, *a->get(0), range, unit), check_number(key, *a->get(1), range, unit)};
  }

  std::vector<Vec2> vec2_list(const std::string& key, const std::string& unit, std::size_t min) {
    const toml::node* n = node(key, true);
    const toml::array* a = n->as_array();
    if (!a || a->size() < min) {
      fail(key, fmt::format("must be an array of at least {} points [[x, y], ...] ({})", min, unit));
    }
    std::vector<Vec2> out;
    for (const toml::node& p : *a) out.push_back(check_vec2(key, p, Range{-100.0, 100.0}, unit));
    return out;
  }

  Section table(const std::string& key, bool required) {
    const toml::node* n = node(key, required);
    if (!n) return Section(nullptr, key_path(key), line_);
    if (!n->is_table()) fail(key, "must be a table [" + key_path(key) + "]");
    return Section(n->as_table(), key_path(key), line_of(*n));
  }

  // Every key that nobody asked for is an error.
  void finish() const {
    if (!table_) return;
    for (auto&& [k, v] : *table_) {
      const std::string key(k.str());
      if (!used_.count(key)) {
        throw Invalid{line_of(v), key_path(key),
                      fmt::format("unknown key (allowed in [{}]: {})",
                                  path_.empty() ? "top level" : path_, allowed_list())};
      }
    }
  }

 private:
  // Levenshtein distance, for "did you mean".
  static std::size_t edit_distance(const std::string& a, const std::string& b) {
    std::vector<std::size_t> row(b.size() + 1);
    for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
    for (std::size_t i = 1; i <= a.size(); ++i) {
      std::size_t diagonal = row[0];
      row[0] = i;
      for (std::size_t j = 1; j <= b.size(); ++j) {
        const std::size_t up = row[j];
        row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
        diagonal = up;
      }
    }
    return row[b.size()];
  }
  static std::string type_of(const toml::node& n) {
    switch (n.type()) {
      case toml::node_type::string: return "a string";
      case toml::node_type::integer: return "an integer";
      case toml::node_type::floating_point: return "a number";
      case toml::node_type::boolean: return "a boolean";
      case toml::node_type::array: return "an array";
      case toml::node_type::table: return "a table";
      default: return "a date or time";
    }
  }
  std::string allowed_list() const {
    std::string s;
    for (const auto& k : used_) s += (s.empty() ? "" : ", ") + k;
    return s;
  }
  const toml::table* table_;
  std::string path_;
  int line_;
  std::set<std::string> used_;
};

template <typename E>
E enum_of(const std::string& v, const std::map<std::string, E>& names) {
  return names.at(v);
}
const std::map<std::string, solvers::DropletIntegrator> kIntegrators = {
    {"heun", solvers::DropletIntegrator::kHeun},
    {"euler", solvers::DropletIntegrator::kEuler},
    {"trapezoid", solvers::DropletIntegrator::kTrapezoid},
    {"trapezoid_seed", solvers::DropletIntegrator::kTrapezoidSeed}};
const std::map<std::string, solvers::DragLaw> kDragLaws = {
    {"quadratic", solvers::DragLaw::kQuadratic}, {"linear", solvers::DragLaw::kLinear}};
const std::map<std::string, solvers::PulseQuadrature> kQuadratures = {
    {"left", solvers::PulseQuadrature::kLeft}, {"midpoint", solvers::PulseQuadrature::kMidpoint}};
const std::map<std::string, ProgramType> kPrograms = {{"fixed", ProgramType::kFixed},
                                                      {"line", ProgramType::kLine},
                                                      {"waypoints", ProgramType::kWaypoints},
                                                      {"csv", ProgramType::kCsv}};

const std::map<std::string, mpc::TrackingObjective> kObjectives = {
    {"progress", mpc::TrackingObjective::kProgress},
    {"target_quadratic", mpc::TrackingObjective::kTargetQuadratic},
    {"target_logcosh", mpc::TrackingObjective::kTargetLogCosh},
    {"hold", mpc::TrackingObjective::kHold}};
const std::map<std::string, mpc::ControlParametrisation> kParametrisations = {
    {"single", mpc::ControlParametrisation::kSingle}, {"blocks", mpc::ControlParametrisation::kBlocks}};
const std::map<std::string, mpc::LaserBoundsRule> kBounds = {
    {"path_box", mpc::LaserBoundsRule::kPathBox},
    {"reach", mpc::LaserBoundsRule::kReach},
    {"domain", mpc::LaserBoundsRule::kDomain}};
const std::map<std::string, mpc::CurvilinearUpdate> kCurvilinear = {
    {"heun", mpc::CurvilinearUpdate::kHeun}, {"projection", mpc::CurvilinearUpdate::kProjection}};
const std::map<std::string, mpc::SpotMotion> kSpotMotions = {
    {"instant", mpc::SpotMotion::kInstant},
    {"trapezoid", mpc::SpotMotion::kTrapezoid},
    {"p-control", mpc::SpotMotion::kPControl}};
const std::map<std::string, MpcStrategy> kStrategies = {{"direct", MpcStrategy::kDirect},
                                                        {"analytical", MpcStrategy::kAnalytical}};
const std::map<std::string, mpc::PollMethod> kPolls = {
    {"2N", mpc::PollMethod::kGpsPositiveBasis2N}, {"N+1", mpc::PollMethod::kGpsPositiveBasisNp1}};
const std::map<std::string, mpc::PollOrder> kPollOrders = {
    {"consecutive", mpc::PollOrder::kConsecutive}, {"success", mpc::PollOrder::kSuccess}};
const std::map<std::string, mpc::SearchMethod> kSearches = {
    {"none", mpc::SearchMethod::kNone},
    {"larger_pattern", mpc::SearchMethod::kLargerPattern},
    {"latin_hypercube", mpc::SearchMethod::kLatinHypercube}};

template <typename E>
std::vector<std::string> names_of(const std::map<std::string, E>& m, const std::string& first) {
  std::vector<std::string> out{first};
  for (const auto& [k, v] : m)
    if (k != first) out.push_back(k);
  return out;
}
template <typename E>
std::string name_of(E value, const std::map<std::string, E>& m) {
  for (const auto& [k, v] : m)
    if (v == value) return k;
  return "?";
}

std::string fmt_vec(const Vec2& v) { return fmt::format("[{}, {}]", v.x(), v.y()); }

void read_program(Section& root, const std::string& file, Scenario& s) {
  Section p = root.table("program", true);
  ProgramSpec& g = s.program;
  g.type = enum_of(p.choice("type", names_of(kPrograms, "fixed")), kPrograms);
  g.power = p.number("power", Range{0.0, s.max_power}, "W, at most laser.max_power", s.max_power);
  const Range times{0.0, 1e7};  // s: a schedule within the longest run
  g.on = p.number("on", times, "s", 0.0);
  // [on, off) is compared with t_k = k dt (an exact product, no accumulated sum).
  g.off = p.number("off", times, "s (absent: never)", kInf);
  if (g.on >= s.duration)
    p.fail("on", fmt::format("= {} s is not before time.duration = {} s: the laser would never fire", g.on, s.duration));
  if (g.off < g.on + s.step * (1 - 1e-9))
    p.fail("off", fmt::format("= {} s must be at least one time.step = {} s after program.on = {} s", g.off,
                              s.step, g.on));
  auto inside = [&](const std::string& key, const Vec2& x, const std::string& what) {
    if (!in_domain(s, x)) {
      if (s.domain_shape != DomainShape::kRectangle)
        p.fail(key, fmt::format("{} {} m lies outside the domain (outside every cell of the {})", what, fmt_vec(x),
                                s.domain_shape == DomainShape::kDisc ? "disc's mesh" : "mesh " + s.mesh_file));
      p.fail(key, fmt::format("{} {} m lies outside the domain x in [{}, {}], y in [{}, {}] m",
                              what, fmt_vec(x), s.domain.lower.x(), s.domain.upper.x(),
                              s.domain.lower.y(), s.domain.upper.y()));
    }
  };
  switch (g.type) {
    case ProgramType::kFixed:
      g.position = p.vec2("position", kAny, "m");
      inside("position", g.position, "the laser spot");
      break;
    case ProgramType::kLine: {
      g.start = p.vec2("start", kAny, "m");
      g.velocity = p.vec2("velocity", Range{-100.0, 100.0}, "m/s");
      g.stop = p.number("stop", times, "s", kInf);
      inside("start", g.start, "the laser spot");
      // The domain is convex: both ends inside keep the whole segment inside.
      const double t_end = std::min(g.stop, s.duration);
      inside("velocity", g.start + t_end * g.velocity,
             fmt::format("at t = {} s the laser spot", t_end));
      break;
    }
    case ProgramType::kWaypoints: {
      g.points = p.vec2_list("points", "m", 2);
      g.speed = p.number("speed", Range{1e-9, 100.0}, "m/s");
      g.start_time = p.number("start", times, "s", 0.0);
      for (std::size_t i = 0; i < g.points.size(); ++i)
        inside("points", g.points[i], fmt::format("waypoint {}", i + 1));
      break;
    }
    case ProgramType::kCsv: {
      g.file = p.string("file");
      const auto base = std::filesystem::path(file).parent_path();
      const std::string csv_path = (base / g.file).string();
      CsvError csv_error;
      if (!read_laser_csv(csv_path, &g.samples, &csv_error)) {
        p.fail("file", csv_error.what());
      }
      for (std::size_t i = 0; i < g.samples.size(); ++i) {
        const auto& row = g.samples[i];
        if (!in_domain(s, row.position)) {
          p.fail("file", fmt::format("{}: row {} puts the laser at {} m, outside the domain",
                                     csv_path, i + 1, fmt_vec(row.position)));
        }
        if (row.power > s.max_power) {
          p.fail("file", fmt::format("{}: row {} has power {} W, above laser.max_power = {} W",
                                     csv_path, i + 1, row.power, s.max_power));
        }
      }
      break;
    }
  }
  p.finish();
}


void read_path(Section& root, const std::string& file, Scenario& s) {
  Section p = root.table("path", true);
  PathSpec& g = s.path;
  if (p.has("points") == p.has("file"))
    p.fail(p.has("points") ? "file" : "points", "give the reference path either as points = [[x, y], ...] or as file = \"path.csv\" (columns x,y in m)");
  if (p.has("points")) {
    g.points = p.vec2_list("points", "m", 2);
  } else {
    g.file = p.string("file");
    const std::string csv_path = (std::filesystem::path(file).parent_path() / g.file).string();
    std::vector<std::vector<double>> rows;
    CsvError csv_error;
    if (!read_numeric_csv(csv_path, {"x", "y"}, {"m", "m"}, &rows, &csv_error)) p.fail("file", csv_error.what());
    for (const auto& r : rows) g.points.emplace_back(r[0], r[1]);
  }
  p.node("points", false);
  p.node("file", false);
  // The MPC samples the path every 0.05 mm (the archive's /mpc/path, the
  // path box): bound the points and that sampling before anything allocates.
  {
    constexpr std::size_t kMaxPoints = 100000;
    constexpr double kMaxSamples = 2e7;  // 0.05 mm apart: 1 km of path, 320 MB
    const std::string key = g.file.empty() ? "points" : "file";
    if (g.points.size() > kMaxPoints)
      p.fail(key, fmt::format("has {} points; a reference path may have at most {}", g.points.size(), kMaxPoints));
    double length = 0.0;
    for (std::size_t i = 0; i + 1 < g.points.size(); ++i) length += (g.points[i + 1] - g.points[i]).norm();
    if (!(length / 0.05e-3 <= kMaxSamples))
      p.fail(key, fmt::format("is {:.3g} m long; a reference path may be at most {:.3g} m (it is sampled "
                              "every 0.05 mm)", length, kMaxSamples * 0.05e-3));
  }
  for (std::size_t i = 0; i < g.points.size(); ++i)
    if (!in_domain(s, g.points[i]))
      p.fail(g.file.empty() ? "points" : "file",
             fmt::format("point {} {} m lies outside the domain", i + 1, fmt_vec(g.points[i])));
  g.fillet_radius = p.number("fillet_radius", Range{0.0, 100.0}, "m, 0 = sharp corners", 0.0);
  if (g.fillet_radius > 0.0 && g.fillet_radius < 1e-6)
    p.fail("fillet_radius", fmt::format("= {} m: must be 0 (sharp corners) or at least 1e-06 m", g.fillet_radius));
  // The points' own faults (a repeated point, a turn back on itself) are the
  // points' to report; only a path that is fine sharp blames the fillet.
  const std::string points_key = g.file.empty() ? "points" : "file";
  for (std::size_t i = 0; i + 1 < g.points.size(); ++i) {
    if ((g.points[i + 1] - g.points[i]).norm() < 1e-9)
      p.fail(points_key, fmt::format("points {} and {} are the same point {} m: consecutive points "
                                     "must differ", i + 1, i + 2, fmt_vec(g.points[i])));
    if (i + 2 < g.points.size()) {
      const Vec2 a = (g.points[i + 1] - g.points[i]).normalized();
      const Vec2 b = (g.points[i + 2] - g.points[i + 1]).normalized();
      if (a.dot(b) < -1.0 + 1e-9)
        p.fail(points_key, fmt::format("the path turns back on itself (180 degrees) at point {} {} m",
                                       i + 2, fmt_vec(g.points[i + 1])));
    }
  }
  mpc::ReferencePath path;
  std::string error;
  if (!mpc::ReferencePath::Create(g.points, 0.0, &path, &error)) p.fail(points_key, error);
  if (!mpc::ReferencePath::Create(g.points, g.fillet_radius, &path, &error))
    p.fail(p.has("fillet_radius") ? "fillet_radius" : points_key, error);
  p.finish();
}

// [ocp] (README "Scenario format"): validated against the rest of the scenario.
void read_ocp(Section& root, Scenario& s) {
  Section o = root.table("ocp", true);
  OcpSpec& g = s.ocp;
  if (!s.has_mpc)
    o.fail("final_velocity", "[ocp] needs an [mpc] section and a [path]: the tracking MPC gives the guess (seed §4.3)");
  if (!s.gantry_dynamics)
    o.fail("final_velocity", "[ocp] needs gantry.dynamics = true: the OCP moves the laser with the robot's model (4.17)");
  if (s.droplet.drag_law != solvers::DragLaw::kQuadratic)
    o.fail("final_velocity", "[ocp] needs droplet.drag_law = \"quadratic\" (the seed's 4.17)");
  if (s.point_source)
    o.fail("final_velocity", "[ocp] needs laser.profile = \"gaussian\" (the point source is singular at age 0)");
  g.final_velocity_zero = o.choice("final_velocity", {"free", "zero"}, "free") == "zero";
  g.trapezoid = o.choice("scheme", {"trapezoid", "euler"}, "trapezoid") == "trapezoid";
  const Vec2 path_end = s.path.points.back();
  g.target = o.vec2("target", kAny, "m", &path_end);
  if (!in_domain(s, g.target))
    o.fail("target", fmt::format("{} m lies outside the domain [{}, {}] x [{}, {}] m", fmt_vec(g.target),
                                 s.domain.lower.x(), s.domain.upper.x(), s.domain.lower.y(), s.domain.upper.y()));
  if ((g.target - s.droplet_position).norm() < 1e-6)
    o.fail("target", "coincides with droplet.position: nothing to do (T = 0)");
  g.nodes = int(o.integer("nodes", 0, 2000, 0));
  if (g.nodes == 1) o.fail("nodes", "must be 0 (from the guess) or in [2, 2000]");
  g.power = o.number("power", Range{0.0, 1e4, true, false}, "W (p_L)", s.max_power);
  g.control_weight = o.number("control_weight", Range{0.0, 1e6}, "s/A^2 (w_u)", 0.0);
  g.velocity_weight = o.number("velocity_weight", Range{0.0, 1e6}, "s^3/m^2 (w_v)", 0.0);
  g.max_laser_travel = o.number("max_laser_travel", Range{0.0, 1.0}, "m per interval, 0 = no limit", s.beam.radius);
  g.min_final_time = o.number("min_final_time", Range{0.0, 1e5, true, false}, "s", 1e-2);
  g.max_final_time = o.number("max_final_time", Range{0.0, 1e5, true, false}, "s", 100.0);
  if (!(g.min_final_time < g.max_final_time))
    o.fail("max_final_time", fmt::format("= {} s must exceed ocp.min_final_time = {} s: the bounds on T are infeasible",
                                         g.max_final_time, g.min_final_time));
  g.guess_step = o.number("guess_step", Range{1e-4, 10.0}, "s", 0.05);
  g.guess_duration = o.number("guess_duration", Range{0.0, 1e5, true, false}, "s", s.duration);
  g.arrival_tolerance = o.number("arrival_tolerance", Range{1e-9, 1.0}, "m", 1e-4);
  g.max_iterations = int(o.integer("max_iterations", 1, 100000, 300));
  g.tolerance = o.number("tolerance", Range{1e-12, 1.0}, "IPOPT tol", 1e-3);
  g.constraint_tolerance = o.number("constraint_tolerance", Range{1e-15, 1.0}, "IPOPT constr_viol_tol, mm", 1e-9);
  g.mu_init = o.number("mu_init", Range{1e-12, 1e3}, "IPOPT mu_init", 1e-2);
  g.substeps = int(o.integer("substeps", 1, 1000, 10));
  o.finish();
}

void read_mpc(Section& root, Scenario& s) {
  Section m = root.table("mpc", true);
  MpcSpec& g = s.mpc;
  g.strategy = enum_of(m.choice("strategy", names_of(kStrategies, "direct"), "direct"), kStrategies);
  g.horizon = m.number("horizon", Range{0.0, 1e3, true, true}, "s (T_horiz)");
  g.step = m.number("step", Range{0.0, g.horizon, true, true}, "s (dt_MPC), at most mpc.horizon");
  if (!(g.horizon / g.step <= 1e5))
    m.fail("step", fmt::format("= {} s gives {:.3g} prediction steps over mpc.horizon = {} s; at most 1e5",
                               g.step, g.horizon / g.step, g.horizon));
  g.period = m.number("period", Range{0.0, s.duration, true, true}, "s (T_MPC), at most time.duration", g.step);
  if (g.period + 1e-12 < s.step)
    m.fail("period", fmt::format("= {} s is shorter than the plant step time.step = {} s", g.period, s.step));
  if (g.strategy == MpcStrategy::kAnalytical) {
    g.pulses = int(m.integer("pulses", 0, 1000000, 1));
  } else if (m.has("pulses")) {
    m.fail("pulses", "applies only with mpc.strategy = \"analytical\" (N_L* pulses; \"direct\" fires for mpc.period)");
  }
  g.power = m.number("power", Range{0.0, s.max_power}, "W, at most laser.max_power", s.max_power);
  g.optimize_power = m.boolean("optimize_power", false);
  g.objective = enum_of(m.choice("objective", names_of(kObjectives, "progress"), "progress"), kObjectives);
  const Range weight{0.0, 1e12};
  g.lateral_weight = m.number("lateral_weight", weight, "1/(m s) (omega_n)", 3.33e4);
  g.target = m.number("target", Range{0.0, 1e3}, "m along the path (default: its end)", -1.0);
  g.target_scale = m.number("target_scale", Range{1e-9, 1e3}, "m", 1e-3);
  g.temperature_limit = m.number("temperature_limit", Range{1e-6, 1e6}, "K above the boundary", kInf);
  g.temperature_weight = m.number("temperature_weight", weight, "m/(K^2 s)", std::isfinite(g.temperature_limit) ? 1.0 : 0.0);
  g.domain_weight = m.number("domain_weight", weight, "1/(m s)", 0.0);
  g.bounds = enum_of(m.choice("bounds", names_of(kBounds, "path_box"), "path_box"), kBounds);
  g.bounds_margin = m.number("bounds_margin", Range{0.0, 100.0}, "m", 2e-3);
  g.warm_start = m.boolean("warm_start", true);
  g.integrator = enum_of(m.choice("integrator", names_of(kIntegrators, name_of(s.integrator, kIntegrators)),
                                  name_of(s.integrator, kIntegrators)), kIntegrators);
  g.reuse_corrector_gradient = m.boolean("reuse_corrector_gradient", false);
  g.curvilinear = enum_of(m.choice("curvilinear", names_of(kCurvilinear, "heun"), "heun"), kCurvilinear);
  g.threads = int(m.integer("threads", 0, 1024, 0));
  g.stop_at_path_end = m.boolean("stop_at_path_end", true);
  // The spot's transit to each candidate (mpc::SpotMotionOptions).
  g.spot_motion = enum_of(m.choice("spot_motion", names_of(kSpotMotions, "instant"), "instant"), kSpotMotions);
  const mpc::SpotMotionOptions motion;
  if (g.spot_motion == mpc::SpotMotion::kTrapezoid) {
    g.spot_feed = m.number("spot_feed", Range{0.0, 100.0, true}, "m/s along the line (GRBL $110 / 6e4)", motion.feed);
    g.spot_acceleration = m.number("spot_acceleration", Range{0.0, 1e5, true}, "m/s^2 (GRBL $120 / 1e3)",
                                   motion.acceleration);
  } else {
    for (const char* k : {"spot_feed", "spot_acceleration"})
      if (m.has(k)) m.fail(k, "applies only with mpc.spot_motion = \"trapezoid\"");
  }
  if (g.spot_motion != mpc::SpotMotion::kInstant) {
    g.spot_transit_steps = int(m.integer("spot_transit_steps", 0, 100000, motion.max_transit_steps));
  } else if (m.has("spot_transit_steps")) {
    m.fail("spot_transit_steps", "applies only with mpc.spot_motion = \"trapezoid\" or \"p-control\"");
  }

  Section q = m.table("search", false);
  g.poll = enum_of(q.choice("poll", names_of(kPolls, "2N"), "2N"), kPolls);
  g.poll_order = enum_of(q.choice("poll_order", names_of(kPollOrders, "consecutive"), "consecutive"), kPollOrders);
  g.complete_poll = q.boolean("complete_poll", true);
  g.search = enum_of(q.choice("search", names_of(kSearches, "none"), "none"), kSearches);
  g.complete_search = q.boolean("complete_search", true);
  g.search_points = int(q.integer("search_points", 0, 100000, 0));
  g.initial_mesh_size = q.number("initial_mesh_size", Range{1e-9, 1.0}, "m", 0.5e-3);
  g.tol_mesh = q.number("tol_mesh", Range{0.0, 1.0}, "m", 1e-7);
  g.tol_x = q.number("tol_x", Range{0.0, 1.0}, "m", 0.05e-3);
  g.tol_fun = q.number("tol_fun", Range{0.0, 1e3}, "m (the cost's unit)", 0.0);
  g.max_iterations = int(q.integer("max_iterations", 1, 1000000, 200));
  g.max_function_evaluations = int(q.integer("max_function_evaluations", 1, 100000000, 200));
  g.cache = q.boolean("cache", false);
  q.finish();

  // Path following (README "Path following").
  g.parametrisation = enum_of(m.choice("parametrisation", names_of(kParametrisations, "single"), "single"),
                              kParametrisations);
  if (g.parametrisation == mpc::ControlParametrisation::kBlocks) {
    g.blocks = int(m.integer("blocks", 1, 16, 3));
    g.block_length = m.number("block_length", Range{0.0, g.horizon}, "s per block, at most mpc.horizon (0: horizon / blocks)", 0.0);
    g.block_power = m.boolean("block_power", false);
    if (g.block_length > 0.0 && g.block_length + 1e-12 < g.step)
      m.fail("block_length", fmt::format("= {} s is shorter than mpc.step = {} s", g.block_length, g.step));
  } else {
    for (const char* k : {"blocks", "block_length", "block_power"})
      if (m.has(k)) m.fail(k, "applies only with mpc.parametrisation = \"blocks\"");
  }
  g.deadline = m.number("deadline", Range{0.0, 1.0}, "fraction of mpc.period for the anytime stop (0: none)", 0.0);
  g.corridor = m.number("corridor", Range{1e-6, 1.0}, "m (n_max)", 1e-3);
  g.corridor_weight = m.number("corridor_weight", weight, "1/s (omega_c)", 0.0);
  g.corridor_margin = m.number("corridor_margin", Range{0.0, g.corridor, false, true}, "m, below mpc.corridor", 0.0);
  g.speed_weight = m.number("speed_weight", weight, "s/m (omega_v)", 0.0);
  g.terminal_speed_weight = m.number("terminal_speed_weight", weight, "s^2/m (omega_N)", 0.0);
  g.slow_weight = m.number("slow_weight", weight, "s/m (omega_u)", 0.0);
  g.heading_weight = m.number("heading_weight", weight, "s/m (omega_psi)", 0.0);
  g.progress_window = m.number("progress_window", Range{1e-6, 1.0}, "m", 2e-3);
  g.progress_backtrack = m.number("progress_backtrack", Range{0.0, 1e3}, "m below the furthest abscissa reached", 1e-3);
  if (g.objective == mpc::TrackingObjective::kHold) {
    g.hold_point_given = m.has("hold_point");
    g.hold_point = g.hold_point_given ? m.vec2("hold_point", Range{-100.0, 100.0}, "m") : s.path.points.back();
    if (!in_domain(s, g.hold_point))
      m.fail("hold_point", fmt::format("{} m lies outside the domain", fmt_vec(g.hold_point)));
    g.hold_from = m.number("hold_from", Range{0.0, s.duration}, "s, at most time.duration", 0.5 * s.duration);
  } else {
    for (const char* k : {"hold_point", "hold_from"})
      if (m.has(k)) m.fail(k, "applies only with mpc.objective = \"hold\"");
  }

  Section gl = m.table("global", false);
  g.global.enabled = gl.boolean("enabled", false);
  g.global.rings = int(gl.integer("rings", 1, 64, 4));
  g.global.angles = int(gl.integer("angles", 1, 256, 12));
  g.global.inner_radius = gl.number("inner_radius", Range{1e-6, 1.0}, "m", 0.5e-3);
  g.global.outer_radius = gl.number("outer_radius", Range{g.global.inner_radius, 1.0}, "m, at least inner_radius", 3e-3);
  g.global.starts = int(gl.integer("starts", 1, 16, 2));
  gl.finish();

  Section sp = m.table("speed", false);
  const mpc::SpeedProfileOptions sd;
  g.speed.max_speed = sp.number("max_speed", Range{1e-6, 10.0}, "m/s", sd.max_speed);
  g.speed.lateral_acceleration = sp.number("lateral_acceleration", Range{1e-9, 100.0}, "m/s^2 (a_lat)", sd.lateral_acceleration);
  g.speed.braking = sp.number("braking", Range{1e-9, 100.0}, "m/s^2 (a_brake)", sd.braking);
  g.speed.corner_window = sp.number("corner_window", Range{1e-6, 1.0}, "m", sd.corner_window);
  g.speed.end_speed = sp.number("end_speed", Range{-1.0, 10.0}, "m/s at the path's end (-1: no constraint)", -1.0);
  if (g.speed.end_speed < 0.0 && g.speed.end_speed != -1.0)
    sp.fail("end_speed", fmt::format("= {} m/s: must be -1 (no constraint) or in [0, 10] m/s", g.speed.end_speed));
  sp.finish();

  g.has_mismatch = m.has("mismatch");
  Section mm = m.table("mismatch", false);
  const Range scale{0.1, 10.0};
  g.drag_scale = mm.number("drag", scale, "the model's c_D over the plant's", 1.0);
  g.gain_scale = mm.number("thermal_gain", scale, "the model's b_D over the plant's", 1.0);
  g.radius_scale = mm.number("laser_radius", scale, "the model's r_L over the plant's", 1.0);
  g.position_noise = mm.number("position_noise", Range{0.0, 1e-2}, "m (sigma of the measured position)", 0.0);
  g.noise_seed = std::uint64_t(mm.integer("seed", 0, 1L << 62, 1));
  g.observer_position_gain = mm.number("observer_position_gain", Range{0.0, 1.0, false, true}, "alpha in (0, 1]", 0.5);
  g.observer_velocity_gain = mm.number("observer_velocity_gain", Range{0.0, 2.0}, "beta in [0, 2]", 0.2);
  mm.finish();
  m.finish();
}

void read(const toml::table& doc, const std::string& file, Scenario& s) {
  Section root(&doc, "", 1);

  Section meta = root.table("meta", false);
  s.name = meta.string("name", std::string());
  s.description = meta.string("description", std::string());
  meta.finish();

  Section liquid = root.table("liquid", true);
  // Physical ranges, orders of magnitude beyond any liquid layer, so that
  // every product the models form stays finite (README "Scenario format").
  s.liquid.density = liquid.number("density", Range{1e-2, 1e5}, "kg/m^3");
  s.liquid.specific_heat = liquid.number("specific_heat", Range{1.0, 1e6}, "J/(kg K)");
  s.liquid.conductivity = liquid.number("conductivity", Range{1e-6, 1e4}, "W/(m K)");
  s.liquid.thickness = liquid.number("thickness", Range{1e-7, 1.0}, "m");
  s.liquid.absorption = liquid.number("absorption", Range{1e-6, 1e9}, "1/m");
  liquid.finish();

  Section domain = root.table("domain", true);
  const Range coordinate{-100.0, 100.0};
  {
    const std::string shape = domain.choice("shape", {"rectangle", "disc", "mesh"}, "rectangle");
    s.domain_shape = shape == "disc" ? DomainShape::kDisc : shape == "mesh" ? DomainShape::kMesh : DomainShape::kRectangle;
  }
  if (s.domain_shape == DomainShape::kRectangle) {
    for (const char* k : {"centre", "radius", "element_size", "wall_element_size", "fine_radius", "file", "scale"})
      if (domain.has(k)) domain.fail(k, "applies only with domain.shape = \"disc\" or \"mesh\"");
    const Vec2 dx = domain.vec2("x", coordinate, "m");
    const Vec2 dy = domain.vec2("y", coordinate, "m");
    if (!(dx.x() + 1e-6 <= dx.y())) domain.fail("x", "must be [min, max] with min + 1e-6 <= max (m)");
    if (!(dy.x() + 1e-6 <= dy.y())) domain.fail("y", "must be [min, max] with min + 1e-6 <= max (m)");
    s.domain = {{dx.x(), dy.x()}, {dx.y(), dy.y()}};
  } else {
    for (const char* k : {"x", "y"})
      if (domain.has(k)) domain.fail(k, "applies only with domain.shape = \"rectangle\" (the mesh gives the extent)");
    auto mesh = std::make_shared<solvers::Mesh2D>();
    std::string mesh_error;
    if (s.domain_shape == DomainShape::kDisc) {
      for (const char* k : {"file", "scale"})
        if (domain.has(k)) domain.fail(k, "applies only with domain.shape = \"mesh\"");
      s.disc_centre = domain.vec2("centre", coordinate, "m");
      s.disc_radius = domain.number("radius", Range{1e-5, 1.0}, "m");
      s.disc_element_size = domain.number("element_size", Range{1e-7, 1.0}, "m");
      s.disc_wall_element_size = domain.number("wall_element_size", Range{1e-7, 1.0}, "m (default element_size)",
                                               s.disc_element_size);
      s.disc_fine_radius = domain.number("fine_radius", Range{0.0, 1.0}, "m (default radius: uniform)", s.disc_radius);
      for (const char* k : {"element_size", "wall_element_size"}) {
        const double h = std::string(k) == "element_size" ? s.disc_element_size : s.disc_wall_element_size;
        if (h > 0.5 * s.disc_radius)
          domain.fail(k, fmt::format("= {} m is larger than half the radius {} m", h, s.disc_radius));
      }
      if (s.disc_fine_radius > s.disc_radius)
        domain.fail("fine_radius", fmt::format("= {} m exceeds the radius {} m", s.disc_fine_radius, s.disc_radius));
      // Counted before anything is allocated (a small element size would build GBs first).
      const double nodes = solvers::Mesh2D::DiscNodeCount(s.disc_radius, s.disc_element_size, s.disc_fine_radius,
                                                          s.disc_wall_element_size);
      if (!(nodes <= max_mesh_nodes())) {
        const bool wall_key = s.disc_wall_element_size < s.disc_element_size && s.disc_fine_radius < s.disc_radius;
        domain.fail(wall_key ? "wall_element_size" : "element_size",
                    std::isfinite(nodes) ? fmt::format("gives a disc of {:.3g} nodes; at most {:.3g}", nodes, max_mesh_nodes())
                                         : fmt::format("gives more than 2e4 rings across the radius; at most {:.3g} nodes",
                                                       max_mesh_nodes()));
      }
      if (!solvers::Mesh2D::Disc(s.disc_centre, s.disc_radius, s.disc_element_size, s.disc_fine_radius,
                                 s.disc_wall_element_size, mesh.get(), &mesh_error))
        domain.fail("element_size", mesh_error);
    } else {
      for (const char* k : {"centre", "radius", "element_size", "wall_element_size", "fine_radius"})
        if (domain.has(k)) domain.fail(k, "applies only with domain.shape = \"disc\"");
      s.mesh_file = domain.string("file");
      if (s.mesh_file.find('\0') != std::string::npos) domain.fail("file", "the file name holds a NUL byte");
      s.mesh_scale = domain.number("scale", Range{1e-9, 1e3, true, false}, "m per mesh unit (Gmsh files in mm: 1e-3)", 1e-3);
      s.mesh_path = (std::filesystem::path(file).parent_path() / s.mesh_file).string();
      std::error_code ec;
      const auto status = std::filesystem::status(s.mesh_path, ec);
      if (ec || !std::filesystem::exists(status))
        domain.fail("file", fmt::format("\"{}\": no such mesh file ({}{}{})", s.mesh_file, s.mesh_path,
                                        ec ? ": " : "", ec ? ec.message() : ""));
      if (!std::filesystem::is_regular_file(status))
        domain.fail("file", fmt::format("\"{}\" is not a regular file (a directory, device or pipe): a Gmsh .msh file", s.mesh_file));
      if (!solvers::read_gmsh(s.mesh_path, s.mesh_scale, mesh.get(), &mesh_error))
        domain.fail("file", mesh_error);
      const solvers::Box b = mesh->bounding_box();
      if (!(b.lower.cwiseAbs().maxCoeff() <= 100.0 && b.upper.cwiseAbs().maxCoeff() <= 100.0))
        domain.fail("scale", fmt::format("the mesh spans [{:.3g}, {:.3g}] x [{:.3g}, {:.3g}] m: beyond +-100 m (the scale is "
                                         "m per mesh unit)", b.lower.x(), b.upper.x(), b.lower.y(), b.upper.y()));
      if (!((b.upper - b.lower).maxCoeff() >= 1e-6))
        domain.fail("scale", "the mesh is smaller than 1 um across (the scale is m per mesh unit)");
    }
    if (double(mesh->node_count()) > max_mesh_nodes())
      domain.fail(s.domain_shape == DomainShape::kDisc ? "element_size" : "file",
                  fmt::format("the mesh has {} nodes; at most {:.3g}", mesh->node_count(), max_mesh_nodes()));
    s.domain = mesh->bounding_box();
    s.mesh = std::move(mesh);
  }
  {
    const std::string wall = domain.choice("wall", {"dirichlet", "robin"}, "dirichlet");
    s.wall = wall == "robin" ? solvers::WallCondition::kRobin : solvers::WallCondition::kDirichlet;
    if (s.wall == solvers::WallCondition::kRobin)
      s.wall_heat_transfer = domain.number("wall_heat_transfer", Range{0.0, 1e6}, "W/(m^2 K), 0 = insulated", 0.0);
    else if (domain.has("wall_heat_transfer"))
      domain.fail("wall_heat_transfer", "applies only with domain.wall = \"robin\"");
    // With a Dirichlet wall every unknown is an interior node.
    if (s.mesh && s.wall == solvers::WallCondition::kDirichlet) {
      std::size_t interior = 0;
      for (std::size_t i = 0; i < s.mesh->node_count(); ++i) interior += !s.mesh->on_boundary(i);
      if (interior == 0)
        domain.fail(s.domain_shape == DomainShape::kDisc ? "element_size" : "file",
                    "the mesh has no interior node: nothing is left free inside a Dirichlet wall");
    }
  }
  s.stop_at_boundary = domain.boolean("stop_at_boundary", true);
  domain.finish();

  Section time = root.table("time", true);
  s.duration = time.number("duration", Range{0.0, 1e7, true, false}, "s");
  s.step = time.number("step", Range{0.0, s.duration, true, false}, "s, at most time.duration");
  // The run is a whole number of steps, t_k = k dt (5.3); it must be one or more
  // and countable in a long.
  if (!(s.duration / s.step <= kMaxSteps))
    time.fail("step", fmt::format("= {} s gives {:.3g} steps over time.duration = {} s; at most {:.0e} "
                                  "steps are allowed", s.step, s.duration / s.step, s.duration, kMaxSteps));
  time.finish();

  Section droplet = root.table("droplet", true);
  s.droplet.mass = droplet.number("mass", Range{1e-15, 1e3}, "kg");
  s.droplet.thermal_gain = droplet.number("thermal_gain", Range{-1.0, 1.0}, "N m/K");
  s.droplet.drag_law =
      enum_of(droplet.choice("drag_law", names_of(kDragLaws, "quadratic"), "quadratic"), kDragLaws);
  s.droplet.drag = droplet.number(
      "drag", Range{1e-15, 1e3},
      s.droplet.drag_law == solvers::DragLaw::kQuadratic ? "kg/m (quadratic)" : "kg/s (linear)");
  s.droplet_position = droplet.vec2("position", kAny, "m");
  if (!in_domain(s, s.droplet_position)) {
    droplet.fail("position", fmt::format("{} m lies outside the domain", fmt_vec(s.droplet_position)));
  }
  const Vec2 at_rest = Vec2::Zero();
  s.droplet_velocity = droplet.vec2("velocity", Range{-10.0, 10.0}, "m/s", &at_rest);
  s.integrator = enum_of(droplet.choice("integrator", names_of(kIntegrators, "heun"), "heun"),
                         kIntegrators);
  // Explicit drag (Euler 3.31, Heun): the velocity row decays by 1 - z + z^2/2
  // per step with z = dt c / m_D (c = c_D, or c_D |v| for quadratic drag), which
  // grows without bound once z > 2: the run would end in infinities.
  if (s.integrator == solvers::DropletIntegrator::kEuler || s.integrator == solvers::DropletIntegrator::kHeun) {
    const bool linear = s.droplet.drag_law == solvers::DragLaw::kLinear;
    const double rate = s.droplet.drag * (linear ? 1.0 : s.droplet_velocity.norm()) / s.droplet.mass;
    if (s.step * rate > 2.0) {
      droplet.fail(linear ? "drag" : "velocity",
                   fmt::format("the drag time m_D / c_D{} = {:.3g} s is shorter than time.step / 2 = {:.3g} s: "
                               "the explicit {} step is unstable; shorten time.step or check droplet.mass and droplet.drag",
                               linear ? "" : " |v|", 1.0 / rate, 0.5 * s.step, name_of(s.integrator, kIntegrators)));
    }
  }
  droplet.finish();

  Section laser = root.table("laser", true);
  s.max_power = laser.number("max_power", Range{0.0, 1e4, true, false}, "W");
  s.point_source = laser.choice("profile", {"gaussian", "point"}, "gaussian") == "point";
  if (s.point_source) {
    if (laser.has("radius")) laser.fail("radius", "applies to profile = \"gaussian\" only");
    laser.node("radius", false);
    s.beam.radius = 0.0;
  } else {
    s.beam.radius = laser.number("radius", Range{1e-7, 1.0}, "m");
  }
  laser.finish();

  Section gantry = root.table("gantry", false);
  s.gantry_dynamics = gantry.boolean("dynamics", false);
  if (s.gantry_dynamics) {
    s.gantry.mass = gantry.number("mass", Range{1e-6, 1e4}, "kg");
    s.gantry.friction = gantry.number("friction", Range{0.0, 1e6}, "N s/m");
    s.gantry.gain = gantry.number("gain", Range{1e-6, 1e6}, "N/A");
    s.gantry.max_current = gantry.number("max_current", Range{1e-6, 1e4}, "A");
    s.gantry.max_speed = gantry.number("max_speed", Range{1e-6, 100.0}, "m/s");
    s.position_gain = gantry.number("position_gain", Range{0.0, 1e9}, "1/s, 0 = 1/time.step", 0.0);
    s.gantry_position_given = gantry.has("position");
    if (s.gantry_position_given) {
      s.gantry_position = gantry.vec2("position", kAny, "m");
      if (!in_domain(s, s.gantry_position))
        gantry.fail("position", fmt::format("{} m lies outside the domain", fmt_vec(s.gantry_position)));
    }
  } else {
    for (const char* k : {"mass", "friction", "gain", "max_current", "max_speed", "position_gain"})
      if (gantry.has(k)) gantry.fail(k, "applies only with gantry.dynamics = true");
    // Without dynamics the start of the laser matters only to a closed loop
    // (an open-loop program places it itself).
    s.gantry_position_given = gantry.has("position");
    if (s.gantry_position_given && !root.has("mpc"))
      gantry.fail("position", "applies only with gantry.dynamics = true or an [mpc] section");
    if (s.gantry_position_given) {
      s.gantry_position = gantry.vec2("position", kAny, "m");
      if (!in_domain(s, s.gantry_position))
        gantry.fail("position", fmt::format("{} m lies outside the domain", fmt_vec(s.gantry_position)));
    }
  }
  gantry.finish();

  Section thermal = root.table("thermal", false);
  {
    const std::string model = thermal.choice("model", {"pulse_sum", "fe", "spectral", "modal"}, "pulse_sum");
    s.thermal_model = model == "fe"         ? ThermalModelType::kFe
                      : model == "spectral" ? ThermalModelType::kSpectral
                      : model == "modal"    ? ThermalModelType::kModal
                                            : ThermalModelType::kPulseSum;
    const bool mesh_domain = s.domain_shape != DomainShape::kRectangle;
    if (mesh_domain && (s.thermal_model == ThermalModelType::kPulseSum || s.thermal_model == ThermalModelType::kSpectral))
      thermal.fail("model", fmt::format("= \"{}\" needs the rectangle: on a {} domain use \"fe\" or \"modal\"", model,
                                        s.domain_shape == DomainShape::kDisc ? "disc" : "mesh"));
    if (s.wall == solvers::WallCondition::kRobin &&
        (s.thermal_model == ThermalModelType::kPulseSum || s.thermal_model == ThermalModelType::kSpectral))
      thermal.fail("model", fmt::format("= \"{}\" has no Robin wall (domain.wall = \"robin\"): use \"fe\" or \"modal\"", model));
  }
  if (s.thermal_model == ThermalModelType::kPulseSum) {
    s.quadrature = enum_of(thermal.choice("quadrature", names_of(kQuadratures, "left"), "left"),
                           kQuadratures);
    s.compression_tolerance =
        thermal.number("compression_tolerance", Range{0.0, 0.1}, "relative, 0 = exact", 0.0);
    for (const char* k : {"element_size", "load", "gradient", "modes", "time_step", "modal_cache"})
      if (thermal.has(k)) thermal.fail(k, "applies only with thermal.model = \"fe\", \"spectral\" or \"modal\"");
  } else {
    if (s.domain_shape == DomainShape::kRectangle) {
      s.fe.element_size = thermal.number("element_size", Range{1e-7, 1.0}, "m");
      solvers::RectMesh probe;
      std::string mesh_error;
      if (!solvers::RectMesh::Create(s.domain, s.fe.element_size, &probe, &mesh_error))
        thermal.fail("element_size", mesh_error);
      if (s.thermal_model == ThermalModelType::kModal || s.wall == solvers::WallCondition::kRobin) {
        // The rectangle of Q4 cells as a Mesh2D (the modal basis, the Robin wall).
        if (!(double(probe.nx() + 1) * double(probe.ny() + 1) <= 2e6))
          thermal.fail("element_size", "gives more than 2e6 nodes");
        auto mesh = std::make_shared<solvers::Mesh2D>();
        if (!solvers::Mesh2D::Rectangle(s.domain, s.fe.element_size, false, mesh.get(), &mesh_error))
          thermal.fail("element_size", mesh_error);
        s.mesh = std::move(mesh);
      }
    } else if (thermal.has("element_size")) {
      thermal.fail("element_size", "applies only to the rectangle: the disc's is domain.element_size, a mesh file's its own");
    }
    s.fe.load = thermal.choice("load", {"quadrature", "partition"}, "quadrature") == "partition"
                    ? solvers::FeLoadRule::kPartition
                    : solvers::FeLoadRule::kQuadrature;
    s.fe.gradient = thermal.choice("gradient", {"recovered", "element"}, "recovered") == "element"
                        ? solvers::FeGradient::kElement
                        : solvers::FeGradient::kRecovered;
    for (const char* k : {"quadrature", "compression_tolerance"})
      if (thermal.has(k)) thermal.fail(k, "applies only with thermal.model = \"pulse_sum\"");
    if (s.thermal_model == ThermalModelType::kSpectral) {
      s.modal_step = thermal.choice("time_step", {"crank_nicolson", "exponential"}, "crank_nicolson") == "exponential"
                         ? solvers::ModalStep::kExponential
                         : solvers::ModalStep::kCrankNicolson;
      const Vec2 none = Vec2::Zero();
      const Vec2 modes = thermal.vec2("modes", Range{0.0, 1e6}, "modes kept along x and y, 0 = all", &none);
      if (modes.x() != std::floor(modes.x()) || modes.y() != std::floor(modes.y()))
        thermal.fail("modes", "must be two whole numbers [mx, my] (0 = all)");
      s.modes_x = std::size_t(modes.x());
      s.modes_y = std::size_t(modes.y());
    } else if (s.thermal_model == ThermalModelType::kModal) {
      s.modal_step = thermal.choice("time_step", {"crank_nicolson", "exponential"}, "crank_nicolson") == "exponential"
                         ? solvers::ModalStep::kExponential
                         : solvers::ModalStep::kCrankNicolson;
      std::size_t unknowns = 0;
      for (std::size_t i = 0; i < s.mesh->node_count(); ++i)
        unknowns += s.wall == solvers::WallCondition::kRobin || !s.mesh->on_boundary(i);
      const long modes = thermal.integer("modes", 0, 1'000'000, 0);
      if (modes == 0 && unknowns > 4000)
        thermal.fail("modes", fmt::format("= 0 (all) on a mesh of {} unknowns needs a dense eigensolve of O(n^3); "
                                          "ask for the lowest few hundred or thousand modes", unknowns));
      if (modes > 0 && std::size_t(modes) > unknowns)
        thermal.fail("modes", fmt::format("= {} exceeds the mesh's {} unknowns (0 = all)", modes, unknowns));
      if (modes > 0 && std::size_t(modes) < unknowns && unknowns > 2500 && std::size_t(2 * modes + 1) > unknowns)
        thermal.fail("modes", fmt::format("= {} of {} unknowns: at most {} (the Lanczos solver), or 0 for all",
                                          modes, unknowns, (unknowns - 1) / 2));
      if (double(modes == 0 ? unknowns : std::size_t(modes)) * double(unknowns) * 8.0 > 8e9)
        thermal.fail("modes", "the modes would take more than 8 GB");
      s.modes = std::size_t(modes);
      s.modal_cache = thermal.boolean("modal_cache", true);
      s.modal_forecast_load_interpolated =
          thermal.choice("forecast_load", {"interpolated", "exact"}, "interpolated") == "interpolated";
    } else {
      for (const char* k : {"modes", "time_step", "modal_cache", "forecast_load"})
        if (thermal.has(k)) thermal.fail(k, "applies only with thermal.model = \"spectral\" or \"modal\"");
    }
    // The FE model's forecast on a mesh (MeshFeForecastKind).
    const bool mesh_fe = s.thermal_model == ThermalModelType::kFe && s.mesh;
    if (thermal.has("forecast")) {
      if (!mesh_fe)
        thermal.fail("forecast", "applies only with thermal.model = \"fe\" on a disc or mesh domain (or a Robin rectangle)");
      s.fe_local_forecast = thermal.choice("forecast", {"cholmod", "local"}, "cholmod") == "local";
    }
    for (const char* k : {"forecast_window", "forecast_spacing", "forecast_tolerance"})
      if (thermal.has(k) && !s.fe_local_forecast) thermal.fail(k, "applies only with thermal.forecast = \"local\"");
    if (s.fe_local_forecast) {
      if (s.point_source)
        thermal.fail("forecast", "= \"local\" needs laser.profile = \"gaussian\": the heat window's lattice cannot "
                                 "resolve a point source's field (use \"cholmod\")");
      solvers::HeatWindowOptions& w = s.forecast_window;
      w.trusted = thermal.number("forecast_window", Range{0.0, 0.05}, "m, half-width of the square the droplet's "
                                 "forecast may reach; 0 = 7 mm per second of mpc.horizon, at least 3 mm", w.trusted);
      w.spacing = thermal.number("forecast_spacing", Range{1e-6, 1e-2}, "m, the heat window's lattice", w.spacing);
      if (w.spacing > 0.25 * s.beam.radius)
        thermal.fail("forecast_spacing", fmt::format("= {} m is coarser than r_L / 4 = {} m: the lattice would not "
                                                     "resolve the beam's field (error ~2 % of its peak at r_L / 2)",
                                                     w.spacing, 0.25 * s.beam.radius));
      w.tolerance = thermal.number("forecast_tolerance", Range{1e-12, 0.1}, "of max |w|, the window's bound",
                                   w.tolerance);
    }
    if (s.thermal_model != ThermalModelType::kModal && thermal.has("modal_cache"))
      thermal.fail("modal_cache", "applies only with thermal.model = \"modal\"");
  }
  thermal.finish();

  s.has_mpc = root.has("mpc");
  if (s.has_mpc) {
    if (root.has("program")) root.fail("program", "a scenario has either [program] (open loop) or [mpc] (closed loop), not both");
    read_path(root, file, s);
    read_mpc(root, s);
    if (s.fe_local_forecast) {
      // What one forecast's heat windows hold: the lattice's fields at every
      // knot, times the windows a forecast may build.
      solvers::HeatWindowOptions w = s.forecast_window;
      w.feature_length = 0.5 * s.beam.radius;
      const solvers::HeatWindow::Layout l =
          solvers::HeatWindow::layout(s.liquid.diffusivity(), s.mpc.horizon, s.mpc.step, w);
      const double bytes = l.bytes() * double(w.windows);
      if (!(bytes <= 1e9))
        thermal.fail("forecast_spacing",
                     fmt::format("with mpc.horizon = {} s and mpc.step = {} s gives heat windows of {} x {} nodes at "
                                 "{} knots, {:.1f} GB for the {} windows of a forecast (at most 1 GB): a coarser "
                                 "forecast_spacing, a smaller forecast_window or a shorter horizon",
                                 s.mpc.horizon, s.mpc.step, l.n, l.n, l.knots, bytes / 1e9, w.windows));
    }
    root.node("program", false);
  } else {
    if (root.has("path")) root.fail("path", "applies only with an [mpc] section");
    read_program(root, file, s);
    root.node("mpc", false);
    root.node("path", false);
  }

  s.has_hardware = root.has("hardware");
  {
    Section h = root.table("hardware", false);
    HardwareSpec& g = s.hardware;
    g.dialect = h.choice("dialect", {"auto", "grbl", "marlin"}, "auto");
    g.work_area_given = h.has("work_area");
    if (g.work_area_given) {
      const auto corners = h.vec2_list("work_area", "m: [[x0, y0], [x1, y1]]", 2);
      if (corners.size() != 2 || !(corners[0].array() < corners[1].array()).all())
        h.fail("work_area", "must be [[x0, y0], [x1, y1]] with x0 < x1 and y0 < y1 (m)");
      g.work_area = {corners[0], corners[1]};
    } else {
      h.node("work_area", false);
      g.work_area = s.domain;
    }
    g.clamp_targets = h.boolean("clamp_targets", false);
    g.axes = h.string("axes", std::string());
    if (!g.axes.empty() && (g.axes.size() != 2 || g.axes.find_first_not_of("XYZ") != std::string::npos ||
                            g.axes[0] == g.axes[1]))
      h.fail("axes", "must be two different controller axes, e.g. \"XY\" (GRBL) or \"XZ\" (the EvoBot)");
    const Vec2 unit(1e3, 1e3), zero = Vec2::Zero();
    g.axis_scale = h.vec2("axis_scale", Range{-1e9, 1e9}, "controller units per m, e.g. [1000, -1000]", &unit);
    if (std::abs(g.axis_scale.x()) < 1e-6 || std::abs(g.axis_scale.y()) < 1e-6)
      h.fail("axis_scale", "must not be 0 (|scale| >= 1e-6 controller units per m)");
    g.axis_offset = h.vec2("axis_offset", Range{-1e9, 1e9}, "controller units at x = y = 0", &zero);
    g.laser = h.has("laser") ? h.choice("laser", {"m3", "m4", "m42", "m286"}) : (h.node("laser", false), std::string());
    g.laser_pin = int(h.integer("laser_pin", 0, 255, 9));
    g.feed = h.number("feed", Range{1e-3, 1e6}, "mm/min", 30000.0);
    g.target_deadline = h.number("target_deadline", Range{1e-3, 10.0, false, true}, "s", 0.15);
    g.response_timeout = h.number("response_timeout", Range{1e-3, 10.0, false, true}, "s", 0.08);
    g.max_still_on = h.number("max_still_on", Range{1e-3, 3600.0, false, true}, "s", 5.0);
    h.finish();
  }

  s.has_ocp = root.has("ocp");
  if (s.has_ocp)
    read_ocp(root, s);
  else
    root.node("ocp", false);

  Section output = root.table("output", false);
  s.snapshot_interval = output.number("snapshot_interval", Range{0.0, 1e7}, "s, 0 = none", 0.0);
  if (s.snapshot_interval > 0.0 && s.snapshot_interval < s.step * (1 - 1e-9))
    output.fail("snapshot_interval", fmt::format("= {} s is shorter than time.step = {} s: at most one "
                                                 "snapshot per step (0 = none)", s.snapshot_interval, s.step));
  s.record_every = output.integer("record_every", 1, 1000000, 1);
  if (output.has("snapshot_grid")) {
    const Vec2 g = output.vec2("snapshot_grid", Range{2.0, 2000.0}, "points along x and y");
    if (g.x() != std::floor(g.x()) || g.y() != std::floor(g.y()))
      output.fail("snapshot_grid", "must be two whole numbers of points [nx, ny] in [2, 2000]");
    s.snapshot_nx = static_cast<std::size_t>(g.x());
    s.snapshot_ny = static_cast<std::size_t>(g.y());
  } else {
    output.node("snapshot_grid", false);
  }
  output.finish();

  root.finish();
}

}  // namespace

bool ProgramSpec::operator==(const ProgramSpec& o) const {
  auto same_samples = [](const std::vector<mpc::LaserSample>& a, const std::vector<mpc::LaserSample>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i)
      if (a[i].time != b[i].time || a[i].position != b[i].position || a[i].power != b[i].power)
        return false;
    return true;
  };
  return type == o.type && power == o.power && on == o.on && off == o.off &&
         position == o.position && start == o.start && velocity == o.velocity && stop == o.stop &&
         points == o.points && speed == o.speed && start_time == o.start_time && file == o.file &&
         same_samples(samples, o.samples);
}

bool Scenario::operator==(const Scenario& o) const {
  return name == o.name && description == o.description && liquid == o.liquid &&
         droplet == o.droplet && droplet_position == o.droplet_position &&
         droplet_velocity == o.droplet_velocity && integrator == o.integrator &&
         point_source == o.point_source && beam == o.beam && max_power == o.max_power &&
         gantry_dynamics == o.gantry_dynamics && gantry == o.gantry &&
         gantry_position_given == o.gantry_position_given &&
         gantry_position == o.gantry_position && position_gain == o.position_gain &&
         domain.lower == o.domain.lower && domain.upper == o.domain.upper &&
         stop_at_boundary == o.stop_at_boundary &&
         duration == o.duration && step == o.step && thermal_model == o.thermal_model &&
         quadrature == o.quadrature && compression_tolerance == o.compression_tolerance &&
         fe.element_size == o.fe.element_size && fe.load == o.fe.load &&
         fe.gradient == o.fe.gradient && modal_step == o.modal_step && modes_x == o.modes_x &&
         modes_y == o.modes_y && modes == o.modes && modal_cache == o.modal_cache &&
         modal_forecast_load_interpolated == o.modal_forecast_load_interpolated &&
         fe_local_forecast == o.fe_local_forecast &&
         (!fe_local_forecast || (forecast_window.trusted == o.forecast_window.trusted &&
                                 forecast_window.spacing == o.forecast_window.spacing &&
                                 forecast_window.tolerance == o.forecast_window.tolerance)) &&
         domain_shape == o.domain_shape && disc_centre == o.disc_centre && disc_radius == o.disc_radius &&
         disc_element_size == o.disc_element_size && disc_wall_element_size == o.disc_wall_element_size &&
         disc_fine_radius == o.disc_fine_radius && mesh_scale == o.mesh_scale &&
         (domain_shape != DomainShape::kMesh ||
          std::filesystem::absolute(mesh_path).lexically_normal() == std::filesystem::absolute(o.mesh_path).lexically_normal()) &&
         wall == o.wall && wall_heat_transfer == o.wall_heat_transfer &&
         has_mpc == o.has_mpc && (has_mpc ? mpc == o.mpc && path == o.path : program == o.program) &&
         has_hardware == o.has_hardware && (!has_hardware || hardware == o.hardware) &&
         has_ocp == o.has_ocp && (!has_ocp || ocp == o.ocp) &&
         snapshot_interval == o.snapshot_interval && snapshot_nx == o.snapshot_nx &&
         snapshot_ny == o.snapshot_ny && record_every == o.record_every;
}

std::string ScenarioError::what() const {
  std::string out = file;
  if (line > 0) out += fmt::format(":{}", line);
  out += ": ";
  if (!key.empty()) out += key + ": ";
  return out + message;
}

bool parse_scenario(const std::string& text, const std::string& file, Scenario* scenario,
                    ScenarioError* error) {
  Scenario s;
  std::string clean;  // text with the comments' non-ASCII bytes as '?'
  {
    int line = 0;
    std::string message;
    if (!check_structure(text, &clean, &line, &message)) {
      *error = {file, line, "", "refused before parsing: " + message};
      return false;
    }
  }
  try {
    toml::table doc = toml::parse(clean, file);
    read(doc, file, s);
  } catch (const toml::parse_error& e) {
    *error = {file, static_cast<int>(e.source().begin.line), "",
              fmt::format("not valid TOML: {}", e.description())};
    return false;
  } catch (const Invalid& e) {
    *error = {file, e.line, e.key, e.message};
    return false;
  }
  *scenario = std::move(s);
  return true;
}

bool load_scenario(const std::string& path, Scenario* scenario, ScenarioError* error,
                   std::string* text) {
  std::string content, why;
  if (!read_input_file(path, kMaxScenarioBytes, &content, &why)) {
    *error = {path, 0, "", "the scenario file " + why};
    return false;
  }
  if (text) *text = content;
  return parse_scenario(content, path, scenario, error);
}

template <class Line, class Num, class Vec, class Str>
static void append_mpc_toml(const Scenario& s, Line line, Num num, Vec vec, Str str) {
  const PathSpec& p = s.path;
  line("\n[path]");
  if (p.file.empty()) {
    std::string pts;
    for (const auto& x : p.points) pts += (pts.empty() ? "" : ", ") + vec(x);
    line("points = [" + pts + "]  # m");
  } else {
    line("file = " + str(p.file));
  }
  line("fillet_radius = " + num(p.fillet_radius) + "  # m");
  const MpcSpec& m = s.mpc;
  line("\n[mpc]");
  line("strategy = " + str(name_of(m.strategy, kStrategies)));
  if (m.strategy == MpcStrategy::kAnalytical) line(fmt::format("pulses = {}  # N_L*", m.pulses));
  line("horizon = " + num(m.horizon) + "  # T_horiz, s");
  line("step = " + num(m.step) + "  # dt_MPC, s");
  line("period = " + num(m.period) + "  # T_MPC, s");
  line("power = " + num(m.power) + "  # p_L, W");
  line(std::string("optimize_power = ") + (m.optimize_power ? "true" : "false"));
  line("objective = " + str(name_of(m.objective, kObjectives)));
  line("lateral_weight = " + num(m.lateral_weight) + "  # omega_n, 1/(m s)");
  if (m.target >= 0.0) line("target = " + num(m.target) + "  # m");
  line("target_scale = " + num(m.target_scale) + "  # m");
  if (std::isfinite(m.temperature_limit)) line("temperature_limit = " + num(m.temperature_limit) + "  # K");
  line("temperature_weight = " + num(m.temperature_weight) + "  # m/(K^2 s)");
  line("domain_weight = " + num(m.domain_weight) + "  # 1/(m s)");
  line("bounds = " + str(name_of(m.bounds, kBounds)));
  line("bounds_margin = " + num(m.bounds_margin) + "  # m");
  line(std::string("warm_start = ") + (m.warm_start ? "true" : "false"));
  line("integrator = " + str(name_of(m.integrator, kIntegrators)));
  line(std::string("reuse_corrector_gradient = ") + (m.reuse_corrector_gradient ? "true" : "false"));
  line("curvilinear = " + str(name_of(m.curvilinear, kCurvilinear)));
  line(fmt::format("threads = {}", m.threads));
  line(std::string("stop_at_path_end = ") + (m.stop_at_path_end ? "true" : "false"));
  if (m.spot_motion != mpc::SpotMotion::kInstant) {
    line("spot_motion = " + str(name_of(m.spot_motion, kSpotMotions)));
    if (m.spot_motion == mpc::SpotMotion::kTrapezoid) {
      line("spot_feed = " + num(m.spot_feed) + "  # m/s");
      line("spot_acceleration = " + num(m.spot_acceleration) + "  # m/s^2");
    }
    line(fmt::format("spot_transit_steps = {}  # steps of dt_MPC", m.spot_transit_steps));
  }
  line("parametrisation = " + str(name_of(m.parametrisation, kParametrisations)));
  if (m.parametrisation == mpc::ControlParametrisation::kBlocks) {
    line(fmt::format("blocks = {}  # N_c", m.blocks));
    line("block_length = " + num(m.block_length) + "  # s");
    line(std::string("block_power = ") + (m.block_power ? "true" : "false"));
  }
  line("deadline = " + num(m.deadline) + "  # fraction of T_MPC");
  line("corridor = " + num(m.corridor) + "  # n_max, m");
  line("corridor_weight = " + num(m.corridor_weight) + "  # omega_c, 1/s");
  line("corridor_margin = " + num(m.corridor_margin) + "  # m");
  line("speed_weight = " + num(m.speed_weight) + "  # omega_v, s/m");
  line("terminal_speed_weight = " + num(m.terminal_speed_weight) + "  # omega_N, s^2/m");
  line("slow_weight = " + num(m.slow_weight) + "  # omega_u, s/m");
  line("heading_weight = " + num(m.heading_weight) + "  # omega_psi, s/m");
  line("progress_window = " + num(m.progress_window) + "  # m");
  line("progress_backtrack = " + num(m.progress_backtrack) + "  # m");
  if (m.objective == mpc::TrackingObjective::kHold) {
    if (m.hold_point_given) line("hold_point = " + vec(m.hold_point) + "  # m");
    line("hold_from = " + num(m.hold_from) + "  # s");
  }
  line("\n[mpc.search]");
  line("poll = " + str(name_of(m.poll, kPolls)));
  line("poll_order = " + str(name_of(m.poll_order, kPollOrders)));
  line(std::string("complete_poll = ") + (m.complete_poll ? "true" : "false"));
  line("search = " + str(name_of(m.search, kSearches)));
  line(std::string("complete_search = ") + (m.complete_search ? "true" : "false"));
  line(fmt::format("search_points = {}", m.search_points));
  line("initial_mesh_size = " + num(m.initial_mesh_size) + "  # m");
  line("tol_mesh = " + num(m.tol_mesh) + "  # m");
  line("tol_x = " + num(m.tol_x) + "  # m");
  line("tol_fun = " + num(m.tol_fun) + "  # m");
  line(fmt::format("max_iterations = {}", m.max_iterations));
  line(fmt::format("max_function_evaluations = {}", m.max_function_evaluations));
  line(std::string("cache = ") + (m.cache ? "true" : "false"));
  // The path-following keys (printed in [mpc]'s continuation tables; the
  // [mpc] keys proper go in their own table header to stay valid TOML).
  line("\n[mpc.global]");
  line(std::string("enabled = ") + (m.global.enabled ? "true" : "false"));
  line(fmt::format("rings = {}", m.global.rings));
  line(fmt::format("angles = {}", m.global.angles));
  line("inner_radius = " + num(m.global.inner_radius) + "  # m");
  line("outer_radius = " + num(m.global.outer_radius) + "  # m");
  line(fmt::format("starts = {}", m.global.starts));
  line("\n[mpc.speed]");
  line("max_speed = " + num(m.speed.max_speed) + "  # m/s");
  line("lateral_acceleration = " + num(m.speed.lateral_acceleration) + "  # m/s^2");
  line("braking = " + num(m.speed.braking) + "  # m/s^2");
  line("corner_window = " + num(m.speed.corner_window) + "  # m");
  line("end_speed = " + num(m.speed.end_speed) + "  # m/s");
  if (m.has_mismatch) {
    line("\n[mpc.mismatch]");
    line("drag = " + num(m.drag_scale));
    line("thermal_gain = " + num(m.gain_scale));
    line("laser_radius = " + num(m.radius_scale));
    line("position_noise = " + num(m.position_noise) + "  # m");
    line(fmt::format("seed = {}", m.noise_seed));
    line("observer_position_gain = " + num(m.observer_position_gain));
    line("observer_velocity_gain = " + num(m.observer_velocity_gain));
  }
}

std::vector<std::string> scenario_inputs(const Scenario& s, const std::string& file) {
  std::vector<std::string> out{file};
  const auto base = std::filesystem::path(file).parent_path();
  if (!s.has_mpc && s.program.type == ProgramType::kCsv) out.push_back((base / s.program.file).string());
  if (s.has_mpc && !s.path.file.empty()) out.push_back((base / s.path.file).string());
  if (s.domain_shape == DomainShape::kMesh) out.push_back(s.mesh_path);
  return out;
}

std::string to_toml(const Scenario& s) {
  std::string o;
  auto line = [&o](const std::string& l) { o += l + "\n"; };
  auto num = [](double v) { return fmt::format("{}", v); };
  auto vec = [](const Vec2& v) { return fmt::format("[{}, {}]", v.x(), v.y()); };
  auto str = [](const std::string& v) {
    std::string q = "\"";
    for (char c : v) {
      if (c == '"' || c == '\\') q += '\\';
      if (c == '\n') { q += "\\n"; continue; }
      // TOML forbids raw control characters in a basic string: escape them.
      if ((static_cast<unsigned char>(c) < 0x20 && c != '\t') || c == 0x7f) {
        q += fmt::format("\\u{:04X}", static_cast<unsigned char>(c));
        continue;
      }
      q += c;
    }
    return q + "\"";
  };
  line("# marangoni scenario (SI units: m, s, W, K, kg)");
  line("[meta]");
  line("name = " + str(s.name));
  line("description = " + str(s.description));
  line("\n[liquid]");
  line("density = " + num(s.liquid.density) + "        # rho, kg/m^3");
  line("specific_heat = " + num(s.liquid.specific_heat) + "  # c_p, J/(kg K)");
  line("conductivity = " + num(s.liquid.conductivity) + "   # k, W/(m K)");
  line("thickness = " + num(s.liquid.thickness) + "      # l_z, m");
  line("absorption = " + num(s.liquid.absorption) + "     # beta, 1/m (2.11)");
  line("\n[droplet]");
  line("mass = " + num(s.droplet.mass) + "           # m_D, kg");
  line("thermal_gain = " + num(s.droplet.thermal_gain) + "  # b_D, N m/K");
  line("drag = " + num(s.droplet.drag) + "           # c_D");
  line("drag_law = " + str(name_of(s.droplet.drag_law, kDragLaws)));
  line("position = " + vec(s.droplet_position) + "  # m");
  line("velocity = " + vec(s.droplet_velocity) + "  # m/s");
  line("integrator = " + str(name_of(s.integrator, kIntegrators)));
  line("\n[laser]");
  line("max_power = " + num(s.max_power) + "  # W");
  line(std::string("profile = ") + (s.point_source ? "\"point\"" : "\"gaussian\""));
  if (!s.point_source) line("radius = " + num(s.beam.radius) + "  # r_L, m");
  line("\n[gantry]");
  line(std::string("dynamics = ") + (s.gantry_dynamics ? "true" : "false"));
  if (s.gantry_dynamics) {
    line("mass = " + num(s.gantry.mass) + "         # m_L, kg");
    line("friction = " + num(s.gantry.friction) + "     # c_L, N s/m");
    line("gain = " + num(s.gantry.gain) + "        # b_L, N/A");
    line("max_current = " + num(s.gantry.max_current) + "  # A");
    line("max_speed = " + num(s.gantry.max_speed) + "    # m/s");
    line("position_gain = " + num(s.position_gain) + "  # 1/s, 0 = 1/time.step");
  }
  if (s.gantry_position_given) line("position = " + vec(s.gantry_position) + "  # m");
  line("\n[domain]");
  if (s.domain_shape == DomainShape::kRectangle) {
    line("x = " + vec({s.domain.lower.x(), s.domain.upper.x()}) + "  # m");
    line("y = " + vec({s.domain.lower.y(), s.domain.upper.y()}) + "  # m");
  } else if (s.domain_shape == DomainShape::kDisc) {
    line("shape = \"disc\"");
    line("centre = " + vec(s.disc_centre) + "  # m");
    line("radius = " + num(s.disc_radius) + "  # m");
    line("element_size = " + num(s.disc_element_size) + "  # m");
    line("wall_element_size = " + num(s.disc_wall_element_size) + "  # m");
    line("fine_radius = " + num(s.disc_fine_radius) + "  # m");
  } else {
    line("shape = \"mesh\"");
    // Absolute: the TOML is read back from an archive, not beside the scenario.
    line("file = " + str(std::filesystem::absolute(s.mesh_path).lexically_normal().string()));
    line("scale = " + num(s.mesh_scale) + "  # m per mesh unit");
  }
  if (s.wall == solvers::WallCondition::kRobin) {
    line("wall = \"robin\"");
    line("wall_heat_transfer = " + num(s.wall_heat_transfer) + "  # W/(m^2 K)");
  }
  line(std::string("stop_at_boundary = ") + (s.stop_at_boundary ? "true" : "false"));
  line("\n[time]");
  line("duration = " + num(s.duration) + "  # s");
  line("step = " + num(s.step) + "      # s");
  line("\n[thermal]");
  if (s.thermal_model == ThermalModelType::kPulseSum) {
    line("model = \"pulse_sum\"");
    line("quadrature = " + str(name_of(s.quadrature, kQuadratures)));
    line("compression_tolerance = " + num(s.compression_tolerance) + "  # relative, 0 = exact");
  } else {
    line(s.thermal_model == ThermalModelType::kFe      ? "model = \"fe\""
         : s.thermal_model == ThermalModelType::kModal ? "model = \"modal\""
                                                        : "model = \"spectral\"");
    if (s.domain_shape == DomainShape::kRectangle) line("element_size = " + num(s.fe.element_size) + "  # m");
    line(std::string("load = ") + (s.fe.load == solvers::FeLoadRule::kPartition ? "\"partition\"" : "\"quadrature\""));
    line(std::string("gradient = ") + (s.fe.gradient == solvers::FeGradient::kElement ? "\"element\"" : "\"recovered\""));
    if (s.thermal_model == ThermalModelType::kFe && s.fe_local_forecast) {
      line("forecast = \"local\"");
      line("forecast_window = " + num(s.forecast_window.trusted) + "  # m, 0 = 7 mm per second of mpc.horizon, at least 3 mm");
      line("forecast_spacing = " + num(s.forecast_window.spacing) + "  # m");
      line("forecast_tolerance = " + num(s.forecast_window.tolerance) + "  # of max |w|");
    }
    if (s.thermal_model == ThermalModelType::kSpectral) {
      line(std::string("time_step = ") + (s.modal_step == solvers::ModalStep::kExponential ? "\"exponential\"" : "\"crank_nicolson\""));
      line(fmt::format("modes = [{}, {}]  # 0 = all", s.modes_x, s.modes_y));
    }
    if (s.thermal_model == ThermalModelType::kModal) {
      line(std::string("time_step = ") + (s.modal_step == solvers::ModalStep::kExponential ? "\"exponential\"" : "\"crank_nicolson\""));
      line(fmt::format("modes = {}  # 0 = all", s.modes));
      line(std::string("modal_cache = ") + (s.modal_cache ? "true" : "false"));
      line(std::string("forecast_load = ") + (s.modal_forecast_load_interpolated ? "\"interpolated\"" : "\"exact\""));
    }
  }
  if (s.has_mpc) {
    append_mpc_toml(s, line, num, vec, str);
  } else {
  line("\n[program]");
  const ProgramSpec& g = s.program;
  line("type = " + str(name_of(g.type, kPrograms)));
  line("power = " + num(g.power) + "  # W");
  line("on = " + num(g.on) + "  # s");
  if (std::isfinite(g.off)) line("off = " + num(g.off) + "  # s");
  switch (g.type) {
    case ProgramType::kFixed: line("position = " + vec(g.position) + "  # m"); break;
    case ProgramType::kLine:
      line("start = " + vec(g.start) + "  # m");
      line("velocity = " + vec(g.velocity) + "  # m/s");
      if (std::isfinite(g.stop)) line("stop = " + num(g.stop) + "  # s");
      break;
    case ProgramType::kWaypoints: {
      std::string pts;
      for (const auto& p : g.points) pts += (pts.empty() ? "" : ", ") + vec(p);
      line("points = [" + pts + "]  # m");
      line("speed = " + num(g.speed) + "  # m/s");
      line("start = " + num(g.start_time) + "  # s");
      break;
    }
    case ProgramType::kCsv: line("file = " + str(g.file)); break;
  }
  }
  if (s.has_hardware) {
    const HardwareSpec& h = s.hardware;
    line("\n[hardware]");
    line("dialect = " + str(h.dialect));
    if (h.work_area_given)
      line("work_area = [" + vec(h.work_area.lower) + ", " + vec(h.work_area.upper) + "]  # m");
    line(std::string("clamp_targets = ") + (h.clamp_targets ? "true" : "false"));
    if (!h.axes.empty()) line("axes = " + str(h.axes));
    line("axis_scale = " + vec(h.axis_scale) + "  # controller units per m");
    line("axis_offset = " + vec(h.axis_offset));
    if (!h.laser.empty()) line("laser = " + str(h.laser));
    line(fmt::format("laser_pin = {}", h.laser_pin));
    line("feed = " + num(h.feed) + "  # mm/min");
    line("target_deadline = " + num(h.target_deadline) + "  # s");
    line("response_timeout = " + num(h.response_timeout) + "  # s");
    line("max_still_on = " + num(h.max_still_on) + "  # s");
  }
  if (s.has_ocp) {
    const OcpSpec& g = s.ocp;
    line("\n[ocp]");
    line("target = " + vec(g.target) + "  # m");
    line(std::string("final_velocity = ") + (g.final_velocity_zero ? "\"zero\"" : "\"free\""));
    line(std::string("scheme = ") + (g.trapezoid ? "\"trapezoid\"" : "\"euler\""));
    line(fmt::format("nodes = {}", g.nodes));
    line("power = " + num(g.power) + "  # W");
    line("control_weight = " + num(g.control_weight) + "  # s/A^2");
    line("velocity_weight = " + num(g.velocity_weight) + "  # s^3/m^2");
    line("max_laser_travel = " + num(g.max_laser_travel) + "  # m");
    line("min_final_time = " + num(g.min_final_time) + "  # s");
    line("max_final_time = " + num(g.max_final_time) + "  # s");
    line("guess_step = " + num(g.guess_step) + "  # s");
    line("guess_duration = " + num(g.guess_duration) + "  # s");
    line("arrival_tolerance = " + num(g.arrival_tolerance) + "  # m");
    line(fmt::format("max_iterations = {}", g.max_iterations));
    line("tolerance = " + num(g.tolerance));
    line("constraint_tolerance = " + num(g.constraint_tolerance));
    line("mu_init = " + num(g.mu_init));
    line(fmt::format("substeps = {}", g.substeps));
  }
  line("\n[output]");
  line("snapshot_interval = " + num(s.snapshot_interval) + "  # s, 0 = none");
  line(fmt::format("snapshot_grid = [{}, {}]", s.snapshot_nx, s.snapshot_ny));
  line(fmt::format("record_every = {}", s.record_every));
  return o;
}

bool in_domain(const Scenario& s, const Vec2& x) {
  return s.domain.contains(x) && (!s.mesh || s.mesh->contains(x));
}

std::string modal_cache_dir() {
  if (const char* d = std::getenv("MARANGONI_CACHE"); d && *d) return d;
  if (const char* d = std::getenv("XDG_CACHE_HOME"); d && *d) return (std::filesystem::path(d) / "marangoni").string();
  if (const char* d = std::getenv("HOME"); d && *d) return (std::filesystem::path(d) / ".cache" / "marangoni").string();
  return "";
}

namespace {

// One eigensolve per mesh and parameters in a process (the plant's model, the
// MPC's model plant, `budget`'s copies share it); the disk cache across runs.
std::shared_ptr<const solvers::ModalBasis> shared_basis(const Scenario& s, const solvers::MeshSpace& space,
                                                        std::string* error) {
  static std::mutex mutex;
  static std::map<std::tuple<const solvers::Mesh2D*, int, double, std::size_t>, std::shared_ptr<const solvers::ModalBasis>> memo;
  const double ratio = s.wall_heat_transfer / s.liquid.conductivity;
  const auto key = std::make_tuple(s.mesh.get(), int(s.wall), ratio, s.modes);
  std::lock_guard lock(mutex);
  if (auto it = memo.find(key); it != memo.end()) return it->second;
  solvers::ModalBasisOptions o;
  o.modes = s.modes;
  if (s.modal_cache) o.cache_dir = modal_cache_dir();
  auto basis = solvers::compute_modal_basis(space, ratio, o, nullptr, error);
  if (basis) memo.emplace(key, basis);
  return basis;
}

}  // namespace

std::unique_ptr<solvers::ThermalModel> make_thermal_model(const Scenario& s, std::string* warning) {
  if ((s.thermal_model == ThermalModelType::kFe && s.mesh) || s.thermal_model == ThermalModelType::kModal) {
    std::string error;
    if (s.thermal_model == ThermalModelType::kFe) {
      solvers::MeshFeOptions o;
      o.load = s.fe.load;
      o.gradient = s.fe.gradient;
      o.wall = s.wall;
      o.wall_heat_transfer = s.wall_heat_transfer;
      if (s.fe_local_forecast) o.forecast = solvers::MeshFeForecastKind::kLocal;
      o.window = s.forecast_window;
      auto fe = solvers::MeshFeThermalModel::Create(s.liquid, s.beam, s.mesh, o, &error);
      if (!fe) throw std::runtime_error("the FE model on the mesh: " + error);
      if (warning) *warning = fe->warning();
      return fe;
    }
    solvers::ModalOptions o;
    o.load = s.fe.load;
    o.gradient = s.fe.gradient;
    o.wall = s.wall;
    o.wall_heat_transfer = s.wall_heat_transfer;
    o.time_step = s.modal_step;
    o.truncation_estimate = false;  // tests and `marangoni bench` measure it
    o.interpolated_forecast_load = s.modal_forecast_load_interpolated;
    const solvers::MeshSpace space(s.mesh, s.wall);
    auto basis = shared_basis(s, space, &error);
    if (!basis) throw std::runtime_error("the modal basis: " + error);
    auto m = solvers::ModalThermalModel::Create(s.liquid, s.beam, space, std::move(basis), o, &error);
    if (!m) throw std::runtime_error("the modal model: " + error);
    // The forecast's load table is setup, like the eigenpairs: built here, not in the first solve.
    if (o.interpolated_forecast_load && s.has_mpc) m->interpolated_modal_load(s.mesh->nodes()[0]);
    if (warning && s.beam.radius > 0.0 && s.mesh->max_edge() > s.beam.radius)
      *warning = "the mesh has edges longer than the beam radius r_L: where the laser crosses them the "
                 "Gaussian load is under-resolved";
    return m;
  }
  if (s.thermal_model == ThermalModelType::kFe) {
    std::string error;
    auto fe = solvers::FeThermalModel::Create(s.liquid, s.beam, s.domain, s.fe, &error);
    if (fe && warning) *warning = fe->summary().warning;
    return fe;  // the mesh was validated with the scenario
  }
  if (s.thermal_model == ThermalModelType::kSpectral) {
    solvers::SpectralOptions o;
    o.element_size = s.fe.element_size;
    o.load = s.fe.load;
    o.gradient = s.fe.gradient;
    o.time_step = s.modal_step;
    o.modes_x = s.modes_x;
    o.modes_y = s.modes_y;
    std::string error;
    return solvers::SpectralThermalModel::Create(s.liquid, s.beam, s.domain, o, &error);
  }
  solvers::PulseSumOptions options;
  options.quadrature = s.quadrature;
  options.compression_tolerance = s.compression_tolerance;
  return std::make_unique<solvers::PulseSumModel>(s.liquid, s.beam, options);
}

std::unique_ptr<mpc::Controller> make_program(const Scenario& s) {
  const ProgramSpec& g = s.program;
  const mpc::PowerWindow power{g.power, g.on, g.off};
  switch (g.type) {
    case ProgramType::kFixed: return std::make_unique<mpc::FixedSpotProgram>(g.position, power);
    case ProgramType::kLine:
      return std::make_unique<mpc::StraightLineProgram>(g.start, g.velocity, g.stop, power);
    case ProgramType::kWaypoints:
      return std::make_unique<mpc::WaypointProgram>(mpc::Polyline(g.points), g.speed, g.start_time,
                                                    power);
    case ProgramType::kCsv: return std::make_unique<mpc::TableProgram>(g.samples);
  }
  return nullptr;
}

mpc::ReferencePath make_path(const Scenario& s) {
  mpc::ReferencePath path;
  std::string error;
  mpc::ReferencePath::Create(s.path.points, s.path.fillet_radius, &path, &error);  // validated
  return path;
}

mpc::TrackingMpcOptions make_mpc_options(const Scenario& s) {
  const MpcSpec& m = s.mpc;
  mpc::TrackingMpcOptions o;
  o.horizon = m.horizon;
  o.step = m.step;
  o.period = m.period;
  o.power = m.power;
  o.optimize_power = m.optimize_power;
  // (4.51) fires for T_MPC; the analytical strategy N_L* pulses of dt_MPC (§4.4.1).
  o.laser_on = m.strategy == MpcStrategy::kAnalytical ? m.pulses * m.step : m.period;
  o.integrator = m.integrator;
  o.reuse_corrector_gradient = m.reuse_corrector_gradient;
  o.curvilinear = m.curvilinear;
  o.cost.objective = m.objective;
  o.cost.lateral_weight = m.lateral_weight;
  o.cost.target = m.target;
  o.cost.target_scale = m.target_scale;
  o.cost.temperature_limit = m.temperature_limit;
  o.cost.temperature_weight = m.temperature_weight;
  o.cost.domain_weight = m.domain_weight;
  o.bounds = m.bounds;
  o.bounds_margin = m.bounds_margin;
  o.warm_start = m.warm_start;
  o.threads = m.threads > 0 ? m.threads : kernels::max_threads();
  mpc::PatternSearchOptions& p = o.search;
  p.poll_method = m.poll;
  p.poll_order = m.poll_order;
  p.complete_poll = m.complete_poll;
  p.search_method = m.search;
  p.complete_search = m.complete_search;
  p.search_points = m.search_points;
  p.initial_mesh_size = m.initial_mesh_size;
  p.tol_mesh = m.tol_mesh;
  p.tol_x = m.tol_x;
  p.tol_fun = m.tol_fun;
  p.max_iterations = m.max_iterations;
  p.max_function_evaluations = m.max_function_evaluations;
  p.cache = m.cache;
  o.parametrisation = m.parametrisation;
  o.blocks = m.blocks;
  o.block_length = m.block_length;
  o.block_power = m.block_power;
  o.deadline = m.deadline;
  o.cost.corridor = m.corridor;
  o.cost.corridor_weight = m.corridor_weight;
  o.cost.corridor_margin = m.corridor_margin;
  o.cost.speed_weight = m.speed_weight;
  o.cost.terminal_speed_weight = m.terminal_speed_weight;
  o.cost.slow_weight = m.slow_weight;
  o.cost.heading_weight = m.heading_weight;
  o.cost.hold_point = m.hold_point;
  o.progress_window = m.progress_window;
  o.progress_backtrack = m.progress_backtrack;
  o.global = m.global;
  o.speed = m.speed;
  o.motion.model = m.spot_motion;
  o.motion.feed = m.spot_feed;
  o.motion.acceleration = m.spot_acceleration;
  o.motion.max_transit_steps = m.spot_transit_steps;
  return o;
}

ClosedLoop make_closed_loop(const Scenario& s, const solvers::Plant& plant) {
  ClosedLoop out;
  const mpc::TrackingMpcOptions options = make_mpc_options(s);
  if (!s.mpc.has_mismatch) {
    auto c = std::make_unique<mpc::TrackingMpcController>(plant, make_path(s), s.domain, options);
    out.tracker = c.get();
    out.controller = std::move(c);
    return out;
  }
  Scenario model = s;
  model.droplet.drag *= s.mpc.drag_scale;
  model.droplet.thermal_gain *= s.mpc.gain_scale;
  model.beam.radius *= s.mpc.radius_scale;
  std::string unused;
  mpc::ObserverOptions observer;
  observer.position_noise = s.mpc.position_noise;
  observer.seed = s.mpc.noise_seed;
  observer.position_gain = s.mpc.observer_position_gain;
  observer.velocity_gain = s.mpc.observer_velocity_gain;
  auto c = std::make_unique<mpc::ObservedTrackingController>(make_plant(model, &unused), make_path(s),
                                                             s.domain, options, observer);
  out.tracker = &c->mpc();
  out.controller = std::move(c);
  return out;
}

solvers::Plant make_plant(const Scenario& s, std::string* warning) {
  solvers::PlantOptions options;
  options.step = s.step;
  options.gantry_dynamics = s.gantry_dynamics;
  options.position_gain = s.position_gain;
  options.integrator = s.integrator;
  solvers::PlantState initial;
  solvers::LaserCommand first;
  if (s.has_mpc) {
    // The laser starts dark, at the gantry's position or on the droplet.
    first.target = s.gantry_position_given ? s.gantry_position : s.droplet_position;
  } else {
    first = make_program(s)->command(0.0, initial);
  }
  initial.gantry.position =
      s.gantry_dynamics && s.gantry_position_given ? s.gantry_position : first.target;
  initial.laser_target = first.target;
  initial.laser_power = first.power;
  initial.droplet = {s.droplet_position, s.droplet_velocity};
  return solvers::Plant(options, s.gantry, s.droplet, make_thermal_model(s, warning), initial);
}

}  // namespace marangoni::io
