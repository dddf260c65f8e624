#pragma once
// Private to powerflex::io: a strict reader for the project's small CSV files (one header line,
// comma separated, no quoting). Every error is a LoadError naming path, line and problem.

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace powerflex::io::internal {

/// One data line, split at commas.
struct CsvRow {
  std::size_t line = 0;             ///< 1-based line number in the file
  std::vector<std::string> fields;  ///< as written (no trimming)
};

/// A whole CSV file.
struct CsvFile {
  std::string path;
  std::vector<std::string> header;  ///< fields of line 1
  std::vector<CsvRow> rows;         ///< every non-blank line after the header
};

/// The whole file at `path`, byte for byte. Throws LoadError "<path>: cannot open file" or
/// "<path>: read error".
std::string ReadFileText(const std::string& path);

/// Splits CSV text; `source` (a path or another name) starts every message and becomes
/// CsvFile::path. Accepts "\r\n" line endings, a UTF-8 byte-order mark and trailing blank
/// lines. Throws LoadError when the text is empty or has a blank line inside.
CsvFile ParseCsv(std::string_view text, const std::string& source);

/// ParseCsv(ReadFileText(path), path).
CsvFile ReadCsv(const std::string& path);

/// The header joined with commas, for messages.
std::string JoinHeader(const std::vector<std::string>& header);

/// Strict number parse: the whole of `text` must be a decimal floating-point number
/// (std::from_chars; no leading '+', no whitespace). Infinities and NaN parse.
bool ParseDouble(std::string_view text, double* value);

/// Throws LoadError "<path>:<line>: expected <n> fields (<header>), got <m>" on a mismatch.
void CheckFieldCount(const CsvFile& file, const CsvRow& row);

/// Field `column` (0-based) of `row` as a finite number; throws LoadError naming path, line,
/// column number and name when it is not a number or not finite.
double FiniteField(const CsvFile& file, const CsvRow& row, std::size_t column);

/// "column <k> (<name>)" with k 1-based.
std::string ColumnName(const CsvFile& file, std::size_t column);

/// Shortest round-trip text of a double, for messages.
std::string FormatDouble(double x);

}  // namespace powerflex::io::internal
