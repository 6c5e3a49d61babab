#pragma once
// Sensor model: linear irradiance image -> digital numbers (DN).
//
// Pipeline, per frame (all in double):
//  1. PSF: separable sampled Gaussian, weights exp(-k²/2σ²) for |k| <= ceil(4σ), normalised to
//     sum 1; edges clamped (replicated). Interior flux is preserved exactly (up to rounding). The
//     sampled kernel's variance equals σ² to < 0.1 % for σ >= 0.8 px (it falls short below: at
//     σ = 0.5 it is 0.21 px²). σ = 0 disables the blur.
//  2. Mean signal: e = max(blurred · exposure, 0) · full_well_e electrons (irradiance 1 at
//     exposure 1 is exactly full well).
//  3. Shot noise (noise = true): Poisson(e). For e < 30 an exact draw by CDF inversion of one
//     uniform; for e >= 30 the Gaussian approximation e + sqrt(e)·N(0,1) (not rounded).
//  4. Read noise (noise = true): + read_noise_e · N(0,1).
//  5. DN = round(e / full_well_e · (2^bits - 1)) (half away from zero), clamped to [0, 2^bits-1].
//     Saturation happens here: a pixel at or above full well (signal >= 1) reads 2^bits - 1
//     (with noise, up to a few noise sigma below), and an over-exposed one reads exactly that.
// With noise = false steps 3 and 4 are skipped, so DN = round(clamp(b·exposure, 0, 1)·(2^bits-1))
// with b the blurred irradiance.
//
// Randomness: CounterRng(stream_key) addressed by (pixel index y·width + x, dimension):
//   dimension 0: the shot-noise uniform (exact Poisson), 1: the shot-noise normal (Gaussian
//   approximation), 2: the read-noise normal.
// Every pixel's value is a pure function of (input, spec, stream_key, pixel index): the output is
// byte-identical for any thread count or scheduling. Derive stream_key with
// mastsim::stream_key(seed, frame id, "sensor").
#include <cstdint>
#include <vector>

namespace mastsim::render {

struct SensorSpec {
  double exposure = 1.0;  // multiplies irradiance; irradiance 1.0 x exposure 1.0 = full well
  double full_well_e = 20000;
  double read_noise_e = 8;
  double psf_sigma_px = 0;  // Gaussian PSF standard deviation in pixels, 0 = off
  int bits = 8;             // 8, 12 or 16
  bool noise = true;        // false: no shot or read noise (quantisation only)
};

struct SensorImage {
  int width = 0, height = 0, bits = 0;
  std::vector<uint16_t> dn;  // row-major, width*height, each in [0, 2^bits - 1]
};

// Throws std::invalid_argument naming the field: bits not in {8, 12, 16}; exposure,
// read_noise_e or psf_sigma_px negative, NaN or infinite; full_well_e not positive and finite;
// psf_sigma_px above 1000.
void validate(const SensorSpec& spec);

// Turns an irradiance image (row-major, width*height, finite values) into DN. Throws
// std::invalid_argument for an invalid spec, a non-positive size, a size mismatch or a non-finite
// irradiance (naming the pixel).
SensorImage expose(const std::vector<float>& irradiance, int width, int height,
                   const SensorSpec& spec, uint64_t stream_key);

// Step 1 alone (exposed for tests and for callers that want the blurred irradiance): the
// separable Gaussian blur described above. sigma == 0 returns the input widened to double.
std::vector<double> gaussian_blur(const std::vector<float>& image, int width, int height,
                                  double sigma_px);

// One Poisson(mean) draw by CDF inversion of u in [0, 1) (exact for the means used, < 30).
uint32_t poisson_inversion(double mean, double u);

}  // namespace mastsim::render
