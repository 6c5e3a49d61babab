#include "core/error.hpp"

namespace mastsim {
namespace {
// Control bytes from the input (a carriage return inside a field name, say) are written as \xNN:
// the message stays one line.
std::string printable(const std::string& s) {
  std::string out;
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) {
      out += "\\x";
      out += "0123456789abcdef"[u >> 4];
      out += "0123456789abcdef"[u & 15];
    } else {
      out += c;
    }
  }
  return out;
}

std::string compose(const std::string& source, int line, const std::string& field,
                    const std::string& message) {
  std::string out = source;
  if (line > 0) out += ":" + std::to_string(line);
  if (!field.empty()) out += ": " + field;
  out += ": " + message;
  return printable(out);
}
}  // namespace

InputError::InputError(std::string source, int line, std::string field, const std::string& message)
    : std::runtime_error(compose(source, line, field, message)),
      source_(std::move(source)),
      line_(line),
      field_(std::move(field)),
      message_(message) {}

}  // namespace mastsim
