#include "csv.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <iterator>
#include <system_error>

#include "powerflex/io/errors.h"

namespace powerflex::io::internal {
namespace {

bool IsBlank(std::string_view line) {
  return line.find_first_not_of(" \t") == std::string_view::npos;
}

std::vector<std::string> SplitCommas(std::string_view line) {
  std::vector<std::string> fields;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      fields.emplace_back(line.substr(start));
      return fields;
    }
    fields.emplace_back(line.substr(start, comma - start));
    start = comma + 1;
  }
}

}  // namespace

std::string ReadFileText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw LoadError(path + ": cannot open file");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw LoadError(path + ": read error");
  return text;
}

CsvFile ReadCsv(const std::string& path) { return ParseCsv(ReadFileText(path), path); }

CsvFile ParseCsv(std::string_view text, const std::string& source) {
  const std::string& path = source;
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);

  std::vector<std::string_view> lines;
  std::string_view rest(text);
  while (!rest.empty()) {
    const std::size_t nl = rest.find('\n');
    std::string_view line = rest.substr(0, nl);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    if (nl == std::string_view::npos) break;
    rest.remove_prefix(nl + 1);
  }
  while (!lines.empty() && IsBlank(lines.back())) lines.pop_back();
  if (lines.empty()) throw LoadError(path + ": file is empty");

  CsvFile file;
  file.path = path;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (IsBlank(lines[i])) throw LoadError(path, i + 1, "blank line inside the data");
    if (i == 0) {
      file.header = SplitCommas(lines[i]);
    } else {
      file.rows.push_back(CsvRow{i + 1, SplitCommas(lines[i])});
    }
  }
  return file;
}

std::string JoinHeader(const std::vector<std::string>& header) {
  std::string out;
  for (std::size_t i = 0; i < header.size(); ++i) out += (i == 0 ? "" : ",") + header[i];
  return out;
}

bool ParseDouble(std::string_view text, double* value) {
  if (text.empty()) return false;
  const char* const end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, *value);
  return result.ec == std::errc() && result.ptr == end;
}

void CheckFieldCount(const CsvFile& file, const CsvRow& row) {
  if (row.fields.size() == file.header.size()) return;
  throw LoadError(file.path, row.line,
                  "expected " + std::to_string(file.header.size()) + " fields (" +
                      JoinHeader(file.header) + "), got " + std::to_string(row.fields.size()));
}

std::string ColumnName(const CsvFile& file, std::size_t column) {
  return "column " + std::to_string(column + 1) + " (" + file.header.at(column) + ")";
}

double FiniteField(const CsvFile& file, const CsvRow& row, std::size_t column) {
  const std::string& text = row.fields.at(column);
  double value = 0.0;
  if (!ParseDouble(text, &value)) {
    throw LoadError(file.path, row.line,
                    ColumnName(file, column) + ": '" + text + "' is not a number");
  }
  if (!std::isfinite(value)) {
    throw LoadError(file.path, row.line,
                    ColumnName(file, column) + ": '" + text + "' is not finite");
  }
  return value;
}

std::string FormatDouble(double x) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof(buf), x);
  return std::string(buf, result.ptr);
}

}  // namespace powerflex::io::internal
