#pragma once
// sim::Model: everything fixed after loading (mesh, materials per layer, needle, boundary
// conditions, solver settings). It never changes once built; State holds what does. The one
// exception: a layer's interaction law (puncture force, cutting force, friction), which bounds
// constraint rows only, may be changed between steps through Simulation::set_layer_interaction
// (seed 002's online parametrisation); E, ν, ρ, the mesh and everything else stay as built.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "sim/box_phantom.h"
#include "sim/probe.h"
#include "sim/tet_mesh.h"

namespace acus::sim {

/// Mechanical and interaction properties of one tissue layer (SI units).
struct Material {
  std::string name = "tissue";
  double young_modulus = 25e3;      // E [Pa]
  double poisson_ratio = 0.45;      // nu [-], 0 <= nu < 0.5
  double density = 1000.0;          // rho [kg/m^3]
  double rayleigh_mass = 0.0;       // alpha of D = alpha M + beta K [1/s]
  double rayleigh_stiffness = 0.0;  // beta of D = alpha M + beta K [s]
  double puncture_force = 1.0;      // contact force at which the needle punctures the layer [N]
  double cutting_force = 0.5;       // axial resistance at the advancing tip [N]
  double friction = 20.0;           // axial friction per inserted length [N/m]
  bool rigid = false;               // a rigid obstacle (bone): its nodes are fixed and the
                                    // needle cannot enter it (its surface is a Bullet obstacle)
};

/// The needle as built from the catalogue and the scenario (SI units).
struct NeedleParams {
  std::string name = "18G steel";
  double length = 0.15;             // [m]
  double outer_diameter = 1.27e-3;  // [m]
  double inner_diameter = 0.838e-3; // [m] (0 for a solid wire)
  double young_modulus = 193e9;     // E [Pa]
  double shear_modulus = 74.8e9;    // G [Pa]
  double density = 8000.0;          // [kg/m^3] (stainless steel)
  double bevel_angle = 0.5236;      // bevel angle [rad] (30 deg)
  int beams = 20;                   // number of beam elements
};

/// Needle–tissue interaction settings (issue 4; seed 000's constraint pipeline, seed 002's
/// constraint distance).
struct InteractionParams {
  bool enabled = true;                 // false: the needle is a kinematic straight shaft that
                                       // does not touch the tissue
  double constraint_distance = 5e-3;   // spacing of the sliding points along the inserted
                                       // shaft [m] (seed 002)
  double tip_anchor_distance = 0.5e-3; // the tip's tissue point is renewed after this advance [m]
  double load_radius = 2e-3;           // constraint loads in the tissue (tip, sliding points)
                                       // spread over the nodes within this radius [m] (see
                                       // TissuePoint)
  double contact_radius = 5e-3;        // the same for the tip pressing on a surface before
                                       // puncture: the skin or capsule is a membrane that
                                       // spreads the tip's load [m]
  double contact_friction = 1.0;       // Coulomb coefficient of the tip on a surface before
                                       // puncture (a sharp tip does not skate) [-]
  double bevel_steering = 35.0;        // gain on the bevel's turn of the cutting direction [-]
                                       // (0: a symmetric tip that cuts along its axis);
                                       // calibrated against seed 004 (needle_tissue.cpp)
  int pgs_max_iterations = 200;        // SC: cap on the Gauss–Seidel sweeps
  double pgs_tolerance = 1e-6;         // SC: residual to stop at [m] (a micrometre)
  double needle_damping = 0.0;         // Rayleigh mass damping of the needle [1/s]
};

/// A face of the phantom's bounding box, used to name fixed boundaries.
enum class BoxFace { XMin, XMax, YMin, YMax, ZMin, ZMax };

/// Returns "x_min" ... "z_max".
const char* box_face_name(BoxFace f);
/// Parses "x_min" ... "z_max"; nullopt for anything else.
std::optional<BoxFace> parse_box_face(const std::string& s);

/// A plane of fixed nodes: every node within `tolerance` of it is fixed.
struct FixedPlane {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();    // a point on the plane [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // plane normal (unit)
  double tolerance = 1e-6;                            // [m]
};

/// Nodes moved by a prescribed displacement (an indenter, a pushed face): the nodes on a box
/// face, or on a plane, or inside an axis-aligned box (exactly one selection is used).
struct PrescribedDisplacement {
  std::optional<BoxFace> face;                    // nodes on this face of the bounding box
  std::optional<FixedPlane> plane;                // or within tolerance of this plane
  std::optional<Eigen::AlignedBox3d> box;         // or inside this box [m]
  Eigen::Vector3d displacement = Eigen::Vector3d::Zero();  // final displacement [m]
  double ramp_time = 0.0;  // linear ramp from zero over this time [s]; 0 = at once
};

/// Time integration mode of the tissue.
enum class IntegrationMode { Static, Dynamic };

/// When the tissue system matrix is refactorised.
enum class RefactorPolicy {
  EveryStep,  // factorise A every step and solve directly
  EveryN,     // factorise every `refactor_interval` steps; in between, PCG on the current A
              // preconditioned by the stale factor
  Async,      // a worker thread refactorises continuously from the latest A; the step runs PCG
              // preconditioned by the newest finished factor (Courtecuisse et al.)
};

/// Returns "every-step", "every-n" or "async".
const char* refactor_policy_name(RefactorPolicy p);

/// Settings of the tissue linear solves (sim/tissue_solver.h).
struct TissueSolverSettings {
  RefactorPolicy refactor = RefactorPolicy::Async;
  int refactor_interval = 10;          // steps between factorisations for EveryN
  int cg_max_iterations = 50;          // PCG iteration cap (EveryN, Async)
  double cg_tolerance = 1e-4;          // PCG relative residual |r|/|b| (README: Performance)
  int newton_max_iterations = 40;      // static solve iteration cap
  double newton_tolerance = 1e-9;      // static: |residual| / |loads| to stop
  int threads = 2;                     // cores of the step's triangular solves: 1 or 2
                                       // (a helper thread, sim/fork_join.h)
};

/// Solver settings.
struct SolverParams {
  double time_step = 0.01;                              // h [s]
  IntegrationMode mode = IntegrationMode::Dynamic;      // static or implicit Euler
  Eigen::Vector3d gravity{0.0, 0.0, -9.81};             // [m/s^2]
  bool start_at_equilibrium = true;  // begin from static equilibrium under gravity (a phantom
                                     // at rest), not from the unloaded mesh
  int max_halvings = 3;              // a failed step is retried with h/2, h/4, ... this often
  TissueSolverSettings tissue;       // linear solves and refactorisation
};

/// Everything needed to build a Model.
struct ModelParams {
  BoxPhantomParams phantom;            // generated mesh (when mesh_file is empty)
  std::optional<std::string> mesh_file;  // a Gmsh .msh or TetGen .node/.ele file instead
  double mesh_unit = 1e-3;             // length of one file unit [m] (1e-3: the file is in mm)
  std::vector<Material> layers{Material{}};  // one per layer, top first
  NeedleParams needle;
  InteractionParams interaction;
  SolverParams solver;
  std::vector<BoxFace> fixed_faces{BoxFace::ZMin};
  std::vector<FixedPlane> fixed_planes;
  std::vector<ProbeParams> probes;     // material points reported at the end of a run
  std::vector<PrescribedDisplacement> prescribed;  // moved boundary nodes
};

/// The immutable model.
struct Model {
  TetMesh mesh;                             // rest mesh with a layer per element
  std::vector<SurfaceTriangle> surface;     // boundary triangles, outward
  std::vector<Material> layers;             // materials, index = layer tag
  NeedleParams needle;
  InteractionParams interaction;
  SolverParams solver;
  std::vector<int> fixed_nodes;             // sorted node indices with zero displacement
  std::vector<Probe> probes;                // located probes, in declaration order
  std::vector<int> prescribed_nodes;        // nodes with a prescribed displacement (also in
                                            // fixed_nodes), each once
  std::vector<int> prescribed_set;          // for each of them, the index of its entry in
                                            // `prescribed` (the last entry that selects it)
  std::vector<PrescribedDisplacement> prescribed;  // the entries, as given
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero();  // bounding box of the rest mesh [m]
  Eigen::Vector3d box_max = Eigen::Vector3d::Zero();  // [m]
};

/// Result of build_model(): a model, or the reasons it could not be built.
struct ModelBuild {
  std::optional<Model> model;
  std::vector<std::string> errors;  // mesh errors, empty layers, no fixed node, ...
  std::vector<std::string> warnings;  // e.g. sliver count
  int bad_probe = -1;                 // index of the probe outside the mesh, if that failed
  int bad_prescribed = -1;            // index of a prescribed displacement selecting no node
};

/// Builds the model: generates the mesh or loads `mesh_file` (sim/mesh_io.h), checks it
/// (check_mesh), extracts the surface, collects the fixed nodes and locates the probes. Fails
/// with messages instead of asserting on user input.
ModelBuild build_model(const ModelParams& params);

}  // namespace acus::sim
