#include "sim/needle_catalogue.h"

// Index
// [SECTION] messages: how values and ranges are printed
// [SECTION] Table: a checked view of one TOML table, first error wins
// [SECTION] schema: [materials.<name>] and [[needles]]
// [SECTION] entry points

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <map>
#include <sstream>
#include <utility>

#include "sim/core/units.h"

namespace acus::sim {

namespace {

constexpr double kMaxLengthMm = 1000.0;  // beyond this a needle length is surely a typo
constexpr double kMaxDiameterMm = 10.0;  // a needle, not a rod
constexpr int kMaxBeams = 1000;

// -------------------------------------------------------------------------------------------
// [SECTION] messages
// -------------------------------------------------------------------------------------------

// Up to 10 significant digits, no trailing zeros ("0.5", "-1").
std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

std::string quote(std::string_view s) {
  // built by appends: GCC 12 warns (-Wrestrict, a known false positive) on "\"" + string
  std::string out;
  out.reserve(s.size() + 2);
  out += '"';
  out.append(s);
  out += '"';
  return out;
}

// A scalar as written: `-1`, `0.5`, `20.0`, `nan`, `"text"`, `true`.
std::string value_text(const toml::node& n) {
  if (const auto* i = n.as_integer()) return std::to_string(i->get());
  if (const auto* f = n.as_floating_point()) {
    const double v = f->get();
    if (std::isnan(v)) return "nan";
    if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
    std::string s = fmt(v);
    if (s.find_first_of(".en") == std::string::npos) s += ".0";
    return s;
  }
  if (const auto* s = n.as_string()) return quote(s->get());
  if (const auto* b = n.as_boolean()) return b->get() ? "true" : "false";
  return {};
}

// Any value for "got ...": `string "twenty"`, `integer 3`, `table`.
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
    case toml::node_type::array:
      return "array of " + std::to_string(n.as_array()->size()) + " elements";
    case toml::node_type::table:
      return "table";
    default:
      return "a date or time";
  }
}

template <typename Range>
std::string join(const Range& items, bool quoted) {
  std::string out;
  for (const auto& s : items) {
    if (!out.empty()) out += ", ";
    out += quoted ? quote(s) : std::string(s);
  }
  return out;
}

int line_of(const toml::node& n, int fallback) {
  const int line = static_cast<int>(n.source().begin.line);
  return line > 0 ? line : fallback;
}

// An allowed interval, printed as "> 0 and < 90".
struct Range {
  double lo = -INFINITY;
  bool lo_strict = false;
  double hi = INFINITY;
  bool hi_strict = false;

  bool contains(double x) const {
    return (lo_strict ? x > lo : x >= lo) && (hi_strict ? x < hi : x <= hi);
  }
  std::string text() const {
    std::string s;
    if (std::isfinite(lo)) s = (lo_strict ? "> " : ">= ") + fmt(lo);
    if (std::isfinite(hi))
      s += (s.empty() ? "" : " and ") + std::string(hi_strict ? "< " : "<= ") + fmt(hi);
    return s;
  }
};

Range above(double v) { return {v, true}; }
Range at_least(double v) { return {v, false}; }

// -------------------------------------------------------------------------------------------
// [SECTION] Table
// -------------------------------------------------------------------------------------------

// The first error of the file, "file:line: what".
struct Errors {
  std::string file;
  std::string first;

  bool failed() const { return !first.empty(); }
  void fail(int line, const std::string& what) {
    if (first.empty()) first = file + (line > 0 ? ":" + std::to_string(line) : "") + ": " + what;
  }
};

// A checked view of one TOML table with its dotted path ("needles[3]") for messages.
class Table {
 public:
  Table(const toml::table& t, std::string path, int line, Errors& errors)
      : t_(&t), path_(std::move(path)), line_(line), errors_(&errors) {}

  const toml::table& raw() const { return *t_; }
  int line() const { return line_; }
  Errors& errors() const { return *errors_; }
  std::string path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }
  int line(std::string_view key) const {
    const toml::node* n = t_->get(key);
    return n != nullptr ? line_of(*n, line_) : line_;
  }
  // "<path.key> what" on the key's line.
  void fail(std::string_view key, const std::string& what) const {
    errors_->fail(line(key), path(key) + " " + what);
  }

  // Fails on the first unknown key in file order, listing the allowed ones.
  void allow_only(std::initializer_list<std::string_view> allowed) const {
    if (errors_->failed()) return;
    const toml::key* first = nullptr;
    for (const auto& [key, value] : *t_) {
      if (std::find(allowed.begin(), allowed.end(), key.str()) != allowed.end()) continue;
      if (first == nullptr || key.source().begin < first->source().begin) first = &key;
    }
    if (first == nullptr) return;
    const int l = static_cast<int>(first->source().begin.line);
    errors_->fail(l > 0 ? l : line_, "unknown key '" + path(first->str()) +
                                         "' (expected one of: " + join(allowed, false) + ")");
  }

  // The node of `key`, or nullptr (with an error if it is required).
  const toml::node* node(std::string_view key, bool required) const {
    if (errors_->failed()) return nullptr;
    const toml::node* n = t_->get(key);
    if (n == nullptr && required) errors_->fail(line_, "missing required key '" + path(key) + "'");
    return n;
  }

  // A finite number within `r` (integers are accepted), scaled by `unit`.
  bool number(std::string_view key, double& out, double unit, const Range& r, bool required) const {
    const toml::node* n = node(key, required);
    if (n == nullptr) return false;
    double v = 0.0;
    if (const auto* i = n->as_integer()) {
      v = static_cast<double>(i->get());
    } else if (const auto* f = n->as_floating_point()) {
      v = f->get();
    } else {
      fail(key, "must be a number, got " + describe(*n));
      return false;
    }
    if (!std::isfinite(v)) {
      fail(key, "must be a finite number, got " + value_text(*n));
      return false;
    }
    if (!r.contains(v)) {
      fail(key, "must be " + r.text() + ", got " + value_text(*n));
      return false;
    }
    out = v * unit;
    return true;
  }

  // An integer (floats are refused) within `r`.
  bool integer(std::string_view key, int& out, const Range& r, bool required) const {
    const toml::node* n = node(key, required);
    if (n == nullptr) return false;
    const auto* i = n->as_integer();
    if (i == nullptr) {
      fail(key, "must be an integer, got " + describe(*n));
      return false;
    }
    if (!r.contains(static_cast<double>(i->get()))) {
      fail(key, "must be " + r.text() + ", got " + value_text(*n));
      return false;
    }
    out = static_cast<int>(i->get());
    return true;
  }

  // A string, non-empty if asked.
  bool string(std::string_view key, std::string& out, bool non_empty, bool required) const {
    const toml::node* n = node(key, required);
    if (n == nullptr) return false;
    const auto* s = n->as_string();
    if (s == nullptr || (non_empty && s->get().empty())) {
      fail(key, std::string(non_empty ? "must be a non-empty string" : "must be a string") +
                    ", got " + (s == nullptr ? describe(*n) : "an empty string"));
      return false;
    }
    out = s->get();
    return true;
  }

  // A sub-table.
  std::optional<Table> table(std::string_view key, bool required) const {
    const toml::node* n = node(key, required);
    if (n == nullptr) return std::nullopt;
    const toml::table* t = n->as_table();
    if (t == nullptr) {
      fail(key, "must be a table, got " + describe(*n));
      return std::nullopt;
    }
    return Table(*t, path(key), line_of(*n, line_), *errors_);
  }

  // An array of tables ([[key]]) with at least one entry.
  std::vector<Table> tables(std::string_view key, bool required) const {
    std::vector<Table> out;
    const toml::node* n = node(key, required);
    if (n == nullptr) return out;
    const toml::array* a = n->as_array();
    if (a == nullptr || a->empty()) {
      fail(key, "must be a non-empty array of tables ([[" + path(key) + "]]), got " + describe(*n));
      return out;
    }
    for (std::size_t i = 0; i < a->size(); ++i) {
      const toml::node& e = *a->get(i);
      const std::string p = path(key) + "[" + std::to_string(i) + "]";
      const toml::table* t = e.as_table();
      if (t == nullptr) {
        errors_->fail(line_of(e, line_), p + " must be a table, got " + describe(e));
        return {};
      }
      out.emplace_back(*t, p, line_of(e, line_), *errors_);
    }
    return out;
  }

 private:
  const toml::table* t_;
  std::string path_;
  int line_;
  Errors* errors_;
};

// -------------------------------------------------------------------------------------------
// [SECTION] schema
// -------------------------------------------------------------------------------------------

struct MaterialSpec {
  double young_modulus = 0.0;  // [Pa]
  double poisson_ratio = 0.0;  // [-]
  double shear_modulus = 0.0;  // [Pa]
  double density = 0.0;        // [kg/m^3]
};

// [materials.<name>]: young_modulus_gpa, poisson_ratio, density_kg_m3, optional
// shear_modulus_gpa (default E / (2(1 + ν))).
std::map<std::string, MaterialSpec> read_materials(const Table& t) {
  std::map<std::string, MaterialSpec> out;
  for (const auto& [key, value] : t.raw()) {
    if (t.errors().failed()) break;
    const std::string name(key.str());
    const std::optional<Table> m = t.table(name, true);
    if (!m) break;
    m->allow_only({"young_modulus_gpa", "poisson_ratio", "shear_modulus_gpa", "density_kg_m3"});
    MaterialSpec s;
    m->number("young_modulus_gpa", s.young_modulus, units::kGPa, above(0), true);
    m->number("poisson_ratio", s.poisson_ratio, 1.0, Range{0.0, false, 0.5, true}, true);
    if (!m->number("shear_modulus_gpa", s.shear_modulus, units::kGPa, above(0), false)) {
      s.shear_modulus = s.young_modulus / (2.0 * (1.0 + s.poisson_ratio));
    }
    m->number("density_kg_m3", s.density, 1.0, above(0), true);
    out.emplace(name, s);
  }
  return out;
}

// One [[needles]] entry.
void read_needle(const Table& t, const std::map<std::string, MaterialSpec>& materials,
                 NeedleSpec& out) {
  t.allow_only({"name", "description", "material", "length_mm", "outer_diameter_mm",
                "inner_diameter_mm", "bevel_angle_deg", "beams"});
  NeedleParams& n = out.needle;
  out.line = t.line();
  t.string("name", n.name, true, true);
  t.string("description", out.description, false, false);
  if (t.string("material", out.material, true, true) && !materials.count(out.material)) {
    std::vector<std::string> known;
    for (const auto& [name, m] : materials) known.push_back(name);
    t.fail("material", "must be one of the [materials] tables (" + join(known, true) + "), got " +
                           quote(out.material));
  }
  if (t.number("length_mm", n.length, units::kMm, above(0), true) &&
      n.length > units::mm(kMaxLengthMm)) {
    t.fail("length_mm", "must be <= " + fmt(kMaxLengthMm) + ", got " + fmt(units::to_mm(n.length)));
  }
  if (t.number("outer_diameter_mm", n.outer_diameter, units::kMm, above(0), true) &&
      n.outer_diameter > units::mm(kMaxDiameterMm)) {
    t.fail("outer_diameter_mm",
           "must be <= " + fmt(kMaxDiameterMm) + ", got " + fmt(units::to_mm(n.outer_diameter)));
  }
  n.inner_diameter = 0.0;
  if (t.number("inner_diameter_mm", n.inner_diameter, units::kMm, at_least(0), false) &&
      n.inner_diameter >= n.outer_diameter) {
    t.fail("inner_diameter_mm", "must be < outer_diameter_mm (" +
                                    fmt(units::to_mm(n.outer_diameter)) + "), got " +
                                    fmt(units::to_mm(n.inner_diameter)));
  }
  t.number("bevel_angle_deg", n.bevel_angle, units::kDeg, Range{0.0, true, 90.0, true}, true);
  if (t.integer("beams", n.beams, at_least(2), true) && n.beams > kMaxBeams) {
    t.fail("beams", "must be <= " + std::to_string(kMaxBeams) + ", got " + std::to_string(n.beams));
  }
  if (t.errors().failed()) return;
  const MaterialSpec& m = materials.at(out.material);
  n.young_modulus = m.young_modulus;
  n.shear_modulus = m.shear_modulus;
  out.poisson_ratio = m.poisson_ratio;
  out.density = m.density;
  n.density = m.density;
}

void read_catalogue(const Table& root, NeedleCatalogue& c) {
  root.allow_only({"materials", "needles"});
  const std::optional<Table> mats = root.table("materials", true);
  if (!mats) return;
  const std::map<std::string, MaterialSpec> materials = read_materials(*mats);
  if (root.errors().failed()) return;
  if (materials.empty()) {
    root.fail("materials", "must define at least one material ([materials.<name>])");
    return;
  }
  const std::vector<Table> needles = root.tables("needles", true);
  for (const Table& t : needles) {
    NeedleSpec spec;
    read_needle(t, materials, spec);
    if (root.errors().failed()) return;
    for (const NeedleSpec& other : c.needles) {
      if (other.needle.name == spec.needle.name) {
        t.fail("name", "must be unique, got " + quote(spec.needle.name) + " (also on line " +
                           std::to_string(other.line) + ")");
        return;
      }
    }
    c.needles.push_back(std::move(spec));
  }
}

NeedleCatalogueLoad failure(std::string message) {
  NeedleCatalogueLoad out;
  out.error = std::move(message);
  return out;
}

}  // namespace

// -------------------------------------------------------------------------------------------
// [SECTION] entry points
// -------------------------------------------------------------------------------------------

std::vector<std::string> NeedleCatalogue::names() const {
  std::vector<std::string> out;
  out.reserve(needles.size());
  for (const NeedleSpec& n : needles) out.push_back(n.needle.name);
  return out;
}

NeedleCatalogueLoad load_needle_catalogue(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return failure(path + ": cannot open file");
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  if (in) text << in.rdbuf();
  if (!in || in.bad()) return failure(path + ": cannot open file");
  return parse_needle_catalogue(text.view(), path);
}

NeedleCatalogueLoad parse_needle_catalogue(std::string_view text, const std::string& path) {
  toml::table root;
  const auto syntax = [&](const toml::parse_error& e) {
    return failure(path + ":" + std::to_string(e.source().begin.line) + ":" +
                   std::to_string(e.source().begin.column) +
                   ": TOML syntax error: " + std::string(e.description()));
  };
#if TOML_EXCEPTIONS
  try {
    root = toml::parse(text, std::string_view(path));
  } catch (const toml::parse_error& e) {
    return syntax(e);
  }
#else
  toml::parse_result parsed = toml::parse(text, std::string_view(path));
  if (!parsed) return syntax(parsed.error());
  root = std::move(parsed).table();
#endif
  Errors errors{path, {}};
  NeedleCatalogue c;
  c.path = path;
  read_catalogue(Table(root, "", 0, errors), c);
  if (errors.failed()) return failure(errors.first);
  NeedleCatalogueLoad out;
  out.catalogue = std::move(c);
  return out;
}

NeedleLookup find_needle(const NeedleCatalogue& catalogue, std::string_view name) {
  NeedleLookup out;
  for (const NeedleSpec& n : catalogue.needles) {
    if (n.needle.name == name) {
      out.spec = n;
      return out;
    }
  }
  out.error = "unknown needle " + quote(name) + " in " + catalogue.path +
              " (known: " + join(catalogue.names(), true) + ")";
  return out;
}

}  // namespace acus::sim
