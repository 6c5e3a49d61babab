// The OpenImageIO backend of io/image_io.hpp, built as a loadable module (libmastsim_oiio.so):
// Debian's OpenImageIO pulls in some 260 shared libraries, so only processes that touch images
// load it (io/image_io.cpp).
#include "io/image_io.hpp"
#include "io/image_io_api.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>
#include <stdexcept>
#include <string_view>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wpedantic"
#include <OpenImageIO/imageio.h>
#pragma GCC diagnostic pop

#include "core/error.hpp"

namespace mastsim::io::oiio {
namespace {

namespace fs = std::filesystem;
using OIIO::ImageInput;
using OIIO::ImageOutput;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

constexpr const char* kBitsAttr = "mastsim:bits";

void check_size(int width, int height, const void* data) {
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("image size must be positive, got " + std::to_string(width) + "x" +
                                std::to_string(height));
  }
  if (static_cast<int64_t>(width) * height > (int64_t{1} << 31)) {
    throw std::invalid_argument("image too large: " + std::to_string(width) + "x" +
                                std::to_string(height));
  }
  if (data == nullptr) throw std::invalid_argument("image data is null");
}

void check_dn(int width, int height, const uint16_t* dn, int bits) {
  check_size(width, height, dn);
  if (bits != 8 && bits != 12 && bits != 16) {
    throw std::invalid_argument("bits must be 8, 12 or 16, got " + std::to_string(bits));
  }
  const uint32_t max = (1u << bits) - 1u;
  const size_t n = static_cast<size_t>(width) * static_cast<size_t>(height);
  for (size_t i = 0; i < n; ++i) {
    if (dn[i] > max) {
      throw std::invalid_argument("DN " + std::to_string(dn[i]) + " at pixel " +
                                  std::to_string(i) + " exceeds " + std::to_string(max) +
                                  " for bits = " + std::to_string(bits));
    }
  }
}

// Removes the temporary file unless released.
class TempFile {
 public:
  TempFile(const fs::path& target, std::string_view ext) {
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    path_ = (dir / ("." + target.filename().string() + ".tmp.XXXXXX" + std::string(ext))).string();
    const int fd = ::mkstemps(path_.data(), static_cast<int>(ext.size()));
    if (fd < 0) {
      throw std::runtime_error(target.string() + ": cannot create a temporary file: " +
                               std::strerror(errno));
    }
    ::close(fd);
    active_ = true;
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  ~TempFile() {
    if (active_) ::unlink(path_.c_str());
  }
  const std::string& path() const { return path_; }
  void release() { active_ = false; }

 private:
  std::string path_;
  bool active_ = false;
};

void add_metadata(ImageSpec& spec, const Metadata& metadata) {
  for (const auto& [name, value] : metadata) {
    if (name.empty()) throw std::invalid_argument("metadata name is empty");
    spec.attribute(name, value);
  }
}

// Writes `data` (in `format`) with `spec` to a temporary file of extension `ext` next to `path`,
// then renames it into place.
void write_atomic(const fs::path& path, std::string_view ext, ImageSpec spec, TypeDesc format,
                  const void* data) {
  // No timestamps unless the caller asked for one: bytes depend on the data only. The TIFF and
  // OpenEXR writers stamp the current time when "DateTime" is absent; an empty value suppresses
  // the TIFF tag and leaves an empty EXR "capDate".
  if (ext != ".png" && !spec.find_attribute("DateTime")) spec.attribute("DateTime", "");
  TempFile tmp(path, ext);
  auto fail = [&](const std::string& what, const std::string& oiio_error) {
    throw std::runtime_error(path.string() + ": " + what +
                             (oiio_error.empty() ? std::string() : ": " + oiio_error));
  };
  auto out = ImageOutput::create(tmp.path());
  if (!out) fail("cannot create an image writer", OIIO::geterror());
  if (!out->open(tmp.path(), spec)) fail("cannot open for writing", out->geterror());
  if (!out->write_image(format, data)) {
    const std::string err = out->geterror();
    out->close();
    fail("write failed", err);
  }
  if (!out->close()) fail("close failed", out->geterror());
  out.reset();
  if (::chmod(tmp.path().c_str(), 0644) != 0) fail("chmod failed", std::strerror(errno));
  if (::rename(tmp.path().c_str(), path.c_str()) != 0) fail("rename failed", std::strerror(errno));
  tmp.release();
}

ImageSpec u16_spec(int width, int height, bool eight_bit) {
  ImageSpec spec(width, height, 1, eight_bit ? TypeDesc::UINT8 : TypeDesc::UINT16);
  spec.channelnames = {"Y"};
  return spec;
}

Metadata string_attributes(const ImageSpec& spec) {
  Metadata out;
  for (const auto& p : spec.extra_attribs) {
    if (p.type() == OIIO::TypeString) out.emplace_back(p.name().string(), p.get_string(1 << 20));
  }
  return out;
}

[[noreturn]] void input_error(const fs::path& path, const std::string& field,
                              const std::string& message) {
  throw InputError(path.string(), 0, field, message);
}

std::unique_ptr<ImageInput> open_input(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) input_error(path, "", "no such file");
  if (fs::is_directory(path, ec)) input_error(path, "", "is a directory, not an image");
  auto in = ImageInput::open(path.string());
  if (!in) {
    std::string err = OIIO::geterror();
    if (err.empty()) err = "unknown error";
    input_error(path, "", "cannot read image: " + err);
  }
  const ImageSpec& spec = in->spec();
  if (spec.width <= 0 || spec.height <= 0 || spec.depth != 1 ||
      static_cast<int64_t>(spec.width) * spec.height * spec.nchannels > (int64_t{1} << 31)) {
    input_error(path, "size", "unsupported image size " + std::to_string(spec.width) + "x" +
                                  std::to_string(spec.height) + "x" + std::to_string(spec.depth));
  }
  return in;
}

void read_all(ImageInput& in, const fs::path& path, TypeDesc format, void* data) {
  if (!in.read_image(0, 0, 0, in.spec().nchannels, format, data)) {
    std::string err = in.geterror();
    if (err.empty()) err = "unknown error";
    input_error(path, "", "corrupt image: " + err);
  }
}

}  // namespace

void write_png(const fs::path& path, int width, int height, const uint16_t* dn, int bits,
               const Metadata& metadata) {
  check_dn(width, height, dn, bits);
  ImageSpec spec = u16_spec(width, height, bits == 8);
  add_metadata(spec, metadata);
  spec.attribute(kBitsAttr, std::to_string(bits));
  if (bits == 8) {
    const size_t n = static_cast<size_t>(width) * static_cast<size_t>(height);
    std::vector<uint8_t> bytes(n);
    for (size_t i = 0; i < n; ++i) bytes[i] = static_cast<uint8_t>(dn[i]);
    write_atomic(path, ".png", spec, TypeDesc::UINT8, bytes.data());
  } else {
    write_atomic(path, ".png", spec, TypeDesc::UINT16, dn);
  }
}

void write_tiff(const fs::path& path, int width, int height, const uint16_t* dn, int bits,
                const Metadata& metadata) {
  check_dn(width, height, dn, bits);
  ImageSpec spec = u16_spec(width, height, false);
  add_metadata(spec, metadata);
  // TIFF keeps only the tags it knows: the DN depth goes on a line of ImageDescription.
  std::string description = spec.get_string_attribute("ImageDescription");
  if (!description.empty() && description.back() != '\n') description += '\n';
  description += std::string(kBitsAttr) + "=" + std::to_string(bits);
  spec.attribute("ImageDescription", description);
  spec.attribute("compression", "zip");
  write_atomic(path, ".tif", spec, TypeDesc::UINT16, dn);
}

void write_exr_float(const fs::path& path, int width, int height, const float* data,
                     const Metadata& metadata) {
  check_size(width, height, data);
  ImageSpec spec(width, height, 1, TypeDesc::FLOAT);
  spec.channelnames = {"Y"};
  add_metadata(spec, metadata);
  spec.attribute("compression", "zip");
  write_atomic(path, ".exr", spec, TypeDesc::FLOAT, data);
}

void write_ids_png(const fs::path& path, int width, int height, const uint16_t* ids,
                   const Metadata& metadata) {
  check_size(width, height, ids);
  ImageSpec spec = u16_spec(width, height, false);
  add_metadata(spec, metadata);
  write_atomic(path, ".png", spec, TypeDesc::UINT16, ids);
}

ImageU16 read_image_u16(const fs::path& path, int expected_channels) {
  auto in = open_input(path);
  const ImageSpec& spec = in->spec();
  if (expected_channels > 0 && spec.nchannels != expected_channels) {
    input_error(path, "channels", "expected " + std::to_string(expected_channels) +
                                      " channel(s), found " + std::to_string(spec.nchannels));
  }
  const auto base = spec.format.basetype;
  if (base != TypeDesc::UINT8 && base != TypeDesc::UINT16) {
    input_error(path, "format", "expected an 8- or 16-bit integer image, found " +
                                    std::string(spec.format.c_str()));
  }
  ImageU16 img;
  img.width = spec.width;
  img.height = spec.height;
  img.channels = spec.nchannels;
  img.metadata = string_attributes(spec);
  const size_t n = static_cast<size_t>(spec.width) * static_cast<size_t>(spec.height) *
                   static_cast<size_t>(spec.nchannels);
  img.data.resize(n);
  const int container_bits = base == TypeDesc::UINT8 ? 8 : 16;
  if (container_bits == 8) {
    std::vector<uint8_t> bytes(n);
    read_all(*in, path, TypeDesc::UINT8, bytes.data());
    for (size_t i = 0; i < n; ++i) img.data[i] = bytes[i];
  } else {
    read_all(*in, path, TypeDesc::UINT16, img.data.data());
  }
  img.bits = container_bits;
  // "mastsim:bits": its own attribute (PNG), or a line of ImageDescription (TIFF).
  std::string bits_text = spec.get_string_attribute(kBitsAttr);
  if (bits_text.empty()) {
    const std::string desc = spec.get_string_attribute("ImageDescription");
    const std::string key = std::string(kBitsAttr) + "=";
    size_t pos = 0;
    while (pos < desc.size()) {
      size_t end = desc.find('\n', pos);
      if (end == std::string::npos) end = desc.size();
      if (desc.compare(pos, key.size(), key) == 0) {
        bits_text = desc.substr(pos + key.size(), end - pos - key.size());
      }
      pos = end + 1;
    }
  }
  if (!bits_text.empty()) {
    int bits = 0;
    const auto [ptr, ec] =
        std::from_chars(bits_text.data(), bits_text.data() + bits_text.size(), bits);
    if (ec != std::errc() || ptr != bits_text.data() + bits_text.size() ||
        (bits != 8 && bits != 12 && bits != 16) || bits > container_bits) {
      input_error(path, kBitsAttr,
                  "expected 8, 12 or 16 (at most the file's " + std::to_string(container_bits) +
                      " bits), found '" + bits_text + "'");
    }
    const uint32_t max = (1u << bits) - 1u;
    for (size_t i = 0; i < n; ++i) {
      if (img.data[i] > max) {
        input_error(path, kBitsAttr,
                    "value " + std::to_string(img.data[i]) + " at sample " + std::to_string(i) +
                        " exceeds " + std::to_string(max));
      }
    }
    img.bits = bits;
  }
  return img;
}

ImageF32 read_exr_float(const fs::path& path) {
  auto in = open_input(path);
  const ImageSpec& spec = in->spec();
  if (spec.nchannels != 1) {
    input_error(path, "channels",
                "expected 1 channel, found " + std::to_string(spec.nchannels));
  }
  const auto base = spec.format.basetype;
  if (base != TypeDesc::FLOAT && base != TypeDesc::HALF) {
    input_error(path, "format",
                "expected a float image, found " + std::string(spec.format.c_str()));
  }
  ImageF32 img;
  img.width = spec.width;
  img.height = spec.height;
  img.metadata = string_attributes(spec);
  img.data.resize(static_cast<size_t>(spec.width) * static_cast<size_t>(spec.height));
  read_all(*in, path, TypeDesc::FLOAT, img.data.data());
  return img;
}

}  // namespace mastsim::io::oiio

// The entry point that io/image_io.cpp looks up after loading this module.
extern "C" const mastsim::io::detail::ImageIoApi* mastsim_image_io_api() {
  namespace o = mastsim::io::oiio;
  static const mastsim::io::detail::ImageIoApi api{mastsim::io::detail::kImageIoApiVersion, &o::write_png, &o::write_tiff,
                                                  &o::write_exr_float, &o::write_ids_png, &o::read_image_u16,
                                                  &o::read_exr_float};
  return &api;
}
