#include "powerflex/io/digest.h"

#include <openssl/evp.h>

#include <cstring>
#include <stdexcept>

#include "powerflex/io/config_loader.h"

namespace powerflex::io {
namespace {

struct CtxDeleter {
  void operator()(EVP_MD_CTX* ctx) const { EVP_MD_CTX_free(ctx); }
};
using CtxPtr = std::unique_ptr<EVP_MD_CTX, CtxDeleter>;

CtxPtr NewSha256Context() {
  CtxPtr ctx(EVP_MD_CTX_new());
  if (ctx == nullptr || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1) {
    throw std::runtime_error("Sha256: OpenSSL EVP_DigestInit_ex(SHA-256) failed");
  }
  return ctx;
}

std::string ToHex(const unsigned char* bytes, unsigned int size) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string out(2 * static_cast<std::size_t>(size), '0');
  for (unsigned int i = 0; i < size; ++i) {
    out[2 * i] = kDigits[bytes[i] >> 4];
    out[2 * i + 1] = kDigits[bytes[i] & 0x0f];
  }
  return out;
}

void AppendLittleEndian(Sha256* hash, std::uint64_t bits) {
  unsigned char bytes[8];
  for (int i = 0; i < 8; ++i) bytes[i] = static_cast<unsigned char>(bits >> (8 * i));
  hash->Update(bytes, sizeof(bytes));
}

}  // namespace

struct Sha256::Impl {
  CtxPtr ctx = NewSha256Context();
};

Sha256::Sha256() : impl_(std::make_unique<Impl>()) {}
Sha256::~Sha256() = default;
Sha256::Sha256(Sha256&&) noexcept = default;
Sha256& Sha256::operator=(Sha256&&) noexcept = default;

void Sha256::Update(const void* data, std::size_t size) {
  if (size == 0) return;
  if (EVP_DigestUpdate(impl_->ctx.get(), data, size) != 1) {
    throw std::runtime_error("Sha256: OpenSSL EVP_DigestUpdate failed");
  }
}

void Sha256::Update(std::string_view text) { Update(text.data(), text.size()); }

void Sha256::Update(double value) {
  static_assert(sizeof(double) == 8, "IEEE-754 binary64 expected");
  std::uint64_t bits = 0;
  std::memcpy(&bits, &value, sizeof(bits));
  AppendLittleEndian(this, bits);
}

void Sha256::Update(std::int64_t value) {
  AppendLittleEndian(this, static_cast<std::uint64_t>(value));
}

std::string Sha256::HexDigest() const {
  // Finalise a copy, so the stream itself stays open.
  CtxPtr copy(EVP_MD_CTX_new());
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int size = 0;
  if (copy == nullptr || EVP_MD_CTX_copy_ex(copy.get(), impl_->ctx.get()) != 1 ||
      EVP_DigestFinal_ex(copy.get(), digest, &size) != 1) {
    throw std::runtime_error("Sha256: OpenSSL EVP_DigestFinal_ex failed");
  }
  return ToHex(digest, size);
}

std::string Sha256Hex(const void* data, std::size_t size) {
  Sha256 hash;
  hash.Update(data, size);
  return hash.HexDigest();
}

std::string Sha256Hex(std::string_view text) { return Sha256Hex(text.data(), text.size()); }

std::string ConfigDigest(const ProblemConfig& config) {
  return Sha256Hex(ConfigToJson(config).dump());
}

std::string CycleDigest(const DriveCycle& cycle) {
  Sha256 hash;
  hash.Update(cycle.time_step_s);
  for (const double v : cycle.speed_mps) hash.Update(v);
  return hash.HexDigest();
}

}  // namespace powerflex::io
