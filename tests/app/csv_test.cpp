// app/csv.h: RFC 4180 quoting, CRLF records, numbers that read back, malformed text named
// by its line (issue 8 item 7).

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "app/csv.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

fs::path temp_dir(const std::string& tag) {
  const fs::path d =
      fs::temp_directory_path() / ("acus_export_" + tag + "_" + std::to_string(::getpid()) + "_" +
                                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// ---------------------------------------------------------------------------------------------
// CSV

TEST(Csv, QuotesExactlyTheFieldsRfc4180SaysMustBe) {
  // RFC 4180 section 2, rules 5-7: fields with a comma, a double quote or a line break are
  // enclosed in double quotes, and a double quote inside is written twice
  EXPECT_EQ(csv_field("plain"), "plain");
  EXPECT_EQ(csv_field(""), "");
  EXPECT_EQ(csv_field("  spaces kept  "), "  spaces kept  ");
  EXPECT_EQ(csv_field("gelatin, 25 kPa"), "\"gelatin, 25 kPa\"");
  EXPECT_EQ(csv_field("the \"skin\" layer"), "\"the \"\"skin\"\" layer\"");
  EXPECT_EQ(csv_field("two\nlines"), "\"two\nlines\"");
  EXPECT_EQ(csv_field("cr\rhere"), "\"cr\rhere\"");
  EXPECT_EQ(csv_field("\""), "\"\"\"\"");
  EXPECT_EQ(csv_field("µ° UTF-8"), "µ° UTF-8");
}

TEST(Csv, WritesRecordsWithCrlfAndReadsThemBack) {
  const fs::path d = temp_dir("csv");
  const std::string path = (d / "t.csv").string();
  const std::vector<std::vector<std::string>> rows = {{"kind", "layer", "note"},
                                                      {"puncture", "gelatin, 25 kPa", "say \"hi\""},
                                                      {"layer_exit", "", "two\r\nlines"},
                                                      {"contact", "a,\"b\",c", "\"\""}};
  CsvWriter w;
  std::string error;
  ASSERT_TRUE(w.open(path, &error)) << error;
  for (const auto& r : rows) w.row(r);
  ASSERT_TRUE(w.close(&error)) << error;
  // the bytes, written out by hand from the RFC's rules
  EXPECT_EQ(slurp(path),
            "kind,layer,note\r\n"
            "puncture,\"gelatin, 25 kPa\",\"say \"\"hi\"\"\"\r\n"
            "layer_exit,,\"two\r\nlines\"\r\n"
            "contact,\"a,\"\"b\"\",c\",\"\"\"\"\"\"\r\n");
  const auto t = read_csv(path, &error);
  ASSERT_TRUE(t) << error;
  EXPECT_EQ(t->header, rows[0]);
  ASSERT_EQ(t->rows.size(), 3u);
  for (size_t i = 0; i < 3; ++i) EXPECT_EQ(t->rows[i], rows[i + 1]) << i;
  EXPECT_EQ(t->column("note"), 2);
  EXPECT_EQ(t->column("missing"), -1);
  fs::remove_all(d);
}

TEST(Csv, NumbersReadBackToTheSameDouble) {
  for (double v : {0.1, -1.0 / 3.0, 6.02214076e23, 1e-300, 0.0, -0.0, 123456789.125}) {
    const std::string s = csv_number(v);
    EXPECT_EQ(std::strtod(s.c_str(), nullptr), v) << s;
  }
  EXPECT_EQ(csv_number(0.5), "0.5");
  EXPECT_EQ(csv_number(std::nan("")), "");
  EXPECT_EQ(csv_number(INFINITY), "");
}

TEST(Csv, MalformedTextIsRejectedWithItsLine) {
  std::string error;
  EXPECT_FALSE(parse_csv("a,b\r\n1,\"open\r\n2,3\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:2: a quoted field is not closed");
  EXPECT_FALSE(parse_csv("a,b\r\n1,2\r\n3\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:3: record 2 has 1 fields, the header 2");
  EXPECT_FALSE(parse_csv("a,b\r\n1,x\"y\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:2: a double quote inside an unquoted field");
  EXPECT_FALSE(parse_csv("a,b\r\n\"1\"x,2\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:2: text after the closing quote of a field");
  // a quoted line break does not count as a record's end, and LF-only files read too
  const auto t = parse_csv("a,b\n\"1\n2\",3\n4,5\n", "y.csv", &error);
  ASSERT_TRUE(t) << error;
  ASSERT_EQ(t->rows.size(), 2u);
  EXPECT_EQ(t->rows[0][0], "1\n2");
  EXPECT_FALSE(parse_csv("a,b\n\"1\n2\",3\n4\n", "y.csv", &error));
  EXPECT_EQ(error, "y.csv:4: record 2 has 1 fields, the header 2");
}

}  // namespace
}  // namespace acus::app
