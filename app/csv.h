#pragma once
// CSV files as RFC 4180 describes them, for spreadsheets (issue 8 item 7): records end in
// CRLF, fields are separated by commas, a field holding a comma, a double quote, CR or LF is
// enclosed in double quotes and its double quotes are doubled. Numbers are written in the
// shortest form that reads back to the same double (std::to_chars); a non-finite number is an
// empty field. The reader takes what the writer writes (and LF-only files).

#include <fstream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace acus::app {

/// One field as it goes into a record (quoted when it needs to be).
std::string csv_field(std::string_view text);
/// A number as a field: shortest round-trip form, "" for NaN or infinity.
std::string csv_number(double v);

/// Writes a CSV file record by record.
class CsvWriter {
 public:
  /// Creates `path`; false and `error` ("cannot write PATH: reason") when it cannot.
  bool open(const std::string& path, std::string* error);
  /// One record of raw field texts (each quoted as needed).
  void row(const std::vector<std::string>& fields);
  /// Flushes and closes; false and `error` when the file could not be written completely.
  bool close(std::string* error);
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::ofstream out_;
};

/// A parsed CSV file: the header and the records (each a vector of unquoted fields).
struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  /// Index of the column named `name`, -1 when there is none.
  int column(std::string_view name) const;
};

/// Parses CSV text; nullopt and `error` ("NAME:LINE: ...") for an unterminated quoted field,
/// a quote inside an unquoted field, text after a closing quote, or a record whose field count
/// differs from the header's.
std::optional<CsvTable> parse_csv(std::string_view text, const std::string& name,
                                  std::string* error);
/// Reads and parses a CSV file.
std::optional<CsvTable> read_csv(const std::string& path, std::string* error);

}  // namespace acus::app
