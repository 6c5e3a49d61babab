#include <gtest/gtest.h>

#include "camera/model_file.hpp"
#include "core/error.hpp"
#include "tests/camera/test_util.hpp"

namespace mastsim::camera {
namespace {

template <class M>
void expect_same_params(const M& a, const M& b) {
  constexpr int N = M::kNumParams;
  double pa[N], pb[N];
  a.to_params(pa);
  b.to_params(pb);
  for (int i = 0; i < N; ++i) EXPECT_EQ(pa[i], pb[i]) << "parameter " << i;
}

TEST(ModelFile, WriteReadRoundTripsExactly) {
  std::mt19937_64 rng(4);
  for (const auto& kc : testing::all_kinds()) {
    for (int i = 0; i < 30; ++i) {
      CameraModel m = random_model(rng, {kc.kind, kc.type});
      if (i % 3 == 0) {
        const int n = m.num_params();
        Eigen::MatrixXd a = Eigen::MatrixXd::Random(n, n) * 1e-4;
        m.covariance = a * a.transpose();
        m.internal_covariance = Eigen::Matrix<double, 5, 5>::Identity() * 0.25;
      }
      const std::string text = format_model(m, {"round trip\nsecond line with A = 1 inside"});
      const CameraModel back = parse_model(text, "roundtrip");
      ASSERT_EQ(back.kind(), m.kind());
      EXPECT_EQ(back.width, m.width);
      EXPECT_EQ(back.height, m.height);
      std::visit(
          [&](const auto& p) {
            using M = std::decay_t<decltype(p)>;
            expect_same_params(p, std::get<M>(back.params));
            if constexpr (std::is_same_v<M, Cahvore<double>>) {
              EXPECT_EQ(p.type, std::get<M>(back.params).type);
              EXPECT_EQ(p.linearity(), std::get<M>(back.params).linearity());
            }
          },
          m.params);
      ASSERT_EQ(back.covariance.has_value(), m.covariance.has_value());
      if (m.covariance) {
        EXPECT_EQ(*back.covariance, *m.covariance);
      }
      if (m.internal_covariance) {
        EXPECT_EQ(*back.internal_covariance, *m.internal_covariance);
      }
      // The same text again: formatting is a function of the model alone.
      EXPECT_EQ(format_model(back, {"round trip\nsecond line with A = 1 inside"}), text);
    }
  }
}

TEST(ModelFile, WritesWhatJplReadersLookFor) {
  std::mt19937_64 rng(8);
  const CameraModel m = random_model(rng, {ModelKind::cahvore, 2});
  const std::string text = format_model(m, {"comment with C = 3"});
  // cmod scans for literal strings: Model before Dimensions for CAHVORE, "Hs    =" with four
  // spaces, and no "X =" inside comments.
  EXPECT_LT(text.find("Model = CAHVORE2 = fish-eye"), text.find("Dimensions ="));
  EXPECT_NE(text.find("\nHs    = "), std::string::npos);
  EXPECT_NE(text.find("\nTheta = "), std::string::npos);
  EXPECT_EQ(text.find("C = 3"), std::string::npos);
  const std::string general = format_model(m, {"", true});
  EXPECT_NE(general.find("Model = CAHVORE3,0 = general"), std::string::npos);
  const CameraModel back = parse_model(general, "general");
  EXPECT_EQ(std::get<Cahvore<double>>(back.params).linearity(), 0.0);
}

TEST(ModelFile, ReadsEveryFlightModel) {
  const std::filesystem::path dir = std::filesystem::path(MASTSIM_SOURCE_DIR) / "data/flight-models";
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() == ".md") continue;
    const CameraModel m = read_model_file(entry.path());
    EXPECT_TRUE(m.has_size()) << entry.path();
    ++n;
  }
  EXPECT_EQ(n, 20);
  const CameraModel nav = read_model_file(dir / "m2020_navcam_left_sol670.cahvore");
  ASSERT_EQ(nav.kind(), ModelKind::cahvore);
  EXPECT_EQ(std::get<Cahvore<double>>(nav.params).type, 2);
  EXPECT_EQ(nav.width, 5120);
}

TEST(ModelFile, ReadsMrcalStyleFiles) {
  // mrcal 2.2 writes Dimensions first, %15.10f numbers, and a hard-coded Theta.
  const CameraModel m = parse_model(R"(Dimensions = 3904 3904
Model = CAHVORE3,0.44 = general
C = 0.0000000000 0.0000000000 0.0000000000
A = 0.0000000000 0.0000000000 1.0000000000
H = 1000.0000000000 0.0000000000 1950.0000000000
V = 0.0000000000 1000.0000000000 1950.0000000000
O = 0.0100000000 0.0000000000 0.9999500012
R = 0.0000000000 -0.0100000000 0.0010000000
E = 0.0000000000 0.0000000000 0.0000000000
Hs = 1000.0
Hc = 1950.0
Vs = 1000.0
Vc = 1950.0
Theta = -1.5707963267948966 (-90.0 deg)
)", "mrcal");
  ASSERT_EQ(m.kind(), ModelKind::cahvore);
  EXPECT_EQ(std::get<Cahvore<double>>(m.params).linearity(), 0.44);
}

TEST(ModelFile, ErrorsNameFileLineAndField) {
  try {
    parse_model("Model = CAHV = perspective, linear\nC = 0 0 0\nA = 0 0 1\nH = 1 0 nan\nV = 0 1 0\n", "bad.cahv");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), "bad.cahv");
    EXPECT_EQ(e.line(), 4);
    EXPECT_EQ(e.field(), "H");
    EXPECT_NE(std::string(e.what()).find("bad.cahv:4: H:"), std::string::npos);
  }
}

}  // namespace
}  // namespace mastsim::camera
