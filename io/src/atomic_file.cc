#include "powerflex/io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace powerflex::io {
namespace {

std::string SysError(const std::string& path, const std::string& what) {
  return path + ": " + what + ": " + std::strerror(errno);
}

}  // namespace

std::string TemporaryPathOf(const std::string& path) { return path + ".tmp"; }

void WriteFileAtomically(const std::string& path, const std::string& text,
                         Durability durability) {
  const std::string tmp = TemporaryPathOf(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(SysError(tmp, "cannot open for writing"));
  auto fail = [&](const std::string& what) {
    const std::string err = SysError(tmp, what);
    ::close(fd);
    ::unlink(tmp.c_str());
    throw std::runtime_error(err);
  };
  std::size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail("write failed");
    written += static_cast<std::size_t>(n);
  }
  if (durability == Durability::kDurable && ::fsync(fd) != 0) fail("fsync failed");
  if (::close(fd) != 0) {
    const std::string err = SysError(tmp, "close failed");
    ::unlink(tmp.c_str());
    throw std::runtime_error(err);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string err = SysError(path, "cannot rename " + tmp + " to it");
    ::unlink(tmp.c_str());
    throw std::runtime_error(err);
  }
  if (durability == Durability::kDurable) {
    const std::string dir = std::filesystem::path(path).parent_path().string();
    const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd >= 0) {
      ::fsync(dfd);  // best effort: the rename is durable once the directory is
      ::close(dfd);
    }
  }
}

}  // namespace powerflex::io
