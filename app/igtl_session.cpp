#include "app/igtl_session.h"

#include <igtlStatusMessage.h>

#include <algorithm>
#include <cctype>
#include <cstdio>

#include "sim/core/units.h"

namespace acus::app {

namespace {

// F_c's LPS axes as RAS: x (L) -> -R, y (P) -> -A, z (S) -> S
const Eigen::Matrix3d kLpsToRas = Eigen::Vector3d(-1.0, -1.0, 1.0).asDiagonal();

Pose ct_from_world(const Scenario& s) { return s.ct.frame.inverse(); }

}  // namespace

Eigen::Matrix4d ras_from_world(const Scenario& scenario) {
  const Pose c_w = ct_from_world(scenario);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 3>(0, 0) = kLpsToRas * c_w.linear() / units::kMm;
  m.block<3, 1>(0, 3) = kLpsToRas * c_w.translation() / units::kMm;
  return m;
}

Eigen::Matrix4d pose_to_ras(const Scenario& scenario, const Pose& pose) {
  const Pose c_p = ct_from_world(scenario) * pose;
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 3>(0, 0) = kLpsToRas * c_p.linear() * kLpsToRas;  // a proper rotation in RAS
  m.block<3, 1>(0, 3) = kLpsToRas * c_p.translation() / units::kMm;
  return m;
}

Eigen::Vector3d point_from_ras(const Scenario& scenario, const Eigen::Vector3d& ras_mm) {
  return scenario.ct.frame * Eigen::Vector3d(kLpsToRas * ras_mm * units::kMm);
}

IgtlFrame IgtlPublisher::frame(const Scenario& scenario, const sim::Snapshot& snap,
                               const SessionStatus& status) {
  IgtlFrame f;
  f.time = snap.time;
  // the tip: z along the last segment of the needle (the base's axis before there is one)
  Eigen::Vector3d dir = snap.needle_base.linear().col(2);
  if (snap.needle.size() >= 2) {
    const Eigen::Vector3d d = (snap.needle.back() - snap.needle[snap.needle.size() - 2]).cast<double>();
    if (d.norm() > 0.0) dir = d.normalized();
  }
  f.transforms.push_back({"NeedleTip", pose_to_ras(scenario, pose_from_z_axis(snap.needle_tip, dir))});
  f.transforms.push_back({"NeedleBase", pose_to_ras(scenario, snap.needle_base)});
  Pose target = Pose::Identity();
  target.translation() = status.target;
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.block<3, 1>(0, 3) = pose_to_ras(scenario, target).block<3, 1>(0, 3);
  f.transforms.push_back({"Target", t});
  const auto& refs = scenario.em_tracker.references;
  for (size_t i = 0; i < refs.size(); ++i) {
    f.transforms.push_back({"EmReference" + std::to_string(i), pose_to_ras(scenario, refs[i])});
  }

  // the ultrasound slice at the probe's rate (UltrasoundProbe::sample, simulated time)
  if (scenario.ultrasound_present) {
    if (!probe_ || snap.time < last_time_) {
      probe_ = std::make_unique<devices::UltrasoundProbe>(scenario.ultrasound);
    }
    last_time_ = snap.time;
    if (const std::optional<devices::UltrasoundFrame> us = probe_->sample(snap)) {
      f.image = std::make_shared<const IgtlImage>(igtl_ultrasound_image(scenario, *us));
    }
  }

  char text[160];
  std::snprintf(text, sizeof text, "t=%.3f s, depth %.2f mm, target depth %.2f mm", snap.time,
                units::to_mm(status.insertion_depth), units::to_mm(status.target_depth));
  f.status_text = text;
  if (!snap.problem.empty()) {
    f.status_code = igtl::StatusMessage::STATUS_UNKNOWN_ERROR;
    f.status_name = "paused";
    f.status_text += ": " + snap.problem;
  }

  // events, each once (a reset empties the list)
  if (snap.events.size() < events_sent_) events_sent_ = 0;
  for (size_t i = events_sent_; i < snap.events.size(); ++i) {
    const sim::SimEvent& e = snap.events[i];
    std::snprintf(text, sizeof text, "t=%.3f s depth %.2f mm", e.t_s, units::to_mm(e.depth_m));
    std::string line = e.kind;
    if (e.layer >= 0) line += " layer " + std::to_string(e.layer) + " (" + e.layer_name + ")";
    if (e.rupture) line += " (rupture)";
    f.strings.push_back({"Event", line + " at " + text});
  }
  events_sent_ = snap.events.size();
  // log lines, each once: the log keeps its newest 200 lines, so find the last one sent
  const auto& log = status.log;
  size_t from = std::min(log_sent_, log.size());
  if (!last_log_.empty() && (from == 0 || log[from - 1] != last_log_)) {
    const auto it = std::find(log.rbegin(), log.rend(), last_log_);
    from = it == log.rend() ? 0 : static_cast<size_t>(log.rend() - it);
  }
  for (size_t i = from; i < log.size(); ++i) f.strings.push_back({"Log", log[i]});
  log_sent_ = log.size();
  if (!log.empty()) last_log_ = log.back();
  return f;
}

namespace {
std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}
}  // namespace

std::string apply_igtl(Session& session, const IgtlIncoming& in, std::set<std::string>* ignored) {
  if (in.kind != IgtlIncoming::Kind::Transform) return {};
  const std::string name = lower(in.device);
  if (name == "target") {
    const Eigen::Vector3d ras = in.matrix.block<3, 1>(0, 3);
    const Eigen::Vector3d w = point_from_ras(session.scenario(), ras);
    session.set_target(w);
    char text[160];
    std::snprintf(text, sizeof text,
                  "igtl: target moved to RAS (%.2f, %.2f, %.2f) mm = world (%.2f, %.2f, %.2f) mm",
                  ras.x(), ras.y(), ras.z(), units::to_mm(w.x()), units::to_mm(w.y()),
                  units::to_mm(w.z()));
    return text;
  }
  const std::string& tip_name = session.scenario().igtl_tip_device;
  if (!tip_name.empty() && name == lower(tip_name)) {
    // the tool's z axis is the needle's (as NeedleTip is sent); D R D back to the world
    const Eigen::Vector3d ras = in.matrix.block<3, 1>(0, 3);
    const Eigen::Vector3d z_ras = in.matrix.block<3, 1>(0, 2);
    const Eigen::Vector3d z = session.scenario().ct.frame.linear() * (kLpsToRas * z_ras);
    if (!(z.norm() > 0.5 && z.norm() < 2.0)) {
      // a TRANSFORM whose rotation has no usable z column (zero, or scaled): not a tip pose
      if (ignored->size() < 64 && ignored->insert(in.device + "#axis").second) {
        char text[200];
        std::snprintf(text, sizeof text,
                      "igtl: TRANSFORM '%s' ignored: its rotation's z column (the needle axis) "
                      "has length %.3g, not 1", in.device.c_str(), z_ras.norm());
        return text;
      }
      return {};
    }
    const bool first = session.status().devices.external_tip_samples == 0;
    session.set_external_tip(point_from_ras(session.scenario(), ras), z, in.device);
    if (first) return "igtl: TRANSFORM '" + in.device + "' is the tracked needle tip from now on";
    return {};
  }
  if (ignored->size() < 64 && ignored->insert(in.device).second) {
    const std::string accepted =
        tip_name.empty() ? "only 'Target' is accepted" : "only 'Target' and '" + tip_name + "' are accepted";
    return "igtl: TRANSFORM '" + in.device + "' ignored (" + accepted + ")";
  }
  return {};
}

IgtlImage igtl_image(const devices::CtVolume& v) {
  IgtlImage im;
  im.name = "CT";
  im.dims = v.dims;
  im.spacing_mm = v.spacing / units::kMm;
  // voxel (i,j,k) is at origin + (i,j,k) * spacing in F_c (LPS, as acus ct writes it)
  im.ijk_to_ras = Eigen::Matrix4d::Identity();
  for (int c = 0; c < 3; ++c) {
    im.ijk_to_ras.block<3, 1>(0, c) = kLpsToRas.col(c) * im.spacing_mm[c];
  }
  im.ijk_to_ras.block<3, 1>(0, 3) = kLpsToRas * v.origin / units::kMm;
  im.voxels = v.hu;
  return im;
}

}  // namespace acus::app

namespace acus::app {

IgtlImage igtl_ultrasound_image(const Scenario& scenario, const devices::UltrasoundFrame& f) {
  IgtlImage im;
  im.name = "Ultrasound";
  const double p = f.image.pixel_size;
  const double thickness = scenario.ultrasound.slice_thickness;
  im.dims = {f.image.cols, f.image.rows, 1};
  im.spacing_mm = Eigen::Vector3d(p, p, thickness) / units::kMm;
  // voxel (i, j, 0) -> F_u ((i + 0.5) p - width / 2, (j + 0.5) p, 0) [m] -> world -> RAS [mm]
  Eigen::Matrix4d ijk_to_u = Eigen::Matrix4d::Identity();
  ijk_to_u.diagonal().head<3>() = Eigen::Vector3d(p, p, thickness);
  ijk_to_u.block<3, 1>(0, 3) = Eigen::Vector3d(0.5 * p - 0.5 * f.width, 0.5 * p, 0.0);
  im.ijk_to_ras = ras_from_world(scenario) * f.probe.matrix() * ijk_to_u;
  im.gray = f.image.gray;
  return im;
}

Eigen::Matrix4d ct_to_em_ras(const Scenario& scenario, const CtImage& image) {
  // p_RAS(CT) = 1000 D p_c; p_c = T_c_tracker p_tracker (estimated); p_RAS = ras_from_world
  // p_tracker, so CtToEm = ras_from_world * T_c_tracker^-1 * (1000 D)^-1
  Eigen::Matrix4d ct_ras_from_c = Eigen::Matrix4d::Identity();
  ct_ras_from_c.block<3, 3>(0, 0) = kLpsToRas / units::kMm;
  return ras_from_world(scenario) * image.T_c_tracker.inverse().matrix() * ct_ras_from_c.inverse();
}

Eigen::Matrix4d ct_to_reference0_ras(const CtImage& image) {
  // T_w_c conjugated by D like a pose (pose_to_ras): CT-RAS [mm] -> F_w with its x, y flipped
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 3>(0, 0) = kLpsToRas * image.T_w_c.linear() * kLpsToRas;
  m.block<3, 1>(0, 3) = kLpsToRas * image.T_w_c.translation() / units::kMm;
  return m;
}

bool serve_ct(IgtlServer& server, const Scenario& scenario, const CtImage& image) {
  if (!image.volume) return false;
  server.publish_image(std::make_shared<const IgtlImage>(igtl_image(*image.volume)));
  if (image.registered) {
    server.set_fixed_transform({"CtToEm", ct_to_em_ras(scenario, image)});
    server.set_fixed_transform({"CtToEmReference0", ct_to_reference0_ras(image)});
  }
  return true;
}

}  // namespace acus::app
