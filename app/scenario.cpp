#include "app/scenario.h"

// Index
// [SECTION] messages: how values, ranges and numbers are printed
// [SECTION] Checker: the file being read and its first error; checks single values
// [SECTION] Reader: a checked view of one TOML table
// [SECTION] schema: one function per table of the format (assets/scenarios/README.md)
// [SECTION] entry points

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iterator>
#include <limits>
#include <sstream>
#include <utility>

#include "sim/core/units.h"
#include "sim/needle_catalogue.h"

namespace acus::app {

namespace {

namespace fs = std::filesystem;

constexpr double kMaxPhantomNodes = 2e6;  // beyond this a generated mesh is surely a typo
constexpr std::size_t kMaxLayers = 16;
constexpr double kThicknessTolerance = 1e-6;  // [mm]
constexpr double kNeedlePoisson = 0.3;        // nu of steel, for the default shear modulus
constexpr double kNPerMm = 1e3;               // one newton per millimetre [N/m]

// -------------------------------------------------------------------------------------------
// [SECTION] messages
// -------------------------------------------------------------------------------------------

// Formats a number for a message: up to 10 significant digits, no trailing zeros ("0.5", "-3").
std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

// Quotes a string for a message, shortening very long ones.
std::string quote(std::string_view s) {
  constexpr std::size_t kMax = 60;
  std::string out = "\"";
  out.append(s.substr(0, kMax));
  if (s.size() > kMax) out += "...";
  return out + "\"";
}

// The value of a scalar as written: `-3`, `0.5`, `20.0`, `nan`, `"text"`, `true`.
std::string value_text(const toml::node& n) {
  if (const auto* i = n.as_integer()) return std::to_string(i->get());
  if (const auto* f = n.as_floating_point()) {
    const double v = f->get();
    if (std::isnan(v)) return "nan";
    if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
    std::string s = fmt(v);
    if (s.find_first_of(".en") == std::string::npos) s += ".0";  // keep it visibly a float
    return s;
  }
  if (const auto* s = n.as_string()) return quote(s->get());
  if (const auto* b = n.as_boolean()) return b->get() ? "true" : "false";
  return {};
}

// Describes any value for "got ...": `string "twenty"`, `integer 3`, `array of 2 elements`.
std::string describe(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string:
      return "string " + value_text(n);
    case toml::node_type::integer:
      return "integer " + value_text(n);
    case toml::node_type::floating_point:
      return "float " + value_text(n);
    case toml::node_type::boolean:
      return "boolean " + value_text(n);
    case toml::node_type::array: {
      const std::size_t size = n.as_array()->size();
      return "array of " + std::to_string(size) + (size == 1 ? " element" : " elements");
    }
    case toml::node_type::table:
      return "table";
    case toml::node_type::date:
      return "date";
    case toml::node_type::time:
      return "time";
    case toml::node_type::date_time:
      return "date-time";
    case toml::node_type::none:
      break;
  }
  return "nothing";
}

// Joins strings with ", ", each optionally quoted.
std::string join(std::initializer_list<std::string_view> items, bool quoted) {
  std::string out;
  for (std::string_view s : items) {
    if (!out.empty()) out += ", ";
    out += quoted ? quote(s) : std::string(s);
  }
  return out;
}

// An allowed interval for a number; prints itself as "> 0 and <= 100".
struct Range {
  double lo = -std::numeric_limits<double>::infinity();
  bool lo_strict = false;
  double hi = std::numeric_limits<double>::infinity();
  bool hi_strict = false;

  static Range any() { return {}; }
  static Range above(double v) { return {v, true}; }
  static Range at_least(double v) { return {v, false}; }
  Range below(double v) const { return {lo, lo_strict, v, true}; }
  Range at_most(double v) const { return {lo, lo_strict, v, false}; }

  bool contains(double x) const {
    return (lo_strict ? x > lo : x >= lo) && (hi_strict ? x < hi : x <= hi);
  }
  std::string text() const {
    std::string s;
    if (std::isfinite(lo)) s = (lo_strict ? "> " : ">= ") + fmt(lo);
    if (std::isfinite(hi))
      s += (s.empty() ? "" : " and ") + std::string(hi_strict ? "< " : "<= ") + fmt(hi);
    return s.empty() ? "finite" : s;
  }
};

enum class Need { Optional, Required };

// One value of the file: the node, its dotted path for messages and its line (0: unknown).
struct Item {
  const toml::node* node = nullptr;
  std::string path;
  int line = 0;
};

int line_of(const toml::node& n, int fallback) {
  const int line = static_cast<int>(n.source().begin.line);
  return line > 0 ? line : fallback;
}

// -------------------------------------------------------------------------------------------
// [SECTION] Checker
// -------------------------------------------------------------------------------------------

// The file being read: its name for messages, its folder for relative paths, and the first
// error. Once an error is recorded every check is skipped, so a reader can run straight through
// a table and only the first problem is reported.
class Checker {
 public:
  Checker(std::string file, fs::path folder) : file_(std::move(file)), folder_(std::move(folder)) {}

  bool failed() const { return !error_.empty(); }
  const std::string& error() const { return error_; }
  const fs::path& folder() const { return folder_; }

  // Records "file:line: what" unless an error came first. Always returns false.
  bool fail(int line, const std::string& what) {
    if (error_.empty()) {
      error_ = file_ + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " + what;
    }
    return false;
  }
  // Records "file:line: <path> what" for an item.
  bool fail(const Item& it, const std::string& what) { return fail(it.line, it.path + " " + what); }

  // A finite number (integer or float) within `r`.
  std::optional<double> number(const Item& it, const Range& r) {
    if (failed()) return std::nullopt;
    double v = 0.0;
    if (const auto* i = it.node->as_integer()) {
      v = static_cast<double>(i->get());
    } else if (const auto* f = it.node->as_floating_point()) {
      v = f->get();
      if (!std::isfinite(v)) {
        fail(it, "must be a finite number, got " + value_text(*it.node));
        return std::nullopt;
      }
    } else {
      fail(it, "must be a number, got " + describe(*it.node));
      return std::nullopt;
    }
    if (!r.contains(v)) {
      fail(it, "must be " + r.text() + ", got " + value_text(*it.node));
      return std::nullopt;
    }
    return v;
  }

  // An integer (floats are refused) within `r`.
  std::optional<int64_t> integer(const Item& it, const Range& r) {
    if (failed()) return std::nullopt;
    const auto* i = it.node->as_integer();
    if (i == nullptr) {
      fail(it, "must be an integer, got " + describe(*it.node));
      return std::nullopt;
    }
    if (!r.contains(static_cast<double>(i->get()))) {
      fail(it, "must be " + r.text() + ", got " + value_text(*it.node));
      return std::nullopt;
    }
    return i->get();
  }

  // A boolean (true / false).
  std::optional<bool> boolean(const Item& it) {
    if (failed()) return std::nullopt;
    const auto* b = it.node->as_boolean();
    if (b == nullptr) {
      fail(it, "must be true or false, got " + describe(*it.node));
      return std::nullopt;
    }
    return b->get();
  }

  // A string, non-empty if asked.
  std::optional<std::string> string(const Item& it, bool non_empty) {
    if (failed()) return std::nullopt;
    const auto* s = it.node->as_string();
    if (s == nullptr || (non_empty && s->get().empty())) {
      fail(it, std::string(non_empty ? "must be a non-empty string" : "must be a string") +
                   ", got " + describe(*it.node));
      return std::nullopt;
    }
    return s->get();
  }

  // A string among `options`; returns its index.
  std::optional<std::size_t> choice(const Item& it,
                                    std::initializer_list<std::string_view> options) {
    const std::optional<std::string> s = string(it, false);
    if (!s) return std::nullopt;
    const auto pos = std::find(options.begin(), options.end(), *s);
    if (pos == options.end()) {
      fail(it, "must be one of " + join(options, true) + ", got " + quote(*s));
      return std::nullopt;
    }
    return static_cast<std::size_t>(std::distance(options.begin(), pos));
  }

  // The elements of an array of `min` to `max` elements. `what` says what was expected
  // ("an array of 3 numbers").
  std::optional<std::vector<Item>> array(const Item& it, std::string_view what, std::size_t min,
                                         std::size_t max) {
    if (failed()) return std::nullopt;
    const auto* a = it.node->as_array();
    if (a == nullptr || (min == max && a->size() != min)) {
      fail(it, "must be " + std::string(what) + ", got " + describe(*it.node));
      return std::nullopt;
    }
    if (a->size() < min || a->size() > max) {
      const bool few = a->size() < min;
      const std::size_t bound = few ? min : max;
      fail(it, std::string(few ? "must have at least " : "must have at most ") +
                   std::to_string(bound) + (bound == 1 ? " entry" : " entries") + ", got " +
                   std::to_string(a->size()));
      return std::nullopt;
    }
    std::vector<Item> items;
    for (std::size_t i = 0; i < a->size(); ++i) {
      const toml::node& e = *a->get(i);
      items.push_back({&e, it.path + "[" + std::to_string(i) + "]", line_of(e, it.line)});
    }
    return items;
  }

  // N finite numbers, each within `r`, each multiplied by `unit`.
  template <int N>
  std::optional<Eigen::Matrix<double, N, 1>> vector(const Item& it, double unit, const Range& r) {
    const auto items = array(it, "an array of " + std::to_string(N) + " numbers", N, N);
    if (!items) return std::nullopt;
    Eigen::Matrix<double, N, 1> v;
    for (int i = 0; i < N; ++i) {
      const std::optional<double> x = number((*items)[i], r);
      if (!x) return std::nullopt;
      v[i] = *x * unit;
    }
    return v;
  }

 private:
  std::string file_;
  fs::path folder_;
  std::string error_;
};

// -------------------------------------------------------------------------------------------
// [SECTION] Reader
// -------------------------------------------------------------------------------------------

// A checked view of one TOML table: reads values by key, converted to SI and range-checked,
// into destinations that keep their (struct) defaults when a key is absent. Getters return true
// when the key was present and valid. Problems go to the Checker with file:line and the dotted
// key path ("phantom.layers[1].young_modulus_kpa").
class Reader {
 public:
  Reader(const toml::table& table, std::string path, int line, Checker& checker)
      : table_(&table), path_(std::move(path)), line_(line), checker_(&checker) {}

  Checker& checker() const { return *checker_; }

  // The dotted path of `key` in this table.
  std::string path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }
  // The dotted path of this table ("phantom.prescribed[0]").
  const std::string& table_path() const { return path_; }
  bool has(std::string_view key) const { return table_->contains(key); }
  // The line of `key`'s value, or of this table when the key is absent.
  int line(std::string_view key) const {
    const toml::node* n = table_->get(key);
    return n != nullptr ? line_of(*n, line_) : line_;
  }

  // Fails on the first key (in file order) that is not in `allowed`, listing the allowed ones.
  void allow_only(std::initializer_list<std::string_view> allowed) const {
    if (checker_->failed()) return;
    const toml::key* first = nullptr;
    for (const auto& [key, value] : *table_) {
      if (std::find(allowed.begin(), allowed.end(), key.str()) != allowed.end()) continue;
      if (first == nullptr || key.source().begin < first->source().begin) first = &key;
    }
    if (first == nullptr) return;
    const int line = static_cast<int>(first->source().begin.line);
    checker_->fail(
        line > 0 ? line : line_,
        "unknown key '" + path(first->str()) + "' (expected one of: " + join(allowed, false) + ")");
  }

  // The value of `key`; fails when a required key is absent.
  std::optional<Item> item(std::string_view key, Need need) const {
    if (checker_->failed()) return std::nullopt;
    const toml::node* n = table_->get(key);
    if (n == nullptr) {
      if (need == Need::Required) {
        checker_->fail(line_, "missing required key '" + path(key) + "'");
      }
      return std::nullopt;
    }
    return Item{n, path(key), line_of(*n, line_)};
  }

  // Fails with "<path(key)> what" on the line of `key` (or of this table).
  bool fail(std::string_view key, const std::string& what) const {
    return checker_->fail(line(key), path(key) + " " + what);
  }

  // A number in the file's unit, stored as value * unit.
  bool get_number(std::string_view key, double& out, double unit, const Range& r,
                  Need need = Need::Optional) const {
    const auto it = item(key, need);
    const std::optional<double> v = it ? checker_->number(*it, r) : std::nullopt;
    if (v) out = *v * unit;
    return v.has_value();
  }

  // An integer within `r`.
  template <typename Int>
  bool get_integer(std::string_view key, Int& out, const Range& r,
                   Need need = Need::Optional) const {
    const auto it = item(key, need);
    const std::optional<int64_t> v = it ? checker_->integer(*it, r) : std::nullopt;
    if (v) out = static_cast<Int>(*v);
    return v.has_value();
  }

  bool get_bool(std::string_view key, bool& out, Need need = Need::Optional) const {
    const auto it = item(key, need);
    const std::optional<bool> v = it ? checker_->boolean(*it) : std::nullopt;
    if (v) out = *v;
    return v.has_value();
  }

  bool get_string(std::string_view key, std::string& out, bool non_empty,
                  Need need = Need::Optional) const {
    const auto it = item(key, need);
    const std::optional<std::string> v = it ? checker_->string(*it, non_empty) : std::nullopt;
    if (v) out = *v;
    return v.has_value();
  }

  // One of `options`; stores its index.
  bool get_choice(std::string_view key, std::size_t& out,
                  std::initializer_list<std::string_view> options) const {
    const auto it = item(key, Need::Optional);
    const std::optional<std::size_t> v = it ? checker_->choice(*it, options) : std::nullopt;
    if (v) out = *v;
    return v.has_value();
  }

  // N numbers in the file's unit, stored as values * unit.
  template <int N>
  bool get_vector(std::string_view key, Eigen::Matrix<double, N, 1>& out, double unit,
                  const Range& r, Need need = Need::Optional) const {
    const auto it = item(key, need);
    const auto v = it ? checker_->vector<N>(*it, unit, r) : std::nullopt;
    if (v) out = *v;
    return v.has_value();
  }

  // Three numbers, not all zero, stored normalised.
  bool get_direction(std::string_view key, Eigen::Vector3d& out, Need need = Need::Optional) const {
    const auto it = item(key, need);
    const auto v = it ? checker_->vector<3>(*it, 1.0, Range::any()) : std::nullopt;
    if (!v) return false;
    const double norm = v->stableNorm();
    if (!(norm > 0.0) || !std::isfinite(norm)) {
      return checker_->fail(*it, "must be a nonzero vector, got [" + fmt((*v)[0]) + ", " +
                                     fmt((*v)[1]) + ", " + fmt((*v)[2]) + "]");
    }
    out = *v / norm;
    return true;
  }

  // A sub-table.
  std::optional<Reader> table(std::string_view key, Need need = Need::Optional) const {
    const auto it = item(key, need);
    if (!it) return std::nullopt;
    const toml::table* t = it->node->as_table();
    if (t == nullptr) {
      checker_->fail(*it, "must be a table, got " + describe(*it->node));
      return std::nullopt;
    }
    return Reader(*t, it->path, it->line, *checker_);
  }

  // An array of `min` to `max` tables ([[key]] in the file).
  std::vector<Reader> tables(std::string_view key, Need need, std::size_t min = 0,
                             std::size_t max = std::numeric_limits<std::size_t>::max()) const {
    std::vector<Reader> out;
    const auto it = item(key, need);
    if (!it) return out;
    const auto items = checker_->array(*it, "an array of tables ([[" + it->path + "]])", min, max);
    if (!items) return out;
    for (const Item& e : *items) {
      const toml::table* t = e.node->as_table();
      if (t == nullptr) {
        checker_->fail(e, "must be a table, got " + describe(*e.node));
        return {};
      }
      out.emplace_back(*t, e.path, e.line, *checker_);
    }
    return out;
  }

 private:
  const toml::table* table_;
  std::string path_;
  int line_;
  Checker* checker_;
};

// -------------------------------------------------------------------------------------------
// [SECTION] schema
// -------------------------------------------------------------------------------------------

void read_header(const Reader& t, Scenario& s) {
  t.allow_only({"name", "description"});
  t.get_string("name", s.name, true, Need::Required);
  t.get_string("description", s.description, false);
}

void read_simulation(const Reader& t, sim::SolverParams& solver, int& max_nodes) {
  t.allow_only({"time_step_ms", "mode", "gravity_m_s2", "start_at_equilibrium", "max_halvings",
                "refactor", "refactor_interval", "cg_max_iterations", "cg_tolerance",
                "max_nodes", "threads"});
  t.get_integer("max_nodes", max_nodes, Range::at_least(1).at_most(kMaxPhantomNodes));
  t.get_number("time_step_ms", solver.time_step, units::kMs, Range::above(0).at_most(100));
  std::size_t mode = 0;
  if (t.get_choice("mode", mode, {"static", "dynamic"})) {
    solver.mode = mode == 0 ? sim::IntegrationMode::Static : sim::IntegrationMode::Dynamic;
  }
  t.get_vector<3>("gravity_m_s2", solver.gravity, 1.0, Range::any());
  t.get_bool("start_at_equilibrium", solver.start_at_equilibrium);
  t.get_integer("max_halvings", solver.max_halvings, Range::at_least(0).at_most(10));
  std::size_t policy = 0;
  if (t.get_choice("refactor", policy, {"every-step", "every-n", "async"})) {
    solver.tissue.refactor = policy == 0   ? sim::RefactorPolicy::EveryStep
                             : policy == 1 ? sim::RefactorPolicy::EveryN
                                           : sim::RefactorPolicy::Async;
  }
  t.get_integer("refactor_interval", solver.tissue.refactor_interval,
                Range::at_least(1).at_most(100000));
  t.get_integer("cg_max_iterations", solver.tissue.cg_max_iterations,
                Range::at_least(1).at_most(10000));
  t.get_number("cg_tolerance", solver.tissue.cg_tolerance, 1.0, Range::above(0).below(1));
  t.get_integer("threads", solver.tissue.threads, Range::at_least(1).at_most(2));
}

// phantom.mesh: a Gmsh or TetGen file, resolved against the scenario's folder; it must exist
// (its contents are read and checked when the model is built). Returns the resolved path.
std::optional<std::string> read_mesh(const Reader& t) {
  std::string rel;
  if (!t.get_string("mesh", rel, true)) return std::nullopt;
  std::error_code ec;
  const fs::path file = fs::absolute(t.checker().folder() / rel, ec).lexically_normal();
  if (!fs::is_regular_file(file, ec)) {
    t.checker().fail(t.line("mesh"), t.path("mesh") + ": file '" + rel +
                                         "' not found (looked for " + file.string() + ")");
    return std::nullopt;
  }
  const std::string ext = file.extension().string();
  if (ext != ".msh" && ext != ".node" && ext != ".ele") {
    t.checker().fail(t.line("mesh"), t.path("mesh") +
                                         " must be a Gmsh .msh or a TetGen "
                                         ".node/.ele file, got '" +
                                         rel + "'");
    return std::nullopt;
  }
  return file.string();
}

void read_fixed_faces(const Reader& t, std::vector<sim::BoxFace>& faces) {
  const auto it = t.item("fixed_faces", Need::Optional);
  if (!it) return;
  Checker& c = t.checker();
  const auto items =
      c.array(*it, "an array of strings", 0, std::numeric_limits<std::size_t>::max());
  if (!items) return;
  std::vector<sim::BoxFace> out;
  for (const Item& e : *items) {
    const auto index = c.choice(e, {"x_min", "x_max", "y_min", "y_max", "z_min", "z_max"});
    if (!index) return;
    const std::optional<sim::BoxFace> face = sim::parse_box_face(e.node->as_string()->get());
    if (std::find(out.begin(), out.end(), *face) != out.end()) {
      c.fail(e, "must not repeat a face, got " + value_text(*e.node) + " twice");
      return;
    }
    out.push_back(*face);
  }
  faces = out;
}

void read_fixed_plane(const Reader& t, sim::FixedPlane& plane) {
  t.allow_only({"point_mm", "normal", "tolerance_mm"});
  // point and normal are required: an empty entry would silently fix the plane z = 0
  t.get_vector<3>("point_mm", plane.point, units::kMm, Range::any(), Need::Required);
  t.get_direction("normal", plane.normal, Need::Required);
  t.get_number("tolerance_mm", plane.tolerance, units::kMm, Range::above(0));
}

// [[phantom.prescribed]]: the nodes of one selection (a face of the bounding box, a plane, or a
// box) are moved by `displacement_mm`, ramped linearly over `ramp_s`.
void read_prescribed(const Reader& t, sim::PrescribedDisplacement& pd) {
  t.allow_only({"face", "point_mm", "normal", "tolerance_mm", "box_min_mm", "box_max_mm",
                "displacement_mm", "ramp_s"});
  const int selections = static_cast<int>(t.has("face")) +
                         static_cast<int>(t.has("point_mm") || t.has("normal")) +
                         static_cast<int>(t.has("box_min_mm") || t.has("box_max_mm"));
  if (selections != 1) {
    t.checker().fail(t.line("displacement_mm"),
                     t.table_path() +
                         " must select its nodes in exactly one way: face, or point_mm + normal, "
                         "or box_min_mm + box_max_mm");
    return;
  }
  if (t.has("face")) {
    std::size_t face = 0;
    if (t.get_choice("face", face, {"x_min", "x_max", "y_min", "y_max", "z_min", "z_max"})) {
      pd.face = static_cast<sim::BoxFace>(face);
    }
  } else if (t.has("point_mm") || t.has("normal")) {
    sim::FixedPlane plane;
    t.get_vector<3>("point_mm", plane.point, units::kMm, Range::any(), Need::Required);
    t.get_direction("normal", plane.normal, Need::Required);
    t.get_number("tolerance_mm", plane.tolerance, units::kMm, Range::above(0));
    pd.plane = plane;
  } else {
    Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
    t.get_vector<3>("box_min_mm", lo, units::kMm, Range::any(), Need::Required);
    t.get_vector<3>("box_max_mm", hi, units::kMm, Range::any(), Need::Required);
    if (!t.checker().failed() && !(lo.array() <= hi.array()).all()) {
      t.fail("box_max_mm", "must be >= box_min_mm in every coordinate");
      return;
    }
    pd.box = Eigen::AlignedBox3d(lo, hi);
  }
  if (!t.has("face") && t.has("tolerance_mm") && !pd.plane) {
    t.fail("tolerance_mm", "is only used with point_mm + normal");
    return;
  }
  t.get_vector<3>("displacement_mm", pd.displacement, units::kMm, Range::any(), Need::Required);
  t.get_number("ramp_s", pd.ramp_time, 1.0, Range::at_least(0).at_most(3600));
}

void read_generator(const Reader& t, const Eigen::Vector3d& size_mm, sim::BoxPhantomParams& p) {
  t.allow_only({"element_size_mm", "refined_size_mm", "refine_radius_mm", "depth_size_mm", "growth",
                "axis_mm"});
  const bool has_element =
      t.get_number("element_size_mm", p.element_size, units::kMm, Range::above(0));
  const bool has_refined =
      t.get_number("refined_size_mm", p.refined_size, units::kMm, Range::above(0));
  t.get_number("refine_radius_mm", p.refine_radius, units::kMm, Range::at_least(0));
  t.get_number("depth_size_mm", p.depth_size, units::kMm, Range::above(0));
  t.get_number("growth", p.growth, 1.0, Range::at_least(1).at_most(3));
  Eigen::Vector2d axis_mm = p.axis_xy / units::kMm;
  const bool has_axis = t.get_vector<2>("axis_mm", axis_mm, 1.0, Range::any());
  if (t.checker().failed()) return;

  if (p.refined_size > p.element_size) {
    const std::string element = fmt(units::to_mm(p.element_size));
    const std::string refined = fmt(units::to_mm(p.refined_size));
    if (has_refined) {
      t.fail("refined_size_mm", "must be <= element_size_mm (" + element +
                                    (has_element ? "" : ", the default") + "), got " + refined);
    } else {
      t.fail("element_size_mm",
             "must be >= refined_size_mm (" + refined + ", the default), got " + element);
    }
    return;
  }
  if (has_axis) {
    for (int i = 0; i < 2; ++i) {
      const Range inside = Range::at_least(-0.5 * size_mm[i]).at_most(0.5 * size_mm[i]);
      if (!inside.contains(axis_mm[i])) {
        t.checker().fail(t.line("axis_mm"),
                         t.path("axis_mm") + "[" + std::to_string(i) + "] must be " +
                             inside.text() + " (inside phantom.size_mm), got " + fmt(axis_mm[i]));
        return;
      }
    }
    p.axis_xy = axis_mm * units::kMm;
  }
}

void read_layer(const Reader& t, sim::Material& m, double& thickness_mm, bool need_thickness) {
  t.allow_only({"name", "thickness_mm", "young_modulus_kpa", "poisson_ratio", "density_kg_m3",
                "rayleigh_mass", "rayleigh_stiffness", "puncture_force_n", "cutting_force_n",
                "friction_n_per_mm", "rigid", "hu", "echogenicity"});
  t.get_string("name", m.name, true, Need::Required);
  t.get_number("thickness_mm", thickness_mm, 1.0, Range::above(0),
               need_thickness ? Need::Required : Need::Optional);
  t.get_number("young_modulus_kpa", m.young_modulus, units::kKPa, Range::above(0), Need::Required);
  t.get_number("poisson_ratio", m.poisson_ratio, 1.0, Range::at_least(0).below(0.5));
  t.get_number("density_kg_m3", m.density, 1.0, Range::above(0));
  t.get_number("rayleigh_mass", m.rayleigh_mass, 1.0, Range::at_least(0));
  t.get_number("rayleigh_stiffness", m.rayleigh_stiffness, 1.0, Range::at_least(0));
  t.get_number("puncture_force_n", m.puncture_force, 1.0, Range::at_least(0));
  t.get_number("cutting_force_n", m.cutting_force, 1.0, Range::at_least(0));
  t.get_number("friction_n_per_mm", m.friction, kNPerMm, Range::at_least(0));
  t.get_bool("rigid", m.rigid);
}

// Grid cells on one side of the axis, as graded_coordinates() makes them (fine spacing within
// `radius`, then growing by `growth` up to `coarse`); stops counting past `cap`.
double graded_cells(double extent, double fine, double coarse, double radius, double growth,
                    double cap) {
  double pos = 0.0, h = fine, n = 0.0;
  while (pos < extent && n <= cap) {
    if (pos + 0.5 * fine > radius) h = std::min(coarse, h * growth);
    pos += h;
    n += 1.0;
  }
  return n;
}

// Estimated node counts (x, y, z) of make_box_phantom(p); each capped a little past `cap`.
Eigen::Vector3d estimated_grid(const sim::BoxPhantomParams& p, double cap) {
  Eigen::Vector3d n;
  for (int i = 0; i < 2; ++i) {
    const double half = 0.5 * p.size[i];
    const double a = std::clamp(p.axis_xy[i], -half, half);
    n[i] = 1.0 +
           graded_cells(a + half, p.refined_size, p.element_size, p.refine_radius, p.growth, cap) +
           graded_cells(half - a, p.refined_size, p.element_size, p.refine_radius, p.growth, cap);
  }
  n[2] = 1.0;
  for (double t : p.layer_thickness) n[2] += std::max(1.0, std::round(t / p.depth_size));
  return n;
}

// Refuses generator sizes that would make an absurdly large mesh, naming the responsible key.
void check_mesh_size(const Reader& phantom, const std::optional<Reader>& gen,
                     const sim::BoxPhantomParams& p) {
  const Eigen::Vector3d n = estimated_grid(p, kMaxPhantomNodes);
  const double nodes = n.prod();
  if (nodes <= kMaxPhantomNodes) return;
  const bool depth = n[2] >= std::max(n[0], n[1]);
  const char* key = depth ? "depth_size_mm" : "refined_size_mm";
  const double value = units::to_mm(depth ? p.depth_size : p.refined_size);
  const std::string estimate = "an estimated " + fmt(std::round(nodes)) + " nodes (" + fmt(n[0]) +
                               " x " + fmt(n[1]) + " x " + fmt(n[2]) + "), more than " +
                               fmt(kMaxPhantomNodes) + "; use larger elements";
  if (gen && gen->has(key)) {
    gen->fail(key, "gives " + estimate);
  } else {
    phantom.fail("size_mm", "with phantom.generator." + std::string(key) + " = " + fmt(value) +
                                " (the default) gives " + estimate);
  }
}

// [phantom]: either the box generator (size_mm, generator, layer thicknesses) or a mesh file
// (mesh, mesh_unit; layers come from the file's physical groups or regions, so the generator's
// keys are refused there rather than silently ignored).
void read_phantom(const Reader& t, Scenario& s) {
  sim::ModelParams& m = s.model;
  t.allow_only({"size_mm", "mesh", "mesh_unit", "fixed_faces", "fixed_planes", "prescribed",
                "generator", "layers"});
  m.mesh_file = read_mesh(t);
  if (t.checker().failed()) return;
  const bool from_file = m.mesh_file.has_value();
  sim::BoxPhantomParams& p = m.phantom;
  Eigen::Vector3d size_mm = p.size / units::kMm;
  if (from_file) {
    for (const char* key : {"size_mm", "generator"}) {
      if (t.has(key)) {
        t.fail(key, "is not used with " + t.path("mesh") +
                        " (the mesh file gives the shape); remove one of them");
        return;
      }
    }
    std::size_t unit = 0;
    if (t.get_choice("mesh_unit", unit, {"mm", "m"})) m.mesh_unit = unit == 0 ? units::kMm : 1.0;
  } else {
    if (t.has("mesh_unit")) {
      t.fail("mesh_unit", "is only used with " + t.path("mesh"));
      return;
    }
    t.get_vector<3>("size_mm", size_mm, 1.0, Range::above(0), Need::Required);
    p.size = size_mm * units::kMm;
  }
  read_fixed_faces(t, m.fixed_faces);
  for (const Reader& plane : t.tables("fixed_planes", Need::Optional)) {
    read_fixed_plane(plane, m.fixed_planes.emplace_back());
  }
  for (const Reader& pr : t.tables("prescribed", Need::Optional, 0, 100)) {
    read_prescribed(pr, m.prescribed.emplace_back());
    s.prescribed_lines.push_back(pr.line("displacement_mm"));
  }
  const std::optional<Reader> gen = from_file ? std::nullopt : t.table("generator");
  if (gen) read_generator(*gen, size_mm, p);

  const std::vector<Reader> layers = t.tables("layers", Need::Required, 1, kMaxLayers);
  m.layers.assign(layers.size(), sim::Material{});
  p.layer_thickness.assign(layers.size(), 0.0);
  double sum_mm = 0.0;
  for (std::size_t i = 0; i < layers.size(); ++i) {
    double thickness_mm = 0.0;
    if (from_file && layers[i].has("thickness_mm")) {
      layers[i].fail("thickness_mm", "is not used with " + t.path("mesh") +
                                         " (the layers are the mesh's physical groups)");
      return;
    }
    read_layer(layers[i], m.layers[i], thickness_mm, !from_file);
    s.ct.layer_hu.resize(layers.size());  // the layer's CT number (devices/ct_scanner.h)
    s.ct.layer_hu[i] = devices::default_layer_hu(m.layers[i]);
    layers[i].get_number("hu", s.ct.layer_hu[i], 1.0, Range::at_least(-1000).at_most(30000));
    s.ultrasound.layer_echogenicity.resize(layers.size());  // devices/ultrasound.h
    s.ultrasound.layer_echogenicity[i] = devices::default_layer_echogenicity(m.layers[i]);
    layers[i].get_number("echogenicity", s.ultrasound.layer_echogenicity[i], 1.0,
                         Range::at_least(0).at_most(10));
    if (t.checker().failed()) return;
    for (std::size_t j = 0; j < i; ++j) {
      if (m.layers[j].name == m.layers[i].name) {
        layers[i].fail("name", "must be unique among layers, got " + quote(m.layers[i].name) +
                                   " (already used by " + t.path("layers") + "[" +
                                   std::to_string(j) + "])");
        return;
      }
    }
    p.layer_thickness[i] = thickness_mm * units::kMm;
    sum_mm += thickness_mm;
  }
  if (t.checker().failed() || from_file) return;
  if (std::abs(sum_mm - size_mm.z()) > kThicknessTolerance) {
    t.checker().fail(t.line("size_mm"), t.path("layers") + ": thicknesses sum to " + fmt(sum_mm) +
                                            " mm but " + t.path("size_mm") + "[2] is " +
                                            fmt(size_mm.z()));
    return;
  }
  check_mesh_size(t, gen, p);
}

// needle.catalogue = "18G steel": the needle from the catalogue file (needle.catalogue_file,
// default ../needles.toml next to assets/scenarios/), then the other keys override its fields.
void read_catalogue_needle(const Reader& t, sim::NeedleParams& n) {
  std::string name;
  if (!t.get_string("catalogue", name, true)) return;
  std::string rel = "../needles.toml";
  t.get_string("catalogue_file", rel, true);
  if (t.checker().failed()) return;
  std::error_code ec;
  const fs::path file = fs::absolute(t.checker().folder() / rel, ec).lexically_normal();
  const sim::NeedleCatalogueLoad load = sim::load_needle_catalogue(file.string());
  if (!load.catalogue) {
    t.checker().fail(t.line("catalogue"),
                     t.path("catalogue") + ": cannot be looked up: " + load.error);
    return;
  }
  const sim::NeedleLookup found = sim::find_needle(*load.catalogue, name);
  if (!found.spec) {
    t.checker().fail(t.line("catalogue"), t.path("catalogue") + ": " + found.error);
    return;
  }
  n = found.spec->needle;
  n.density = found.spec->density;
}

// [interaction]: how the needle and the tissue act on each other (sim/needle_tissue.h)
void read_interaction(const Reader& t, sim::InteractionParams& ip) {
  t.allow_only({"enabled", "load_radius_mm", "contact_radius_mm", "contact_friction",
                "tip_anchor_distance_mm", "bevel_steering", "constraint_iterations",
                "constraint_tolerance_mm", "needle_damping"});
  t.get_bool("enabled", ip.enabled);
  t.get_number("load_radius_mm", ip.load_radius, units::kMm, Range::at_least(0).at_most(50));
  t.get_number("contact_radius_mm", ip.contact_radius, units::kMm, Range::at_least(0).at_most(50));
  t.get_number("contact_friction", ip.contact_friction, 1.0, Range::at_least(0).at_most(10));
  t.get_number("tip_anchor_distance_mm", ip.tip_anchor_distance, units::kMm,
               Range::above(0).at_most(20));
  t.get_number("bevel_steering", ip.bevel_steering, 1.0, Range::at_least(0).at_most(10));
  t.get_integer("constraint_iterations", ip.pgs_max_iterations, Range::at_least(1).at_most(100000));
  t.get_number("constraint_tolerance_mm", ip.pgs_tolerance, units::kMm, Range::above(0).at_most(1));
  t.get_number("needle_damping", ip.needle_damping, 1.0, Range::at_least(0).at_most(1e4));
}

void read_needle(const Reader& t, sim::NeedleParams& n, sim::InteractionParams& ip) {
  t.allow_only({"catalogue", "catalogue_file", "name", "length_mm", "outer_diameter_mm",
                "inner_diameter_mm", "young_modulus_gpa", "shear_modulus_gpa", "bevel_angle_deg",
                "beams", "constraint_distance_mm"});
  if (t.has("catalogue_file") && !t.has("catalogue")) {
    t.fail("catalogue_file", "is only used with needle.catalogue");
    return;
  }
  read_catalogue_needle(t, n);
  t.get_string("name", n.name, true);
  t.get_number("length_mm", n.length, units::kMm, Range::above(0).at_most(1000));
  t.get_number("outer_diameter_mm", n.outer_diameter, units::kMm, Range::above(0).at_most(5));
  const bool has_inner =
      t.get_number("inner_diameter_mm", n.inner_diameter, units::kMm, Range::at_least(0));
  const bool has_e =
      t.get_number("young_modulus_gpa", n.young_modulus, units::kGPa, Range::above(0));
  const bool has_g =
      t.get_number("shear_modulus_gpa", n.shear_modulus, units::kGPa, Range::above(0));
  if (has_e && !has_g) n.shear_modulus = n.young_modulus / (2.0 * (1.0 + kNeedlePoisson));
  t.get_number("bevel_angle_deg", n.bevel_angle, units::kDeg, Range::above(0).below(90));
  t.get_integer("beams", n.beams, Range::at_least(2).at_most(1000));
  if (t.get_number("constraint_distance_mm", ip.constraint_distance, units::kMm, Range::above(0)) &&
      ip.constraint_distance >= n.length) {
    t.fail("constraint_distance_mm", "must be shorter than the needle (" +
                                         fmt(units::to_mm(n.length)) + " mm), got " +
                                         fmt(units::to_mm(ip.constraint_distance)));
    return;
  }
  if (t.checker().failed() || n.inner_diameter < n.outer_diameter) return;
  const std::string inner = fmt(units::to_mm(n.inner_diameter));
  const std::string outer = fmt(units::to_mm(n.outer_diameter));
  if (has_inner) {
    t.fail("inner_diameter_mm", "must be < outer_diameter_mm (" + outer + "), got " + inner);
  } else {
    t.fail("outer_diameter_mm", "must be > inner_diameter_mm (" + inner +
                                    ", the default; set inner_diameter_mm = 0 for a solid "
                                    "needle), got " +
                                    outer);
  }
}

void read_procedure(const Reader& t, ProcedureParams& p) {
  t.allow_only(
      {"entry_point_mm", "direction", "standoff_mm", "insertion_speed_mm_s", "insertion_depth_mm"});
  t.get_vector<3>("entry_point_mm", p.entry_point, units::kMm, Range::any());
  t.get_direction("direction", p.direction);
  t.get_number("standoff_mm", p.standoff, units::kMm, Range::at_least(0));
  t.get_number("insertion_speed_mm_s", p.insertion_speed, units::kMm, Range::above(0).at_most(100));
  t.get_number("insertion_depth_mm", p.insertion_depth, units::kMm, Range::above(0));
}

// The insertion cannot go deeper than the needle is long. Checked after both tables are read
// (either may be absent and leave its default); the message points at the key the file set.
void check_depth(const std::optional<Reader>& procedure, const std::optional<Reader>& needle,
                 const ProcedureParams& p, const sim::NeedleParams& n, Checker& c) {
  if (c.failed() || p.insertion_depth <= n.length * (1.0 + 1e-12)) return;
  const std::string depth = fmt(units::to_mm(p.insertion_depth));
  const std::string length = fmt(units::to_mm(n.length));
  if (procedure && procedure->has("insertion_depth_mm")) {
    procedure->fail("insertion_depth_mm",
                    "must be <= needle.length_mm (" + length +
                        (needle && needle->has("length_mm") ? "" : ", the default") + "), got " +
                        depth);
  } else if (needle) {
    needle->fail("length_mm", "must be >= procedure.insertion_depth_mm (" + depth +
                                  ", the default), got " + length);
  }
}

// [[probes]]: a material point followed through the run; it must lie inside the mesh, which
// is checked when the model is built (the mesh may come from a file).
void read_probe(const Reader& t, sim::ProbeParams& p) {
  t.allow_only({"name", "position_mm"});
  t.get_string("name", p.name, true, Need::Required);
  t.get_vector<3>("position_mm", p.position, units::kMm, Range::any(), Need::Required);
}

void read_target(const Reader& t, Target& target) {
  t.allow_only({"name", "position_mm"});
  t.get_string("name", target.name, true, Need::Required);
  t.get_vector<3>("position_mm", target.position, units::kMm, Range::any(), Need::Required);
}

void read_em_tracker(const Reader& t, devices::EmTrackerParams& em, std::string& igtl_tip) {
  t.allow_only({"rate_hz", "position_noise_mm", "position_noise_rms_mm", "direction_noise_deg",
                "reference_noise_rms_mm", "dropout_probability", "seed", "igtl_tip"});
  // an OpenIGTLink device name: at most 20 bytes (IGTL_HEADER_NAME_SIZE), printable ASCII
  if (t.get_string("igtl_tip", igtl_tip, false)) {
    const bool printable = std::all_of(igtl_tip.begin(), igtl_tip.end(), [](char c) {
      return c > ' ' && c < 127;
    });
    if (igtl_tip.size() > 20 || !printable) {
      t.fail("igtl_tip", "must be an OpenIGTLink device name: at most 20 printable ASCII "
                         "characters without spaces (\"\" to ignore an external tracker)");
    }
  }
  t.get_number("rate_hz", em.rate, 1.0, Range::above(0).at_most(1000));
  if (t.has("position_noise_mm") && t.has("position_noise_rms_mm")) {
    t.fail("position_noise_rms_mm", "cannot be given with position_noise_mm (both set the tip "
                                    "noise: per coordinate, or as the 3-D RMS)");
  }
  t.get_number("position_noise_mm", em.position_noise, units::kMm, Range::at_least(0).at_most(50));
  // the 3-D RMS of isotropic noise is sqrt(3) times its per-coordinate std
  double rms = 0.0;
  if (t.get_number("position_noise_rms_mm", rms, units::kMm, Range::at_least(0).at_most(50))) {
    em.position_noise = rms / std::sqrt(3.0);
  }
  if (t.get_number("reference_noise_rms_mm", rms, units::kMm, Range::at_least(0).at_most(50))) {
    em.reference_position_noise = rms / std::sqrt(3.0);
  }
  t.get_number("direction_noise_deg", em.direction_noise, units::kDeg, Range::at_least(0).at_most(90));
  t.get_number("dropout_probability", em.dropout_probability, 1.0, Range::at_least(0).at_most(1));
  t.get_integer("seed", em.seed, Range::at_least(0));
}

// [devices.ct]: the simulated CT scanner (devices/ct_scanner.h; assets/scenarios/README.md).
void read_ct(const Reader& t, devices::CtScannerParams& ct, const std::vector<Pose>& references) {
  t.allow_only({"voxel_mm", "roi_min_mm", "roi_max_mm", "margin_mm", "frame_origin_mm",
                "frame_rpy_deg", "air_hu", "needle_hu", "marker_hu", "holder_hu",
                "marker_diameter_mm", "markers_mm", "supersampling", "psf_mm", "noise_hu", "seed",
                "marker_position_error_mm", "marker_error_seed"});
  t.get_number("voxel_mm", ct.voxel_size, units::kMm, Range::at_least(0.05).at_most(10));
  Eigen::Vector3d v;
  if (t.get_vector<3>("roi_min_mm", v, units::kMm, Range::any())) ct.roi_min = v;
  if (t.get_vector<3>("roi_max_mm", v, units::kMm, Range::any())) ct.roi_max = v;
  if (!t.checker().failed() && ct.roi_min && ct.roi_max &&
      !(ct.roi_min->array() < ct.roi_max->array()).all()) {
    t.fail("roi_max_mm", "must be > roi_min_mm in every coordinate");
  }
  t.get_number("margin_mm", ct.margin, units::kMm, Range::at_least(0).at_most(500));
  if (t.get_vector<3>("frame_origin_mm", v, units::kMm, Range::any())) ct.frame.translation() = v;
  if (t.get_vector<3>("frame_rpy_deg", v, units::kDeg, Range::at_least(-360).at_most(360))) {
    ct.frame.linear() = (Eigen::AngleAxisd(v.z(), Eigen::Vector3d::UnitZ()) *
                         Eigen::AngleAxisd(v.y(), Eigen::Vector3d::UnitY()) *
                         Eigen::AngleAxisd(v.x(), Eigen::Vector3d::UnitX()))
                            .toRotationMatrix();
  }
  const Range hu = Range::at_least(-1000).at_most(30000);
  t.get_number("air_hu", ct.air_hu, 1.0, hu);
  t.get_number("needle_hu", ct.needle_hu, 1.0, hu);
  t.get_number("marker_hu", ct.marker_hu, 1.0, hu);
  t.get_number("holder_hu", ct.holder_hu, 1.0, hu);
  t.get_number("marker_diameter_mm", ct.marker_diameter, units::kMm, Range::above(0).at_most(20));
  std::vector<Eigen::Vector3d> layout;
  if (const auto it = t.item("markers_mm", Need::Optional)) {
    if (const auto items = t.checker().array(*it, "an array of [x, y, z] points", 3, 100)) {
      for (const Item& e : *items) {
        const auto p = t.checker().vector<3>(e, units::kMm, Range::any());
        if (!p) return;
        layout.push_back(*p);
      }
    }
  }
  ct.holders = devices::marker_holders(references, layout);
  t.get_integer("supersampling", ct.supersampling, Range::at_least(1).at_most(16));
  t.get_number("psf_mm", ct.psf_sigma, units::kMm, Range::at_least(0).at_most(10));
  t.get_number("noise_hu", ct.noise_sigma, 1.0, Range::at_least(0).at_most(10000));
  t.get_integer("seed", ct.seed, Range::at_least(0));
  t.get_number("marker_position_error_mm", ct.marker_position_error, units::kMm,
               Range::at_least(0).at_most(5));
  t.get_integer("marker_error_seed", ct.marker_error_seed, Range::at_least(0));
}

// [devices.ultrasound]: the simulated B-mode probe (devices/ultrasound.h;
// assets/scenarios/README.md). `axis` is the insertion direction of [procedure] (unit).
void read_ultrasound(const Reader& t, devices::UltrasoundParams& us, const Eigen::Vector3d& axis) {
  t.allow_only({"rate_hz", "pixel_mm", "width_mm", "depth_mm", "beam_direction", "standoff_mm",
                "follow_tip", "lag_mm", "plane_mm", "placement_noise_mm", "slice_thickness_mm",
                "psf_axial_mm", "psf_lateral_mm", "needle_echogenicity", "reverberations",
                "reverberation_decay", "attenuation_db_cm", "speckle", "noise_gray", "seed"});
  t.get_number("rate_hz", us.rate, 1.0, Range::above(0).at_most(1000));
  t.get_number("pixel_mm", us.pixel_size, units::kMm, Range::at_least(0.01).at_most(5));
  t.get_number("width_mm", us.width, units::kMm, Range::above(0).at_most(300));
  t.get_number("depth_mm", us.depth, units::kMm, Range::above(0).at_most(300));
  if (!t.checker().failed() && (us.width < us.pixel_size || us.depth < us.pixel_size)) {
    t.fail(t.has("pixel_mm") ? "pixel_mm" : us.width < us.pixel_size ? "width_mm" : "depth_mm",
           "must leave at least one pixel across the image (width_mm and depth_mm >= pixel_mm)");
  }
  if (!t.checker().failed() && (us.width / us.pixel_size) * (us.depth / us.pixel_size) > 16e6) {
    t.fail("pixel_mm", "gives more than 16 million pixels for width_mm x depth_mm; use larger pixels");
  }
  Eigen::Vector3d b;
  if (t.get_direction("beam_direction", b)) {
    if ((b - b.dot(axis) * axis).norm() < 1e-3) {
      t.fail("beam_direction", "must not be parallel to procedure.direction (the beam looks across "
                               "the needle)");
    }
    us.beam_direction = b;
  }
  double standoff = 0.0;
  if (t.get_number("standoff_mm", standoff, units::kMm, Range::at_least(0).at_most(500))) {
    us.standoff = standoff;
  }
  t.get_bool("follow_tip", us.follow_tip);
  t.get_number("lag_mm", us.lag, units::kMm, Range::at_least(-20).at_most(20));
  if (t.has("plane_mm") && us.follow_tip) {
    t.fail("plane_mm", "is used only with follow_tip = false (the plane follows the tip)");
  }
  t.get_number("plane_mm", us.plane_position, units::kMm, Range::at_least(-1000).at_most(1000));
  t.get_number("placement_noise_mm", us.placement_noise, units::kMm, Range::at_least(0).at_most(10));
  t.get_number("slice_thickness_mm", us.slice_thickness, units::kMm, Range::above(0).at_most(20));
  t.get_number("psf_axial_mm", us.psf_axial, units::kMm, Range::at_least(0).at_most(5));
  t.get_number("psf_lateral_mm", us.psf_lateral, units::kMm, Range::at_least(0).at_most(5));
  t.get_number("needle_echogenicity", us.needle_echogenicity, 1.0, Range::at_least(0).at_most(100));
  t.get_integer("reverberations", us.reverberations, Range::at_least(0).at_most(50));
  t.get_number("reverberation_decay", us.reverberation_decay, 1.0, Range::at_least(0).at_most(1));
  t.get_number("attenuation_db_cm", us.attenuation, 1.0, Range::at_least(0).at_most(100));
  t.get_bool("speckle", us.speckle);
  t.get_number("noise_gray", us.noise, 1.0, Range::at_least(0).at_most(255));
  t.get_integer("seed", us.seed, Range::at_least(0));
}

void read_force_sensor(const Reader& t, devices::ForceSensorParams& fs) {
  t.allow_only({"rate_hz", "force_noise_n", "torque_noise_n_mm", "force_drift_n",
                "torque_drift_n_mm", "drift_time_s", "force_range_n", "torque_range_n_mm",
                "seed"});
  const double n_mm = 1e-3;  // one newton-millimetre [N m]
  t.get_number("rate_hz", fs.rate, 1.0, Range::above(0).at_most(10000));
  t.get_number("force_noise_n", fs.force_noise, 1.0, Range::at_least(0).at_most(100));
  t.get_number("torque_noise_n_mm", fs.torque_noise, n_mm, Range::at_least(0).at_most(1e4));
  t.get_number("force_drift_n", fs.force_drift, 1.0, Range::at_least(0).at_most(100));
  t.get_number("torque_drift_n_mm", fs.torque_drift, n_mm, Range::at_least(0).at_most(1e4));
  t.get_number("drift_time_s", fs.drift_time, 1.0, Range::above(0).at_most(1e6));
  t.get_number("force_range_n", fs.force_range, 1.0, Range::above(0).at_most(1e4));
  t.get_number("torque_range_n_mm", fs.torque_range, n_mm, Range::above(0).at_most(1e6));
  t.get_integer("seed", fs.seed, Range::at_least(0));
}

// [[teleop.waypoints]]: the scripted operator's path in the master frame, by increasing time.
void read_waypoint(const Reader& t, devices::OperatorWaypoint& w, const devices::MasterParams& m,
                   const devices::OperatorWaypoint* previous) {
  t.allow_only({"time_s", "position_mm", "roll_deg", "pedal"});
  if (t.get_number("time_s", w.time, 1.0, Range::at_least(0).at_most(3600), Need::Required) &&
      previous != nullptr && !(w.time > previous->time)) {
    t.fail("time_s", "must be greater than the previous waypoint's (" + fmt(previous->time) +
                         "), got " + fmt(w.time));
  }
  if (t.get_vector<3>("position_mm", w.position, units::kMm, Range::any(), Need::Required)) {
    const Eigen::Vector3d& p = w.position;
    if (std::hypot(p.x(), p.y()) > m.workspace_radius * (1.0 + 1e-12) ||
        std::abs(p.z()) > m.workspace_half_height * (1.0 + 1e-12)) {
      t.fail("position_mm", "must be inside the master workspace (radius " +
                                fmt(units::to_mm(m.workspace_radius)) + " mm, |z| <= " +
                                fmt(units::to_mm(m.workspace_half_height)) + " mm), got [" +
                                fmt(units::to_mm(p.x())) + ", " + fmt(units::to_mm(p.y())) + ", " +
                                fmt(units::to_mm(p.z())) + "]");
    }
  }
  t.get_number("roll_deg", w.roll, units::kDeg, Range::at_least(-360).at_most(360));
  t.get_bool("pedal", w.buttons.pedal);
}

void read_teleop(const Reader& t, TeleopParams& tp) {
  t.allow_only({"operator", "robot", "device_rate_hz", "motion_scale", "rotation_scale",
                "force_scale", "force_limit_n", "reaction_delay_ms", "max_speed_mm_s",
                "tremor_amplitude_mm", "seed", "waypoints", "guide_range_mm", "guide_speed_mm_s",
                "guide_acceleration_mm_s2", "link_latency_ms", "link_jitter_ms"});
  tp.enabled = true;
  t.get_number("link_latency_ms", tp.link.latency, units::kMs, Range::at_least(0).at_most(200));
  t.get_number("link_jitter_ms", tp.link.jitter, units::kMs, Range::at_least(0).at_most(50));
  std::size_t choice = 0;
  if (t.get_choice("operator", choice, {"scripted", "virtual"})) {
    tp.operator_kind = choice == 0 ? "scripted" : "virtual";
  }
  if (t.get_choice("robot", choice, {"needle-driver", "raven"})) {
    tp.robot = choice == 0 ? "needle-driver" : "raven";
  }
  t.get_number("device_rate_hz", tp.device_rate, 1.0, Range::at_least(100).at_most(10000));
  t.get_number("motion_scale", tp.motion_scale, 1.0, Range::above(0).at_most(10));
  t.get_number("rotation_scale", tp.rotation_scale, 1.0, Range::at_least(0).at_most(10));
  t.get_number("force_scale", tp.force_scale, 1.0, Range::at_least(0).at_most(100));
  t.get_number("force_limit_n", tp.master.force_limit, 1.0, Range::above(0).at_most(100));
  t.get_number("reaction_delay_ms", tp.op.reaction_delay, units::kMs, Range::at_least(0).at_most(2000));
  t.get_number("max_speed_mm_s", tp.op.max_speed, units::kMm, Range::above(0).at_most(2000));
  t.get_number("tremor_amplitude_mm", tp.op.tremor_amplitude, units::kMm, Range::at_least(0).at_most(10));
  t.get_integer("seed", tp.op.seed, Range::at_least(0));
  // the needle driver's lateral guide (seed 003): a symmetric range, speed and acceleration
  devices::JointParams& guide = tp.needle_driver.guide;
  double half = guide.max;
  if (t.get_number("guide_range_mm", half, units::kMm, Range::above(0).at_most(200))) {
    guide.min = -half;
    guide.max = half;
  }
  t.get_number("guide_speed_mm_s", guide.max_speed, units::kMm, Range::above(0).at_most(500));
  t.get_number("guide_acceleration_mm_s2", guide.max_acceleration, units::kMm,
               Range::above(0).at_most(10000));
  const std::vector<Reader> points = t.tables("waypoints", Need::Optional, 2, 10000);
  for (const Reader& w : points) {
    const devices::OperatorWaypoint* prev = tp.op.path.empty() ? nullptr : &tp.op.path.back();
    devices::OperatorWaypoint next;
    read_waypoint(w, next, tp.master, prev);
    tp.op.path.push_back(next);
  }
  tp.path_from_procedure = points.empty();
}

// The simulation step must be a whole number of device ticks (the session runs them in step).
void check_device_rate(const std::optional<Reader>& teleop, const Scenario& s, Checker& c) {
  if (c.failed() || !teleop) return;
  const double ticks = s.model.solver.time_step * s.teleop.device_rate;
  if (std::abs(ticks - std::round(ticks)) > 1e-9 * std::max(1.0, ticks) || std::round(ticks) < 1) {
    teleop->fail("device_rate_hz", "must give a whole number of device ticks per simulation step "
                                   "(simulation.time_step_ms = " +
                                       fmt(s.model.solver.time_step / units::kMs) + "), got " +
                                       fmt(s.teleop.device_rate) + " Hz");
  }
}

// [dorileo]: seed 001's protocol (assets/scenarios/README.md).
void read_dorileo(const Reader& t, const Scenario& s, DorileoProtocol& d) {
  t.allow_only({"tissue_stiffness_n_per_mm", "model_stiffness_factor",
                "model_needle_modulus_factor", "step_mm", "relaxation_s", "steer_s",
                "target_depths_mm", "unsteered_runs", "mode", "pivot", "roll_deg",
                "max_steering_angle_deg"});
  t.get_number("tissue_stiffness_n_per_mm", d.tissue_stiffness, 1e3, Range::above(0),
               Need::Required);
  t.get_number("model_stiffness_factor", d.model_stiffness_factor, 1.0,
               Range::above(0).at_most(10));
  t.get_number("model_needle_modulus_factor", d.model_needle_modulus_factor, 1.0,
               Range::above(0).at_most(10));
  t.get_number("step_mm", d.step, units::kMm, Range::at_least(5).at_most(200));
  t.get_number("relaxation_s", d.relaxation, 1.0, Range::at_least(0).at_most(60));
  t.get_number("steer_s", d.steer_time, 1.0, Range::above(0).at_most(60));
  if (const auto it = t.item("target_depths_mm", Need::Required)) {
    Checker& c = t.checker();
    if (const auto items = c.array(*it, "an array of 1 to 100 numbers", 1, 100)) {
      for (const Item& e : *items) {
        // a target inside the phantom (generated box) and within the needle's reach
        double max_depth = s.model.needle.length / units::kMm;
        if (!s.model.mesh_file) max_depth = std::min(max_depth, s.model.phantom.size.z() / units::kMm);
        const std::optional<double> v = c.number(e, Range::above(0).below(max_depth));
        if (!v) break;
        d.target_depths.push_back(*v * units::kMm);
      }
    }
  }
  t.get_integer("unsteered_runs", d.unsteered_runs, Range::at_least(0).at_most(100));
  std::size_t mode = 0, pivot = 0;
  if (t.get_choice("mode", mode, {"2d", "3d"})) d.three_d = mode == 1;
  if (t.get_choice("pivot", pivot, {"entry", "tip"})) d.pivot_at_tip = pivot == 1;
  t.get_number("roll_deg", d.roll, units::kDeg, Range::at_least(-360).at_most(360));
  t.get_number("max_steering_angle_deg", d.max_steering_angle, units::kDeg,
               Range::above(0).at_most(45));
}

// [moreira]: seed 004's experiment settings (assets/scenarios/README.md).
void read_moreira(const Reader& t, MoreiraSettings& m) {
  m.present = true;
  t.allow_only({"model_layer_top_mm", "model_young_modulus_kpa", "obstacle_mm", "obstacle_radius_mm",
                "clearance_mm", "target_amplitude_mm", "target_frequency_hz", "period_s",
                "tracking_rate_hz", "window", "kalman_q", "kalman_r", "fit_gate", "fit_blocks",
                "max_roll_speed_deg_s", "tracker"});
  auto numbers = [&](std::string_view key, std::vector<double>& out, double unit, const Range& r) {
    const auto it = t.item(key, Need::Required);
    const auto items = it ? t.checker().array(*it, "an array of 1 to 16 numbers", 1, 16) : std::nullopt;
    if (!items) return;
    for (const Item& e : *items) {
      const std::optional<double> v = t.checker().number(e, r);
      if (!v) return;
      out.push_back(*v * unit);
    }
  };
  numbers("model_layer_top_mm", m.model_layer_top, units::kMm, Range::at_least(0));
  numbers("model_young_modulus_kpa", m.model_young_modulus, units::kKPa, Range::above(0));
  if (t.checker().failed()) return;
  if (m.model_layer_top.size() != m.model_young_modulus.size()) {
    t.fail("model_young_modulus_kpa", "must have one value per model_layer_top_mm (" +
                                          std::to_string(m.model_layer_top.size()) + "), got " +
                                          std::to_string(m.model_young_modulus.size()));
    return;
  }
  for (std::size_t i = 0; i < m.model_layer_top.size(); ++i) {
    if ((i == 0 && m.model_layer_top[0] != 0.0) ||
        (i > 0 && !(m.model_layer_top[i] > m.model_layer_top[i - 1]))) {
      t.fail("model_layer_top_mm", "must start at 0 and increase, got " +
                                       fmt(m.model_layer_top[i] / units::kMm) + " at [" +
                                       std::to_string(i) + "]");
      return;
    }
  }
  Eigen::Vector3d c;
  if (t.get_vector<3>("obstacle_mm", c, units::kMm, Range::any())) m.obstacle = c;
  t.get_number("obstacle_radius_mm", m.obstacle_radius, units::kMm, Range::above(0),
               m.obstacle ? Need::Required : Need::Optional);
  if (!m.obstacle && t.has("obstacle_radius_mm")) t.fail("obstacle_radius_mm", "needs obstacle_mm");
  t.get_number("clearance_mm", m.clearance, units::kMm, Range::at_least(0).at_most(50));
  t.get_number("target_amplitude_mm", m.target_amplitude, units::kMm, Range::at_least(0).at_most(50));
  t.get_number("target_frequency_hz", m.target_frequency, 1.0, Range::at_least(0).at_most(100));
  t.get_number("period_s", m.period, 1.0, Range::above(0).at_most(60));
  t.get_number("tracking_rate_hz", m.tracking_rate, 1.0, Range::above(0).at_most(1000));
  t.get_integer("window", m.window, Range::at_least(4).at_most(10000));
  t.get_number("kalman_q", m.kalman_q, 1.0, Range::above(0));
  t.get_number("kalman_r", m.kalman_r, 1.0, Range::above(0));
  t.get_number("fit_gate", m.fit_gate, 1.0, Range::above(0));
  t.get_integer("fit_blocks", m.fit_blocks, Range::at_least(1).at_most(100));
  t.get_number("max_roll_speed_deg_s", m.max_roll_speed, units::kDeg, Range::above(0).at_most(36000));
  std::size_t tracker = 0;
  if (t.get_choice("tracker", tracker, {"em", "ultrasound"})) {
    m.tracker = tracker == 0 ? "em" : "ultrasound";
  }
}

// [assistant]: the session's steering-assistance method and drive mode (assets/scenarios/README.md).
void read_assistant(const Reader& t, AssistantSettings& a) {
  t.allow_only({"method", "drive", "model_stiffness_factor", "tissue_stiffness_n_per_m",
                "max_insertion_speed_mm_s", "max_lateral_speed_mm_s", "max_rotation_speed_deg_s",
                "max_turn_speed_deg_s", "settle_s"});
  static const std::initializer_list<std::string_view> kMethods = {
      "straight-line", "dorileo-steering", "moreira-curvature", "inverse-fe-tracking",
      "force-events", "cem-planning"};
  std::size_t choice = 0;
  if (t.get_choice("method", choice, kMethods)) a.method = std::string(*(kMethods.begin() + choice));
  static const std::initializer_list<std::string_view> kDrives = {"scripted", "manual", "assisted",
                                                                   "autonomous"};
  if (t.get_choice("drive", choice, kDrives)) a.drive = std::string(*(kDrives.begin() + choice));
  t.get_number("model_stiffness_factor", a.model_stiffness_factor, 1.0, Range::above(0).at_most(100));
  t.get_number("tissue_stiffness_n_per_m", a.tissue_stiffness, 1.0, Range::above(0).at_most(1e6));
  t.get_number("max_insertion_speed_mm_s", a.max_insertion_speed, units::kMm, Range::above(0).at_most(100));
  t.get_number("max_lateral_speed_mm_s", a.max_lateral_speed, units::kMm, Range::above(0).at_most(100));
  t.get_number("max_rotation_speed_deg_s", a.max_rotation_speed, units::kDeg, Range::above(0).at_most(3600));
  t.get_number("max_turn_speed_deg_s", a.max_turn_speed, units::kDeg, Range::above(0).at_most(360));
  t.get_number("settle_s", a.settle, 1.0, Range::at_least(0).at_most(60));
}

void read_scenario(const Reader& root, Scenario& s) {
  root.allow_only(
      {"scenario", "simulation", "phantom", "needle", "interaction", "procedure", "targets", "probes",
       "devices", "teleop", "bench", "dorileo", "moreira", "assistant"});
  if (const auto t = root.table("scenario", Need::Required)) read_header(*t, s);
  if (const auto t = root.table("simulation")) read_simulation(*t, s.model.solver, s.max_fe_nodes);
  if (const auto t = root.table("phantom", Need::Required)) read_phantom(*t, s);
  const std::optional<Reader> needle = root.table("needle");
  if (needle) read_needle(*needle, s.model.needle, s.model.interaction);
  if (const auto t = root.table("interaction")) read_interaction(*t, s.model.interaction);
  if (const auto t = root.table("bench")) {
    t->allow_only({"warmup_s"});
    t->get_number("warmup_s", s.bench_warmup, 1.0, Range::at_least(0).at_most(3600));
  }
  const std::optional<Reader> procedure = root.table("procedure");
  if (procedure) read_procedure(*procedure, s.procedure);
  check_depth(procedure, needle, s.procedure, s.model.needle, root.checker());
  for (const Reader& t : root.tables("targets", Need::Optional)) {
    read_target(t, s.targets.emplace_back());
  }
  std::vector<std::string> probe_names;
  for (const Reader& t : root.tables("probes", Need::Optional, 0, 1000)) {
    sim::ProbeParams& p = s.model.probes.emplace_back();
    read_probe(t, p);
    if (std::find(probe_names.begin(), probe_names.end(), p.name) != probe_names.end()) {
      t.fail("name", "must be unique among probes, got " + quote(p.name) + " twice");
    }
    probe_names.push_back(p.name);
    s.probe_lines.push_back(t.line("name"));
  }
  if (const auto t = root.table("dorileo")) read_dorileo(*t, s, s.dorileo.emplace());
  if (const auto t = root.table("moreira")) read_moreira(*t, s.moreira);
  if (const auto t = root.table("assistant")) read_assistant(*t, s.assistant);
  if (const auto devices = root.table("devices")) {
    devices->allow_only({"em_tracker", "force_sensor", "ct", "ultrasound"});
    if (const auto t = devices->table("em_tracker")) read_em_tracker(*t, s.em_tracker, s.igtl_tip_device);
    if (const auto t = devices->table("force_sensor")) read_force_sensor(*t, s.force_sensor);
    if (const auto t = devices->table("ct")) read_ct(*t, s.ct, s.em_tracker.references);
    if (const auto t = devices->table("ultrasound")) {
      s.ultrasound_present = true;
      read_ultrasound(*t, s.ultrasound, s.procedure.direction.normalized());
    }
  }
  if (s.ct.holders.empty()) s.ct.holders = devices::marker_holders(s.em_tracker.references);
  s.ct.needle_bevel_angle = s.model.needle.bevel_angle;  // the CT images the scenario's needle
  s.ultrasound.axis_origin = s.procedure.entry_point;      // the probe follows the insertion axis
  s.ultrasound.axis = s.procedure.direction.normalized();
  {
    // the default beam (+y) across an axis along y: look along +x instead
    const Eigen::Vector3d& n = s.ultrasound.axis;
    const Eigen::Vector3d& b = s.ultrasound.beam_direction;
    if ((b - b.dot(n) * n).norm() < 1e-3) s.ultrasound.beam_direction = Eigen::Vector3d::UnitX();
  }
  const std::optional<Reader> teleop = root.table("teleop");
  if (teleop) read_teleop(*teleop, s.teleop);
  check_device_rate(teleop, s, root.checker());
}

// "file:line:column: TOML syntax error: <toml++'s description>".
std::string syntax_error(const std::string& path, const toml::parse_error& e) {
  return path + ":" + std::to_string(e.source().begin.line) + ":" +
         std::to_string(e.source().begin.column) +
         ": TOML syntax error: " + std::string(e.description());
}

ScenarioLoad failure(std::string message) {
  ScenarioLoad out;
  out.error = std::move(message);
  return out;
}

}  // namespace

// -------------------------------------------------------------------------------------------
// [SECTION] entry points
// -------------------------------------------------------------------------------------------

ScenarioLoad load_scenario(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return failure(path + ": cannot open file");
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  if (in) text << in.rdbuf();
  if (!in || in.bad()) return failure(path + ": cannot open file");
  return parse_scenario(text.view(), path);
}

ScenarioLoad parse_scenario(std::string_view text, const std::string& path) {
  toml::table root;
#if TOML_EXCEPTIONS
  try {
    root = toml::parse(text, std::string_view(path));
  } catch (const toml::parse_error& e) {
    return failure(syntax_error(path, e));
  }
#else
  toml::parse_result parsed = toml::parse(text, std::string_view(path));
  if (!parsed) return failure(syntax_error(path, parsed.error()));
  root = std::move(parsed).table();
#endif

  fs::path folder = fs::path(path).parent_path();
  if (folder.empty()) folder = ".";
  Checker checker(path, folder);
  Scenario s;
  s.path = path;
  s.text = std::string(text);
  read_scenario(Reader(root, "", 0, checker), s);
  if (checker.failed()) return failure(checker.error());
  ScenarioLoad out;
  out.scenario = std::move(s);
  return out;
}

}  // namespace acus::app
