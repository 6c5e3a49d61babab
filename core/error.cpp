#include "core/error.hpp"

namespace mastsim {
namespace {
std::string compose(const std::string& source, int line, const std::string& field,
                    const std::string& message) {
  std::string out = source;
  if (line > 0) out += ":" + std::to_string(line);
  if (!field.empty()) out += ": " + field;
  out += ": " + message;
  return out;
}
}  // namespace

InputError::InputError(std::string source, int line, std::string field, const std::string& message)
    : std::runtime_error(compose(source, line, field, message)),
      source_(std::move(source)),
      line_(line),
      field_(std::move(field)) {}

}  // namespace mastsim
