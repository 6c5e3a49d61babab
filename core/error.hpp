#pragma once
// Errors for bad input. A bad file, flag or stdin line raises InputError carrying where it
// happened (source, 1-based line, field); the CLI prints what() on one line and exits 2.
#include <stdexcept>
#include <string>

namespace mastsim {

class InputError : public std::runtime_error {
 public:
  // source: a file path, "stdin", or a flag name; line: 1-based, 0 when not line-oriented.
  InputError(std::string source, int line, std::string field, const std::string& message);

  const std::string& source() const { return source_; }
  int line() const { return line_; }
  const std::string& field() const { return field_; }
  const std::string& message() const { return message_; }  // the part after source, line and field

 private:
  std::string source_;
  int line_;
  std::string field_;
  std::string message_;
};

}  // namespace mastsim
