#include "calib/opencv_peer.hpp"

#include <cmath>
#include <map>

#include <opencv2/calib3d.hpp>

namespace mastsim::calib {

namespace {

cv::Matx33d to_cv(const Eigen::Matrix3d& r) {
  cv::Matx33d m;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m(i, j) = r(i, j);
  }
  return m;
}

Rigid3 from_rvec(const cv::Vec3d& rvec, const cv::Vec3d& tvec) {
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  Rigid3 t;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) t.rotation(i, j) = r(i, j);
  }
  t.translation = Vec3d(tvec[0], tvec[1], tvec[2]);
  return t;
}

}  // namespace

std::optional<OpenCvCalibration> opencv_calibrate(const io::Dataset& ds, const DatasetObservations& obs,
                                                  const CameraCalibration& cal, std::string* why) {
  auto fail = [&](const std::string& w) -> std::optional<OpenCvCalibration> {
    if (why) *why = w;
    return std::nullopt;
  };
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  std::vector<Rigid3> rover_from_board;
  std::vector<cv::Point3d> all_p;
  std::vector<cv::Point2d> all_q;
  for (const size_t k : cal.images) {
    const ImageObservations& im = obs.images[k];
    std::map<std::string, size_t> view_of;
    for (const auto& d : im.dots) {
      auto v = view_of.find(d.board);
      if (v == view_of.end()) {
        v = view_of.emplace(d.board, object.size()).first;
        object.emplace_back();
        image.emplace_back();
        rover_from_board.push_back(obs.boards[im.item].at(d.board).rover_from_board);
      }
      const Vec3d pb = ds.items[im.item].board(d.board).dot_in_board(d.row, d.col);
      object[v->second].emplace_back(static_cast<float>(pb.x()), static_cast<float>(pb.y()), 0.f);
      image[v->second].emplace_back(static_cast<float>(d.uv.x()), static_cast<float>(d.uv.y()));
      all_p.emplace_back(d.p_in_rover.x(), d.p_in_rover.y(), d.p_in_rover.z());
      all_q.emplace_back(d.uv.x(), d.uv.y());
    }
  }
  // Views with too few dots for a pose are dropped.
  for (size_t v = object.size(); v-- > 0;) {
    if (object[v].size() < 8) {
      object.erase(object.begin() + static_cast<long>(v));
      image.erase(image.begin() + static_cast<long>(v));
      rover_from_board.erase(rover_from_board.begin() + static_cast<long>(v));
    }
  }
  if (object.size() < 3) return fail(std::to_string(object.size()) + " usable views (need 3)");
  OpenCvCalibration out;
  out.views = static_cast<int>(object.size());
  cv::Mat k, dist;
  std::vector<cv::Mat> rvecs, tvecs;
  try {
    out.rms_px = cv::calibrateCamera(object, image, cv::Size(cal.spec.width, cal.spec.height), k, dist, rvecs, tvecs, 0,
                                     cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  } catch (const cv::Exception& e) {
    return fail(std::string("calibrateCamera failed: ") + e.what());
  }
  if (!std::isfinite(out.rms_px)) return fail("calibrateCamera gave a non-finite result");
  // The rover-frame model: all the camera's dots as one non-planar view (OpenCV's path for a 3-D
  // calibration object, which needs an intrinsic guess: the planar views' result), so intrinsics
  // and pose are refined together on exactly the points the CAHVOR fit uses. The pose starts from
  // the first view (cam_from_board · board_from_rover).
  const Rigid3 cam_from_board = from_rvec(cv::Vec3d(rvecs[0]), cv::Vec3d(tvecs[0]));
  const Rigid3 start = cam_from_board * rover_from_board[0].inverse();
  cv::Vec3d rvec, tvec(start.translation.x(), start.translation.y(), start.translation.z());
  cv::Rodrigues(to_cv(start.rotation), rvec);
  try {
    cv::solvePnP(all_p, all_q, k, dist, rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
    std::vector<std::vector<cv::Point3f>> obj3(1);
    std::vector<std::vector<cv::Point2f>> img3(1);
    for (size_t i = 0; i < all_p.size(); ++i) {
      obj3[0].emplace_back(static_cast<float>(all_p[i].x), static_cast<float>(all_p[i].y), static_cast<float>(all_p[i].z));
      img3[0].emplace_back(static_cast<float>(all_q[i].x), static_cast<float>(all_q[i].y));
    }
    // Float object points lose precision far from the origin: express them about their centroid.
    cv::Point3d centre(0, 0, 0);
    for (const auto& p3 : all_p) centre += p3;
    centre *= 1.0 / static_cast<double>(all_p.size());
    for (size_t i = 0; i < all_p.size(); ++i) {
      obj3[0][i] = cv::Point3f(static_cast<float>(all_p[i].x - centre.x), static_cast<float>(all_p[i].y - centre.y),
                               static_cast<float>(all_p[i].z - centre.z));
    }
    // t' = t + R·centre for the shifted points.
    cv::Matx33d r;
    cv::Rodrigues(rvec, r);
    const cv::Vec3d shift = r * cv::Vec3d(centre.x, centre.y, centre.z);
    std::vector<cv::Mat> rv{cv::Mat(rvec)}, tv{cv::Mat(tvec + shift)};
    out.rms_px = cv::calibrateCamera(obj3, img3, cv::Size(cal.spec.width, cal.spec.height), k, dist, rv, tv,
                                     cv::CALIB_USE_INTRINSIC_GUESS,
                                     cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 200, 1e-12));
    rvec = cv::Vec3d(rv[0]);
    cv::Rodrigues(rvec, r);
    tvec = cv::Vec3d(tv[0]) - r * cv::Vec3d(centre.x, centre.y, centre.z);
  } catch (const cv::Exception& e) {
    return fail(std::string("OpenCV failed: ") + e.what());
  }
  out.k = cv::Matx33d(k);
  for (int i = 0; i < 5; ++i) out.dist[i] = dist.at<double>(i);
  out.cam_from_rover = from_rvec(rvec, tvec);
  double sum = 0;
  int n = 0;
  for (size_t i = 0; i < all_p.size(); ++i) {
    if (const auto q = opencv_project(out, Vec3d(all_p[i].x, all_p[i].y, all_p[i].z))) {
      sum += (*q - Vec2d(all_q[i].x, all_q[i].y)).squaredNorm();
      ++n;
    }
  }
  out.pnp_rms_px = n ? std::sqrt(sum / n) : 0;
  return out;
}

std::optional<Vec2d> opencv_project(const OpenCvCalibration& c, const Vec3d& p_in_rover) {
  const Vec3d x = c.cam_from_rover * p_in_rover;
  if (!(x.z() > 0)) return std::nullopt;
  // OpenCV's own projection of the camera-frame point (identity pose), on headers over the stack
  // (the scoring calls this millions of times: no allocation per call).
  cv::Point3d in(x.x(), x.y(), x.z());
  cv::Point2d out;
  const cv::Mat in_m(1, 1, CV_64FC3, &in);
  cv::Mat out_m(1, 1, CV_64FC2, &out);
  cv::projectPoints(in_m, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), c.k, c.dist, out_m);
  return Vec2d(out.x, out.y);
}

}  // namespace mastsim::calib
