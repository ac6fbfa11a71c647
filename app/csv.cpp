#include "app/csv.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <sstream>

namespace acus::app {

std::string csv_field(std::string_view text) {
  if (text.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(text);
  std::string out;
  out.reserve(text.size() + 2);
  out += '"';
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  out += '"';
  return out;
}

std::string csv_number(double v) {
  if (!std::isfinite(v)) return {};
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

bool CsvWriter::open(const std::string& path, std::string* error) {
  path_ = path;
  out_.open(path, std::ios::binary | std::ios::trunc);
  if (!out_) {
    if (error) *error = "cannot write " + path + ": " + std::strerror(errno);
    return false;
  }
  return true;
}

void CsvWriter::row(const std::vector<std::string>& fields) {
  for (size_t i = 0; i < fields.size(); ++i) {
    if (i) out_ << ',';
    out_ << csv_field(fields[i]);
  }
  out_ << "\r\n";
}

bool CsvWriter::close(std::string* error) {
  out_.flush();
  const bool ok = static_cast<bool>(out_);
  out_.close();
  if (!ok || out_.fail()) {
    if (error) *error = "cannot write " + path_ + " (disk full?)";
    return false;
  }
  return true;
}

int CsvTable::column(std::string_view name) const {
  for (size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

std::optional<CsvTable> parse_csv(std::string_view text, const std::string& name,
                                  std::string* error) {
  std::vector<std::vector<std::string>> records;
  std::vector<int> starts;  // the line each record starts on
  std::vector<std::string> record;
  std::string field;
  int line = 1, record_line = 1;
  auto fail = [&](int at, const std::string& what) -> std::optional<CsvTable> {
    if (error) *error = name + ":" + std::to_string(at) + ": " + what;
    return std::nullopt;
  };
  size_t i = 0;
  const size_t n = text.size();
  bool any = false;  // the current record has started
  while (i < n) {
    char c = text[i];
    if (c == '"' && field.empty()) {
      // quoted field: up to the closing quote, "" is a quote
      const int start = line;
      ++i;
      bool closed = false;
      while (i < n) {
        c = text[i];
        if (c == '"') {
          if (i + 1 < n && text[i + 1] == '"') {
            field += '"';
            i += 2;
            continue;
          }
          ++i;
          closed = true;
          break;
        }
        if (c == '\n') ++line;
        field += c;
        ++i;
      }
      if (!closed) return fail(start, "a quoted field is not closed");
      any = true;
      if (i < n && text[i] != ',' && text[i] != '\r' && text[i] != '\n') {
        return fail(line, "text after the closing quote of a field");
      }
      continue;
    }
    if (c == ',') {
      record.push_back(std::move(field));
      field.clear();
      any = true;
      ++i;
      continue;
    }
    if (c == '\r' || c == '\n') {
      if (c == '\r' && i + 1 < n && text[i + 1] == '\n') ++i;
      ++i;
      record.push_back(std::move(field));
      field.clear();
      records.push_back(std::move(record));
      starts.push_back(record_line);
      record.clear();
      any = false;
      ++line;
      record_line = line;
      continue;
    }
    if (c == '"') return fail(line, "a double quote inside an unquoted field");
    field += c;
    any = true;
    ++i;
  }
  if (any || !field.empty()) {
    record.push_back(std::move(field));
    records.push_back(std::move(record));
    starts.push_back(record_line);
  }
  CsvTable t;
  if (records.empty()) return fail(1, "no header");
  t.header = std::move(records[0]);
  for (size_t r = 1; r < records.size(); ++r) {
    if (records[r].size() != t.header.size()) {
      return fail(starts[r], "record " + std::to_string(r) + " has " +
                                 std::to_string(records[r].size()) + " fields, the header " +
                                 std::to_string(t.header.size()));
    }
    t.rows.push_back(std::move(records[r]));
  }
  return t;
}

std::optional<CsvTable> read_csv(const std::string& path, std::string* error) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    if (error) *error = "cannot read " + path + ": " + std::strerror(errno);
    return std::nullopt;
  }
  std::stringstream s;
  s << f.rdbuf();
  return parse_csv(s.str(), path, error);
}

}  // namespace acus::app
