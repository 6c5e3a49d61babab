// `mastsim cmod ...`: camera-model tools.
#include <iostream>
#include <memory>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "camera/warp.hpp"
#include "cli/commands.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "harness/cmod_tools.hpp"

namespace mastsim::cli {
namespace {

struct CmodArgs {
  std::string model, left, right, out, out_left, out_right;
  std::vector<double> rotation{1, 0, 0, 0}, translation{0, 0, 0};
  int width = 0, height = 0;
  bool max_fov = false;
  bool mrcal22 = false;
};

void emit(const camera::CameraModel& m, const std::string& out, const std::string& comment,
          bool mrcal22) {
  const std::string text = camera::format_model(m, {comment, mrcal22});
  if (out.empty() || out == "-") {
    std::cout << text;
  } else {
    write_file_atomic(out, text);
  }
}

void add_model_arg(CLI::App* sub, CmodArgs& a) {
  sub->add_option("MODEL", a.model, "JPL model file (.cahv, .cahvor, .cahvore)")->required();
}

}  // namespace

void register_cmod(CLI::App& app, std::function<int()>& run) {
  auto args = std::make_shared<CmodArgs>();
  CmodArgs& a = *args;
  CLI::App* cmod = app.add_subcommand(
      "cmod", "Camera-model tools.\nExample:\n  mastsim cmod info data/flight-models/k10_black_left.cahvor");
  cmod->require_subcommand(1);

  CLI::App* project = cmod->add_subcommand(
      "project",
      "Project points: stdin lines 'x y z' (model frame) -> stdout 'u v' (17 significant "
      "digits; 'nan nan' when a point cannot be projected).\nExample:\n  echo '0.1 0.2 5' | "
      "mastsim cmod project cam.cahvor");
  add_model_arg(project, a);
  project->callback([&run, args] {
    run = [args] {
      harness::cmod_project(camera::read_model_file(args->model), std::cin, std::cout);
      return 0;
    };
  });

  CLI::App* unproject = cmod->add_subcommand(
      "unproject",
      "Unproject pixels: stdin lines 'u v' -> stdout 'ox oy oz dx dy dz' (ray origin and unit "
      "direction, model frame).\nExample:\n  echo '511.5 383.5' | mastsim cmod unproject cam.cahvor");
  add_model_arg(unproject, a);
  unproject->callback([&run, args] {
    run = [args] {
      harness::cmod_unproject(camera::read_model_file(args->model), std::cin, std::cout);
      return 0;
    };
  });

  CLI::App* info = cmod->add_subcommand(
      "info",
      "Print a model's kind, size, internal parameters and fields of view as JSON.\nExample:\n  "
      "mastsim cmod info cam.cahvor");
  add_model_arg(info, a);
  info->callback([&run, args] {
    run = [args] {
      std::cout << harness::cmod_info(camera::read_model_file(args->model)).dump(2) << "\n";
      return 0;
    };
  });

  CLI::App* move = cmod->add_subcommand(
      "move",
      "Move a model to another frame: x_new = R x_old + t, R from a scalar-first unit "
      "quaternion.\nExample:\n  mastsim cmod move cam.cahvor --rotation 1 0 0 0 --translation 0 0 "
      "-1.2 --out moved.cahvor");
  add_model_arg(move, a);
  move->add_option("--rotation", a.rotation, "quaternion w x y z (normalised)")->expected(4);
  move->add_option("--translation", a.translation, "translation x y z, metres")->expected(3);
  move->add_option("--out", a.out, "output model file (default: stdout)");
  move->add_flag("--mrcal22", a.mrcal22, "write CAHVORE types 1/2 as CAHVORE3 so mrcal 2.2 reads them");
  move->callback([&run, args] {
    run = [args] {
      const camera::CameraModel m = camera::read_model_file(args->model);
      geometry::Rigid3 t;
      const auto& q = args->rotation;
      if (!geometry::rotation_from_quaternion_wxyz(q[0], q[1], q[2], q[3], t.rotation)) {
        throw InputError("--rotation", 0, "w x y z", "not a finite non-zero quaternion");
      }
      for (int i = 0; i < 3; ++i) {
        if (!std::isfinite(args->translation[static_cast<size_t>(i)])) {
          throw InputError("--translation", 0, "x y z", "not finite");
        }
        t.translation[i] = args->translation[static_cast<size_t>(i)];
      }
      emit(camera::move_model(m, t), args->out, "moved from " + args->model, args->mrcal22);
      return 0;
    };
  });

  CLI::App* linearize = cmod->add_subcommand(
      "linearize",
      "Linearise a CAHVOR/CAHVORE model to CAHV with the same centre and image plane.\n"
      "Example:\n  mastsim cmod linearize cam.cahvor --out cam_linear.cahv");
  add_model_arg(linearize, a);
  linearize->add_option("--out", a.out, "output model file (default: stdout)");
  linearize->add_option("--width", a.width, "output width (default: the input's)");
  linearize->add_option("--height", a.height, "output height (default: the input's)");
  linearize->add_flag("--max-fov", a.max_fov, "cover every input pixel (default: every output pixel is valid)");
  linearize->callback([&run, args] {
    run = [args] {
      const camera::CameraModel m = camera::read_model_file(args->model);
      camera::WarpOptions o;
      o.min_fov = !args->max_fov;
      o.out_width = args->width;
      o.out_height = args->height;
      emit(camera::linearize(m, o), args->out, "linearized from " + args->model, false);
      return 0;
    };
  });

  CLI::App* rectify = cmod->add_subcommand(
      "rectify",
      "Rectify a stereo pair to two CAHV models sharing A, H, V (epipolar lines along rows).\n"
      "Example:\n  mastsim cmod rectify left.cahvor right.cahvor --out-left l.cahv --out-right r.cahv");
  rectify->add_option("LEFT", a.left, "left model file")->required();
  rectify->add_option("RIGHT", a.right, "right model file")->required();
  rectify->add_option("--out-left", a.out_left, "output left model")->required();
  rectify->add_option("--out-right", a.out_right, "output right model")->required();
  rectify->add_option("--width", a.width, "output width (default: the left input's)");
  rectify->add_option("--height", a.height, "output height (default: the left input's)");
  rectify->add_flag("--max-fov", a.max_fov, "cover every input pixel (default: every output pixel is valid)");
  rectify->callback([&run, args] {
    run = [args] {
      const camera::CameraModel l = camera::read_model_file(args->left);
      const camera::CameraModel r = camera::read_model_file(args->right);
      camera::WarpOptions o;
      o.min_fov = !args->max_fov;
      o.out_width = args->width;
      o.out_height = args->height;
      const auto [rl, rr] = camera::rectify(l, r, o);
      // Both or neither: format first, then write.
      const std::string tl = camera::format_model(rl, {"rectified left from " + args->left});
      const std::string tr = camera::format_model(rr, {"rectified right from " + args->right});
      write_file_atomic(args->out_left, tl);
      write_file_atomic(args->out_right, tr);
      return 0;
    };
  });
}

}  // namespace mastsim::cli
