#include "render/sensor.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "core/random.hpp"

namespace mastsim::render {
namespace {

constexpr double kPoissonExactBelow = 30.0;  // electrons: exact inversion below, Gaussian above
constexpr double kMaxSigma = 1000.0;
constexpr size_t kRowGrain = 8;

// RNG dimensions (second counter) per pixel.
constexpr uint64_t kDimShotUniform = 0;
constexpr uint64_t kDimShotNormal = 1;
constexpr uint64_t kDimRead = 2;

std::string num(double v) {
  if (std::isnan(v)) return "NaN";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void require(bool ok, const char* field, const std::string& what, double value) {
  if (!ok) {
    throw std::invalid_argument(std::string("SensorSpec.") + field + " " + what + ", got " +
                                num(value));
  }
}

void check_image(size_t size, int width, int height) {
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("sensor image size must be positive, got " +
                                std::to_string(width) + "x" + std::to_string(height));
  }
  if (size != static_cast<size_t>(width) * static_cast<size_t>(height)) {
    throw std::invalid_argument("irradiance has " + std::to_string(size) + " values, expected " +
                                std::to_string(width) + "x" + std::to_string(height));
  }
}

std::vector<double> kernel(double sigma) {
  const int radius = static_cast<int>(std::ceil(4.0 * sigma));
  std::vector<double> w(static_cast<size_t>(2 * radius + 1));
  double sum = 0;
  for (int k = -radius; k <= radius; ++k) {
    const double v = std::exp(-0.5 * k * k / (sigma * sigma));
    w[static_cast<size_t>(k + radius)] = v;
  }
  // Sum in a fixed order (outside in) so symmetric weights stay symmetric after normalising.
  for (int k = radius; k >= 1; --k) sum += 2.0 * w[static_cast<size_t>(radius + k)];
  sum += w[static_cast<size_t>(radius)];
  for (double& v : w) v /= sum;
  return w;
}

template <class F>
void for_rows(int height, F&& f) {
  tbb::parallel_for(tbb::blocked_range<int>(0, height, kRowGrain),
                    [&](const tbb::blocked_range<int>& r) {
                      for (int y = r.begin(); y != r.end(); ++y) f(y);
                    });
}

}  // namespace

void validate(const SensorSpec& s) {
  require(std::isfinite(s.exposure) && s.exposure >= 0, "exposure", "must be finite and >= 0",
          s.exposure);
  require(std::isfinite(s.full_well_e) && s.full_well_e > 0, "full_well_e",
          "must be finite and > 0", s.full_well_e);
  require(std::isfinite(s.read_noise_e) && s.read_noise_e >= 0, "read_noise_e",
          "must be finite and >= 0", s.read_noise_e);
  require(std::isfinite(s.psf_sigma_px) && s.psf_sigma_px >= 0 && s.psf_sigma_px <= kMaxSigma,
          "psf_sigma_px", "must be in [0, " + num(kMaxSigma) + "]", s.psf_sigma_px);
  require(s.bits == 8 || s.bits == 12 || s.bits == 16, "bits", "must be 8, 12 or 16", s.bits);
}

std::vector<double> gaussian_blur(const std::vector<float>& image, int width, int height,
                                  double sigma_px) {
  check_image(image.size(), width, height);
  if (!(std::isfinite(sigma_px) && sigma_px >= 0 && sigma_px <= kMaxSigma)) {
    throw std::invalid_argument("gaussian_blur: sigma must be in [0, 1000], got " +
                                num(sigma_px));
  }
  const size_t w = static_cast<size_t>(width);
  std::vector<double> out(image.begin(), image.end());
  if (sigma_px == 0) return out;
  const std::vector<double> k = kernel(sigma_px);
  const int r = static_cast<int>(k.size() / 2);

  // Horizontal pass into tmp: one pixel's sum always runs k = -r..r in order.
  std::vector<double> tmp(out.size());
  for_rows(height, [&](int y) {
    const double* row = out.data() + static_cast<size_t>(y) * w;
    double* dst = tmp.data() + static_cast<size_t>(y) * w;
    for (int x = 0; x < width; ++x) {
      double acc = 0;
      for (int j = -r; j <= r; ++j) {
        const int xx = std::clamp(x + j, 0, width - 1);
        acc += k[static_cast<size_t>(j + r)] * row[xx];
      }
      dst[x] = acc;
    }
  });
  // Vertical pass back into out, same order per pixel.
  for_rows(height, [&](int y) {
    double* dst = out.data() + static_cast<size_t>(y) * w;
    std::fill(dst, dst + w, 0.0);
    for (int j = -r; j <= r; ++j) {
      const int yy = std::clamp(y + j, 0, height - 1);
      const double kw = k[static_cast<size_t>(j + r)];
      const double* src = tmp.data() + static_cast<size_t>(yy) * w;
      for (size_t x = 0; x < w; ++x) dst[x] += kw * src[x];
    }
  });
  return out;
}

uint32_t poisson_inversion(double mean, double u) {
  if (!(mean > 0)) return 0;
  double p = std::exp(-mean);
  double cdf = p;
  uint32_t k = 0;
  // u is below 1 - 2^-53; once the terms no longer move the CDF (far tail) stop there.
  while (u >= cdf) {
    ++k;
    p *= mean / k;
    const double next = cdf + p;
    if (next == cdf && k > mean) break;
    cdf = next;
  }
  return k;
}

SensorImage expose(const std::vector<float>& irradiance, int width, int height,
                   const SensorSpec& spec, uint64_t stream_key) {
  validate(spec);
  check_image(irradiance.size(), width, height);
  for (size_t i = 0; i < irradiance.size(); ++i) {
    if (!std::isfinite(irradiance[i])) {
      throw std::invalid_argument("irradiance at pixel (" + std::to_string(i % width) + ", " +
                                  std::to_string(i / width) + ") is not finite (" +
                                  num(irradiance[i]) + ")");
    }
  }
  const std::vector<double> blurred = gaussian_blur(irradiance, width, height, spec.psf_sigma_px);

  SensorImage img;
  img.width = width;
  img.height = height;
  img.bits = spec.bits;
  img.dn.resize(irradiance.size());
  const double max_dn = static_cast<double>((1u << spec.bits) - 1u);
  const double fw = spec.full_well_e;
  const CounterRng rng(stream_key);
  const size_t w = static_cast<size_t>(width);

  for_rows(height, [&](int y) {
    for (size_t x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      const double signal = std::max(blurred[i] * spec.exposure, 0.0);  // full-well fraction
      double fraction;
      if (!spec.noise) {
        fraction = std::min(signal, 1.0);
      } else {
        const double mean_e = signal * fw;
        double e;
        if (mean_e < kPoissonExactBelow) {
          e = poisson_inversion(mean_e, rng.uniform(i, kDimShotUniform));
        } else {
          e = mean_e + std::sqrt(mean_e) * rng.normal(i, kDimShotNormal);
        }
        e = std::max(e, 0.0);
        if (spec.read_noise_e > 0) e += spec.read_noise_e * rng.normal(i, kDimRead);
        fraction = e / fw;
      }
      const double dn = std::clamp(std::round(fraction * max_dn), 0.0, max_dn);
      img.dn[i] = static_cast<uint16_t>(dn);
    }
  });
  return img;
}

}  // namespace mastsim::render
