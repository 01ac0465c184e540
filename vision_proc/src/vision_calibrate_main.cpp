// vision_calibrate: stereo (or mono) checkerboard calibration from image sets
// DIR/<camera>_NNN.png, written in the config/ camera format, compared with
// the configured cameras (the truth in simulation).
//
// DIR/poses.yaml gives the board (inner corners cols × rows, square size, m)
// and the board → world pose of the reference image ("reference", index into
// "poses"), which fixes the world frame of the extrinsics. Rendered sets list
// every pose; then the detected corners are also checked against the
// configured camera model (a check of the renderer, not of the calibration).
#include <yaml-cpp/yaml.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "rig_common/config.hpp"

namespace {

const char* kUsage =
    "usage: vision_calibrate --rig RIG --images DIR [--output FILE] [--report FILE.json] [--distortion M]\n"
    "\n"
    "  --images DIR      DIR/<camera>_NNN.png for every camera of the rig, and DIR/poses.yaml\n"
    "                    (board: {cols, rows, square}, reference: N, poses: [{rvec, tvec}] board→world)\n"
    "  --output FILE     calibrated cameras: section in the config/rigs format (default: stdout)\n"
    "  --report FILE     JSON summary: RMS, parameter errors against the configured cameras\n"
    "  --distortion M    none | k1 (default) | full (k1 k2 p1 p2): the lens terms estimated\n";

cv::Matx33d to_cv(const Eigen::Matrix3d& m) {
  cv::Matx33d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = m(i, j);
  return r;
}

struct View {
  std::vector<std::vector<cv::Point2f>> corners;  // per camera
};

// OpenCV may start the grid at any of the four outer corners (two of them
// mirror the board). Reorder to rows running right and columns running down
// as the camera sees them (the board is never turned 45° or more in the image),
// so every view matches the board frame and the reference pose is unambiguous.
void normalize_order(std::vector<cv::Point2f>& c, int cols, int rows) {
  if (c[cols - 1].x < c[0].x)
    for (int r = 0; r < rows; ++r) std::reverse(c.begin() + r * cols, c.begin() + (r + 1) * cols);
  if (c[(rows - 1) * cols].y < c[0].y)
    for (int r = 0; r < rows / 2; ++r)
      std::swap_ranges(c.begin() + r * cols, c.begin() + (r + 1) * cols, c.begin() + (rows - 1 - r) * cols);
}

double rotation_angle_deg(const cv::Matx33d& r) {
  return std::acos(std::clamp((cv::trace(r) - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
}

}  // namespace

int main(int argc, char** argv) {
  std::string rig_name, dir, output, report;
  std::string distortion_model = "k1";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) { std::fprintf(stderr, "vision_calibrate: %s needs a value\n", a.c_str()); std::exit(2); }
      return argv[++i];
    };
    if (a == "--help" || a == "-h") { std::printf("%s", kUsage); return 0; }
    else if (a == "--rig") rig_name = value();
    else if (a == "--images") dir = value();
    else if (a == "--output") output = value();
    else if (a == "--report") report = value();
    else if (a == "--distortion") distortion_model = value();
    else { std::fprintf(stderr, "vision_calibrate: unknown argument %s\n%s", a.c_str(), kUsage); return 2; }
  }
  if (rig_name.empty() || dir.empty()) { std::fprintf(stderr, "%s", kUsage); return 2; }

  rig::Rig rig;
  YAML::Node poses;
  int cols = 0, rows = 0, reference = 0;
  double square = 0;
  try {
    rig = rig::load_rig(rig_name);
    poses = rig::load_yaml(dir + "/poses.yaml");
    cols = poses["board"]["cols"].as<int>();
    rows = poses["board"]["rows"].as<int>();
    square = poses["board"]["square"].as<double>();
    reference = poses["reference"] ? poses["reference"].as<int>() : 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vision_calibrate: %s\n", e.what());
    return 2;
  }
  const int nc = static_cast<int>(rig.cameras.size());
  const cv::Size pattern(cols, rows);
  std::vector<cv::Point3f> board;
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) board.emplace_back(static_cast<float>(c * square), static_cast<float>(r * square), 0.f);

  // Detect corners in every image set where all cameras see the whole board.
  std::vector<View> views;
  std::vector<int> view_index;
  for (int k = 0;; ++k) {
    char suffix[16];
    std::snprintf(suffix, sizeof suffix, "_%03d.png", k);
    View v;
    bool exists = true, all = true;
    for (const auto& cam : rig.cameras) {
      const cv::Mat img = cv::imread(dir + "/" + cam.name + suffix, cv::IMREAD_GRAYSCALE);
      if (img.empty()) { exists = false; break; }
      std::vector<cv::Point2f> corners;
      if (!cv::findChessboardCorners(img, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
        all = false;
        continue;
      }
      cv::cornerSubPix(img, corners, cv::Size(3, 3), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
      normalize_order(corners, cols, rows);
      v.corners.push_back(corners);
    }
    if (!exists) break;
    if (!all) { std::fprintf(stderr, "vision_calibrate: set %d: board not found in every camera, skipped\n", k); continue; }
    views.push_back(v);
    view_index.push_back(k);
  }
  const auto ref_it = std::find(view_index.begin(), view_index.end(), reference);
  if (views.size() < 5 || ref_it == view_index.end()) {
    std::fprintf(stderr, "vision_calibrate: need >= 5 usable sets including the reference %d (have %zu)\n", reference,
                 views.size());
    return 1;
  }

  // Renderer check: detected corners against the configured model's projection.
  double truth_sum = 0, truth_max = 0;
  int truth_n = 0;
  if (poses["poses"] && poses["poses"].size() > 0) {
    for (std::size_t v = 0; v < views.size(); ++v) {
      const YAML::Node pose = poses["poses"][view_index[v]];
      const auto rv = pose["rvec"].as<std::vector<double>>(), tv = pose["tvec"].as<std::vector<double>>();
      const Eigen::Matrix3d r = rig::rotation_from_rvec(Eigen::Vector3d(rv[0], rv[1], rv[2]));
      const Eigen::Vector3d t(tv[0], tv[1], tv[2]);
      for (int c = 0; c < nc; ++c) {
        double view_max = 0;
        for (std::size_t i = 0; i < board.size(); ++i) {
          const Eigen::Vector2d px = rig.cameras[c].project(r * Eigen::Vector3d(board[i].x, board[i].y, 0) + t);
          const double e = std::hypot(px.x() - views[v].corners[c][i].x, px.y() - views[v].corners[c][i].y);
          truth_sum += e;
          truth_max = std::max(truth_max, e);
          view_max = std::max(view_max, e);
          ++truth_n;
        }
        if (view_max > 1.0)
          std::fprintf(stderr, "vision_calibrate: set %d camera %s: corners up to %.2f px from the model\n",
                       view_index[v], rig.cameras[c].name.c_str(), view_max);
      }
    }
  }

  // Intrinsics per camera, then the stereo pair with intrinsics fixed.
  // A narrow lens (24° here) hardly constrains distortion: k2, k3 and the
  // tangential terms trade off against the focal length, so "k1" is the default.
  int flags = cv::CALIB_FIX_K3;
  if (distortion_model == "none") flags |= cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_ZERO_TANGENT_DIST;
  else if (distortion_model == "k1") flags |= cv::CALIB_FIX_K2 | cv::CALIB_ZERO_TANGENT_DIST;
  else if (distortion_model != "full") {
    std::fprintf(stderr, "vision_calibrate: --distortion none|k1|full\n");
    return 2;
  }
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<cv::Mat> k(nc), dist(nc);
  std::vector<double> rms(nc);
  std::vector<std::vector<cv::Mat>> rvecs(nc), tvecs(nc);
  auto calibrate = [&](std::vector<std::vector<double>>* per_view) {
    object.assign(views.size(), board);
    for (int c = 0; c < nc; ++c) {
      std::vector<std::vector<cv::Point2f>> image_points;
      for (const auto& v : views) image_points.push_back(v.corners[c]);
      const auto& cam = rig.cameras[c];
      k[c] = cv::Mat::eye(3, 3, CV_64F);
      dist[c] = cv::Mat::zeros(1, 5, CV_64F);
      cv::Mat std_in, std_ex, errors;
      rms[c] = cv::calibrateCamera(object, image_points, cv::Size(cam.width, cam.height), k[c], dist[c], rvecs[c],
                                   tvecs[c], std_in, std_ex, errors, flags);
      if (per_view) (*per_view)[c].assign(errors.begin<double>(), errors.end<double>());
    }
  };
  // A view whose corners fit far worse than the rest (a corner locked onto
  // the wrong edge) is dropped, once, before the final calibration.
  std::vector<std::vector<double>> per_view(nc);
  calibrate(&per_view);
  std::vector<bool> drop(views.size(), false);
  for (int c = 0; c < nc; ++c) {
    std::vector<double> sorted = per_view[c];
    std::sort(sorted.begin(), sorted.end());
    const double limit = std::max(0.3, 3 * sorted[sorted.size() / 2]);
    for (std::size_t v = 0; v < views.size(); ++v)
      if (per_view[c][v] > limit && view_index[v] != reference) drop[v] = true;
  }
  for (std::size_t v = views.size(); v-- > 0;)
    if (drop[v]) {
      std::fprintf(stderr, "vision_calibrate: set %d: outlier view dropped\n", view_index[v]);
      views.erase(views.begin() + static_cast<std::ptrdiff_t>(v));
      view_index.erase(view_index.begin() + static_cast<std::ptrdiff_t>(v));
    }
  const int ref = static_cast<int>(std::find(view_index.begin(), view_index.end(), reference) - view_index.begin());
  calibrate(nullptr);
  // World → camera 0 from the reference view: x_c = Rb (Rw^T (x_w - tw)) + tb.
  const YAML::Node ref_pose = poses["poses"][reference];
  const auto rwv = ref_pose["rvec"].as<std::vector<double>>(), twv = ref_pose["tvec"].as<std::vector<double>>();
  const cv::Matx33d rw = to_cv(rig::rotation_from_rvec(Eigen::Vector3d(rwv[0], rwv[1], rwv[2])));
  const cv::Vec3d tw(twv[0], twv[1], twv[2]);
  std::vector<cv::Matx33d> r_world(nc);
  std::vector<cv::Vec3d> t_world(nc);
  cv::Matx33d rb;
  cv::Rodrigues(rvecs[0][ref], rb);
  const cv::Vec3d tb(tvecs[0][ref]);
  r_world[0] = rb * rw.t();
  t_world[0] = tb - r_world[0] * tw;
  double stereo_rms = 0;
  if (nc == 2) {
    std::vector<std::vector<cv::Point2f>> p0, p1;
    for (const auto& v : views) { p0.push_back(v.corners[0]); p1.push_back(v.corners[1]); }
    cv::Mat r, t, e, f;
    stereo_rms = cv::stereoCalibrate(object, p0, p1, k[0], dist[0], k[1], dist[1],
                                     cv::Size(rig.cameras[0].width, rig.cameras[0].height), r, t, e, f,
                                     cv::CALIB_FIX_INTRINSIC);
    const cv::Matx33d r01(r);
    r_world[1] = r01 * r_world[0];
    t_world[1] = r01 * t_world[0] + cv::Vec3d(t);
  }

  // Output in the config/rigs camera format, and the comparison with the configured cameras.
  YAML::Emitter out;
  out << YAML::BeginMap << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
  std::ostringstream json;
  json.precision(10);
  json << "{\"rig\": \"" << rig.name << "\", \"sets\": " << views.size() << ", \"stereo_rms_px\": " << stereo_rms
       << ", \"corner_vs_model_mean_px\": " << (truth_n ? truth_sum / truth_n : -1)
       << ", \"corner_vs_model_max_px\": " << (truth_n ? truth_max : -1) << ", \"cameras\": [";
  for (int c = 0; c < nc; ++c) {
    const auto& cam = rig.cameras[c];
    cv::Vec3d rvec;
    cv::Rodrigues(r_world[c], rvec);
    const double fx = k[c].at<double>(0, 0), fy = k[c].at<double>(1, 1), cx = k[c].at<double>(0, 2),
                 cy = k[c].at<double>(1, 2);
    const Eigen::Vector3d pos_true = cam.position();
    const cv::Vec3d pos = -(r_world[c].t() * t_world[c]);
    const double pos_err = std::sqrt(std::pow(pos[0] - pos_true.x(), 2) + std::pow(pos[1] - pos_true.y(), 2) +
                                     std::pow(pos[2] - pos_true.z(), 2));
    const double rot_err = rotation_angle_deg(r_world[c] * to_cv(cam.rotation).t());
    out << YAML::BeginMap << YAML::Key << "name" << YAML::Value << cam.name << YAML::Key << "channel" << YAML::Value
        << cam.channel << YAML::Key << "width" << YAML::Value << cam.width << YAML::Key << "height" << YAML::Value
        << cam.height << YAML::Key << "pixel_format" << YAML::Value << cam.pixel_format << YAML::Key << "rate_hz"
        << YAML::Value << cam.rate_hz << YAML::Key << "fx" << YAML::Value << fx << YAML::Key << "fy" << YAML::Value << fy
        << YAML::Key << "cx" << YAML::Value << cx << YAML::Key << "cy" << YAML::Value << cy << YAML::Key << "distortion"
        << YAML::Value << YAML::Flow << std::vector<double>(dist[c].begin<double>(), dist[c].end<double>())
        << YAML::Key << "extrinsics" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key << "rvec"
        << YAML::Value << std::vector<double>{rvec[0], rvec[1], rvec[2]} << YAML::Key << "tvec" << YAML::Value
        << std::vector<double>{t_world[c][0], t_world[c][1], t_world[c][2]} << YAML::EndMap << YAML::EndMap;
    json << (c ? ", " : "") << "{\"name\": \"" << cam.name << "\", \"rms_px\": " << rms[c] << ", \"fx\": " << fx
         << ", \"fy\": " << fy << ", \"cx\": " << cx << ", \"cy\": " << cy
         << ", \"fx_error_pct\": " << 100 * (fx - cam.fx) / cam.fx << ", \"fy_error_pct\": " << 100 * (fy - cam.fy) / cam.fy
         << ", \"cx_error_px\": " << cx - cam.cx << ", \"cy_error_px\": " << cy - cam.cy
         << ", \"position_error_m\": " << pos_err << ", \"rotation_error_deg\": " << rot_err << "}";
    std::fprintf(stderr,
                 "vision_calibrate: %s: RMS %.3f px; fx %.2f (%+.3f %%) fy %.2f (%+.3f %%) cx %.2f (%+.2f) cy %.2f (%+.2f); "
                 "position error %.1f mm, rotation error %.3f deg\n",
                 cam.name.c_str(), rms[c], fx, 100 * (fx - cam.fx) / cam.fx, fy, 100 * (fy - cam.fy) / cam.fy, cx,
                 cx - cam.cx, cy, cy - cam.cy, 1000 * pos_err, rot_err);
  }
  out << YAML::EndSeq << YAML::EndMap;
  json << "]}";
  std::fprintf(stderr, "vision_calibrate: %zu sets, stereo RMS %.3f px; detected corners vs configured model: mean %.3f, max %.3f px\n",
               views.size(), stereo_rms, truth_n ? truth_sum / truth_n : -1.0, truth_max);
  if (output.empty()) std::printf("%s\n", out.c_str());
  else std::ofstream(output) << "# vision_calibrate " << dir << "\n" << out.c_str() << "\n";
  if (!report.empty()) std::ofstream(report) << json.str() << "\n";
  return 0;
}
