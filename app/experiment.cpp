#include "app/experiment.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "app/commands.h"

namespace acus::app {

namespace {

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

std::string mean_pm_std(double mean, std::optional<double> std_dev, int digits) {
  std::string s = fixed(mean, digits);
  if (std_dev) s += " ± " + fixed(*std_dev, digits);
  return s;
}

// a JSON number, or null for a value that is missing or not finite
nlohmann::json number_or_null(std::optional<double> v) {
  if (!v || !std::isfinite(*v)) return nullptr;
  return *v;
}

}  // namespace

std::pair<double, double> mean_std(const std::vector<double>& v) {
  if (v.empty()) return {0.0, 0.0};
  double mean = 0.0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  if (v.size() < 2) return {mean, 0.0};
  double ss = 0.0;
  for (double x : v) ss += (x - mean) * (x - mean);
  return {mean, std::sqrt(ss / static_cast<double>(v.size() - 1))};
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1.0 - f) + v[i + 1] * f : v[i];
}

std::string verdict(const ExperimentRow& row) {
  if (!row.paper_mean || !std::isfinite(row.ours_mean)) return "";
  const double ours = row.ours_mean, paper = *row.paper_mean;
  // equal at the printed precision (two decimals)
  if (std::abs(ours - paper) < 0.005) return "equal";
  const bool better = row.lower_is_better ? ours < paper : ours > paper;
  return better ? "better" : "worse";
}

std::string format_markdown(const ExperimentResult& r) {
  std::ostringstream os;
  os << "## " << r.experiment;
  if (!r.paper.empty()) os << ": " << r.paper;
  os << "\n\n| case | runs | ours | paper | verdict | note |\n|---|---|---|---|---|---|\n";
  for (const ExperimentRow& row : r.rows) {
    os << "| " << row.case_name << " | " << row.runs << " | "
       << mean_pm_std(row.ours_mean, row.runs > 1 ? std::optional<double>(row.ours_std)
                                                  : std::nullopt, 2)
       << " " << row.unit << " | ";
    if (row.paper_mean) {
      os << mean_pm_std(*row.paper_mean, row.paper_std, 2) << " " << row.unit;
    } else {
      os << "—";
    }
    os << " | " << verdict(row) << " | " << row.note << " |\n";
  }
  if (!r.metrics.empty()) {
    os << "\n";
    for (const auto& [name, value] : r.metrics) os << "- " << name << ": " << value << "\n";
  }
  if (!r.notes.empty()) {
    os << "\nNotes:\n";
    for (const std::string& n : r.notes) os << "- " << n << "\n";
  }
  if (!r.warnings.empty()) {
    os << "\nWarnings:\n";
    for (const std::string& w : r.warnings) os << "- " << w << "\n";
  }
  if (!r.plots.empty()) {
    os << "\nPlots:\n";
    for (const std::string& p : r.plots) os << "- " << p << "\n";
  }
  return os.str();
}

std::string format_json(const ExperimentResult& r) {
  nlohmann::json j;
  j["experiment"] = r.experiment;
  j["paper"] = r.paper;
  nlohmann::json rows = nlohmann::json::array();
  for (const ExperimentRow& row : r.rows) {
    nlohmann::json o;
    o["case"] = row.case_name;
    o["ours_mean_" + row.unit] = number_or_null(row.ours_mean);
    o["ours_std_" + row.unit] = number_or_null(row.ours_std);
    o["paper_mean_" + row.unit] = number_or_null(row.paper_mean);
    o["paper_std_" + row.unit] = number_or_null(row.paper_std);
    o["runs"] = row.runs;
    o["verdict"] = verdict(row);
    if (!row.note.empty()) o["note"] = row.note;
    rows.push_back(std::move(o));
  }
  j["rows"] = std::move(rows);
  nlohmann::json metrics = nlohmann::json::object();
  for (const auto& [name, value] : r.metrics) metrics[name] = number_or_null(value);
  j["metrics"] = std::move(metrics);
  j["notes"] = r.notes;
  j["warnings"] = r.warnings;
  j["plots"] = r.plots;
  return j.dump(2) + "\n";
}

int cmd_experiment(const ExperimentOptions& o) {
  const std::vector<ExperimentInfo>& all = experiment_registry();
  if (o.list) {
    for (const ExperimentInfo& e : all) {
      std::cout << e.name << "  (seed " << e.seed << ", " << e.default_runs
                << " run(s) per case)  " << e.summary << "\n";
    }
    return kExitOk;
  }
  const ExperimentInfo* found = nullptr;
  for (const ExperimentInfo& e : all) {
    if (e.name == o.name) found = &e;
  }
  if (!found) {
    std::cerr << "acus experiment: unknown experiment '" << o.name << "'; known:";
    for (const ExperimentInfo& e : all) std::cerr << " " << e.name;
    std::cerr << "\n";
    return kExitBadInput;
  }
  if (!o.out_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.out_dir, ec);
    if (ec || !std::filesystem::is_directory(o.out_dir)) {
      std::cerr << "acus experiment: --out " << o.out_dir << ": cannot create the directory"
                << (ec ? ": " + ec.message() : std::string()) << "\n";
      return kExitBadInput;
    }
  }
  ExperimentOptions opts = o;
  if (opts.runs <= 0) opts.runs = found->default_runs;
  ExperimentResult result;
  result.experiment = found->name;
  std::string error;
  const int rc = found->run(opts, result, &error);
  if (rc != kExitOk) {
    std::cerr << "acus experiment " << found->name << ": "
              << (error.empty() ? std::string("failed") : error) << "\n";
    return rc;
  }
  if (opts.out_dir.empty()) result.notes.push_back("no --out: plots not written");
  std::cout << (opts.json ? format_json(result) : format_markdown(result));
  return kExitOk;
}

}  // namespace acus::app
