#include "core/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace mastsim {

void write_file_atomic(const std::filesystem::path& path, std::string_view contents) {
  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  std::string tmpl = (dir / ("." + path.filename().string() + ".tmp.XXXXXX")).string();
  const int fd = ::mkstemp(tmpl.data());
  if (fd < 0) {
    throw std::runtime_error(path.string() + ": cannot create a temporary file: " +
                             std::strerror(errno));
  }
  auto fail = [&](const char* what) {
    const std::string reason = std::strerror(errno);
    ::close(fd);
    ::unlink(tmpl.c_str());
    throw std::runtime_error(path.string() + ": " + what + ": " + reason);
  };
  const char* p = contents.data();
  size_t left = contents.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      fail("write failed");
    }
    p += n;
    left -= static_cast<size_t>(n);
  }
  if (::fchmod(fd, 0644) != 0) fail("chmod failed");
  if (::close(fd) != 0) {
    const std::string reason = std::strerror(errno);
    ::unlink(tmpl.c_str());
    throw std::runtime_error(path.string() + ": close failed: " + reason);
  }
  if (::rename(tmpl.c_str(), path.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    ::unlink(tmpl.c_str());
    throw std::runtime_error(path.string() + ": rename failed: " + reason);
  }
}

bool is_atomic_temporary(const std::filesystem::path& path) {
  const std::string name = path.filename().string();
  const size_t tag = name.rfind(".tmp.");
  if (name.size() < 2 || name[0] != '.' || tag == std::string::npos || tag < 2) return false;
  // mkstemp's six characters follow the tag (then the image writers' extension, if any).
  const std::string rest = name.substr(tag + 5);
  return rest.size() >= 6 && (rest.size() == 6 || rest[6] == '.');
}

int remove_atomic_temporaries(const std::filesystem::path& dir) {
  int removed = 0;
  std::error_code ec;
  std::vector<std::filesystem::path> found;
  for (auto it = std::filesystem::recursive_directory_iterator(dir, ec); !ec && it != std::filesystem::recursive_directory_iterator();
       it.increment(ec)) {
    if (it->is_regular_file(ec) && is_atomic_temporary(it->path())) found.push_back(it->path());
  }
  for (const auto& p : found) removed += std::filesystem::remove(p, ec) ? 1 : 0;
  return removed;
}

}  // namespace mastsim
