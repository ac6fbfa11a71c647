#include "sim/model.h"

#include "sim/mesh_io.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace acus::sim {

const char* refactor_policy_name(RefactorPolicy p) {
  switch (p) {
    case RefactorPolicy::EveryStep: return "every-step";
    case RefactorPolicy::EveryN: return "every-n";
    case RefactorPolicy::Async: return "async";
  }
  return "?";
}

const char* box_face_name(BoxFace f) {
  switch (f) {
    case BoxFace::XMin: return "x_min";
    case BoxFace::XMax: return "x_max";
    case BoxFace::YMin: return "y_min";
    case BoxFace::YMax: return "y_max";
    case BoxFace::ZMin: return "z_min";
    case BoxFace::ZMax: return "z_max";
  }
  return "?";
}

std::optional<BoxFace> parse_box_face(const std::string& s) {
  for (BoxFace f : {BoxFace::XMin, BoxFace::XMax, BoxFace::YMin, BoxFace::YMax, BoxFace::ZMin,
                    BoxFace::ZMax}) {
    if (s == box_face_name(f)) return f;
  }
  return std::nullopt;
}

ModelBuild build_model(const ModelParams& params) {
  ModelBuild out;
  Model m;
  {
    // the needle and its interaction (messages name the scenario keys' meaning, SI inside)
    const NeedleParams& n = params.needle;
    const InteractionParams& ip = params.interaction;
    if (n.beams < 2) {
      out.errors.push_back("needle: " + std::to_string(n.beams) + " beams (at least 2 needed)");
    }
    if (!(n.length > 0.0) || !(n.outer_diameter > n.inner_diameter) || !(n.inner_diameter >= 0.0)) {
      out.errors.push_back("needle: length and diameters must be positive, inner < outer");
    }
    if (!(n.bevel_angle > 0.0 && n.bevel_angle < 0.5 * 3.14159265358979323846)) {
      out.errors.push_back("needle: bevel angle must be in (0, 90) degrees");
    }
    if (!(ip.constraint_distance > 0.0) || !(ip.constraint_distance < n.length)) {
      out.errors.push_back("needle: constraint distance " +
                           std::to_string(ip.constraint_distance * 1e3) +
                           " mm must be > 0 and shorter than the needle (" +
                           std::to_string(n.length * 1e3) + " mm)");
    }
    if (!(ip.tip_anchor_distance > 0.0) || !(ip.load_radius >= 0.0) ||
        !(ip.contact_radius >= 0.0) ||
        !(ip.contact_friction >= 0.0) || !(ip.pgs_tolerance > 0.0) ||
        ip.pgs_max_iterations < 1 || !(ip.needle_damping >= 0.0)) {
      out.errors.push_back("interaction: anchor distance, tolerance and iterations must be > 0");
    }
    if (!out.errors.empty()) return out;
  }
  if (params.mesh_file) {
    std::vector<std::string> names;
    for (const Material& mat : params.layers) names.push_back(mat.name);
    MeshLoad load = load_mesh(*params.mesh_file, params.mesh_unit, names);
    out.warnings = load.warnings;
    if (!load.ok()) {
      out.errors.push_back(load.error);
      return out;
    }
    m.mesh = std::move(*load.mesh);
  } else {
    m.mesh = make_box_phantom(params.phantom);
    const MeshCheck check = check_mesh(m.mesh, static_cast<int>(params.layers.size()));
    if (!check.ok()) {
      out.errors = check.errors;
      return out;
    }
    if (check.sliver_count > 0) {
      out.warnings.push_back(std::to_string(check.sliver_count) +
                             " sliver elements (dihedral angle outside 5-175 deg)");
    }
  }
  m.surface = boundary_surface(m.mesh);
  m.layers = params.layers;
  m.needle = params.needle;
  m.interaction = params.interaction;
  m.solver = params.solver;
  m.box_min = m.mesh.nodes.rowwise().minCoeff();
  m.box_max = m.mesh.nodes.rowwise().maxCoeff();

  const double tol = 1e-9 * (m.box_max - m.box_min).norm();
  // nodes of rigid layers (obstacles) do not move
  std::vector<unsigned char> rigid_node(m.mesh.nodes.cols(), 0);
  for (size_t e = 0; e < m.mesh.tets.size(); ++e) {
    if (!m.layers[m.mesh.tet_layer[e]].rigid) continue;
    for (int k = 0; k < 4; ++k) rigid_node[m.mesh.tets[e][k]] = 1;
  }
  for (int i = 0; i < static_cast<int>(m.mesh.nodes.cols()); ++i) {
    const Eigen::Vector3d p = m.mesh.nodes.col(i);
    bool fixed = rigid_node[i] != 0;
    for (BoxFace f : params.fixed_faces) {
      const int axis = static_cast<int>(f) / 2;
      const bool is_max = static_cast<int>(f) % 2 == 1;
      const double bound = is_max ? m.box_max[axis] : m.box_min[axis];
      if (std::abs(p[axis] - bound) <= tol) fixed = true;
    }
    for (const FixedPlane& pl : params.fixed_planes) {
      if (std::abs((p - pl.point).dot(pl.normal.normalized())) <= pl.tolerance) fixed = true;
    }
    int prescribed = -1;
    for (size_t k = 0; k < params.prescribed.size(); ++k) {
      const PrescribedDisplacement& pd = params.prescribed[k];
      bool hit = false;
      if (pd.face) {
        const int axis = static_cast<int>(*pd.face) / 2;
        const bool is_max = static_cast<int>(*pd.face) % 2 == 1;
        hit = std::abs(p[axis] - (is_max ? m.box_max[axis] : m.box_min[axis])) <= tol;
      } else if (pd.plane) {
        hit = std::abs((p - pd.plane->point).dot(pd.plane->normal.normalized())) <=
              pd.plane->tolerance;
      } else if (pd.box) {
        hit = pd.box->contains(p);
      }
      if (hit) prescribed = static_cast<int>(k);
    }
    if (prescribed >= 0) {
      m.prescribed_nodes.push_back(i);
      m.prescribed_set.push_back(prescribed);
      fixed = true;
    }
    if (fixed) m.fixed_nodes.push_back(i);
  }
  m.prescribed = params.prescribed;
  for (size_t k = 0; k < params.prescribed.size(); ++k) {
    if (std::find(m.prescribed_set.begin(), m.prescribed_set.end(), static_cast<int>(k)) ==
        m.prescribed_set.end()) {
      out.errors.push_back("prescribed displacement " + std::to_string(k) + " selects no node");
      out.bad_prescribed = static_cast<int>(k);
      return out;
    }
  }
  if (m.fixed_nodes.empty()) {
    const std::string msg = "no node is fixed: the boundary conditions select no node";
    if (m.solver.mode == IntegrationMode::Static) {
      out.errors.push_back(msg + " (a static solve needs at least one)");
      return out;
    }
    out.warnings.push_back(msg + " (the phantom floats)");
  }
  for (size_t i = 0; i < params.probes.size(); ++i) {
    const ProbeParams& pp = params.probes[i];
    std::optional<Probe> probe = locate_probe(m.mesh, pp);
    if (!probe) {
      const Eigen::Vector3d mm = pp.position * 1e3;
      std::ostringstream msg;
      msg << "probe '" << pp.name << "' at [" << mm.x() << ", " << mm.y() << ", " << mm.z()
          << "] mm lies outside the mesh";
      out.errors.push_back(msg.str());
      out.bad_probe = static_cast<int>(i);
      return out;
    }
    m.probes.push_back(*probe);
  }
  out.model = std::move(m);
  return out;
}

}  // namespace acus::sim
