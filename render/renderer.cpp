#include "render/renderer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cassert>
#include <cctype>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <numbers>

#include "render/decimate.h"
#include "render/gl_api.h"

// [SECTION] camera
// [SECTION] colours
// [SECTION] shaders and GL helpers
// [SECTION] geometry builders (tissue, needle tube, sphere)
// [SECTION] Renderer

namespace acus::render {

// ---------------------------------------------------------------------------------------------
// [SECTION] camera

Eigen::Vector3f OrbitCamera::eye() const {
  const Eigen::Vector3f dir(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw),
                            std::sin(pitch));
  return target + distance * dir;
}

Eigen::Matrix4f OrbitCamera::view() const {
  const Eigen::Vector3f e = eye();
  const Eigen::Vector3f f = (target - e).normalized();
  Eigen::Vector3f s = f.cross(Eigen::Vector3f::UnitZ());
  if (s.squaredNorm() < 1e-12f) s = Eigen::Vector3f::UnitX();  // looking straight up or down
  s.normalize();
  const Eigen::Vector3f u = s.cross(f);
  Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
  m.block<1, 3>(0, 0) = s.transpose();
  m.block<1, 3>(1, 0) = u.transpose();
  m.block<1, 3>(2, 0) = -f.transpose();
  m(0, 3) = -s.dot(e);
  m(1, 3) = -u.dot(e);
  m(2, 3) = f.dot(e);
  return m;
}

Eigen::Matrix4f OrbitCamera::projection(float aspect) const {
  // near and far follow the distance so depth precision stays good at any zoom
  const float n = 0.01f * distance;
  const float f = 20.0f * distance;
  const float t = 1.0f / std::tan(0.5f * fov_y);
  Eigen::Matrix4f p = Eigen::Matrix4f::Zero();
  p(0, 0) = t / std::max(aspect, 1e-6f);
  p(1, 1) = t;
  p(0, 2) = -shift_x;  // ndc_x += shift_x (clip w = -z_view)
  p(1, 2) = -shift_y;  // ndc_y += shift_y
  p(2, 2) = -(f + n) / (f - n);
  p(2, 3) = -2.0f * f * n / (f - n);
  p(3, 2) = -1.0f;
  return p;
}

void OrbitCamera::frame_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, float aspect,
                            float free_half_width, float free_half_height) {
  target = (0.5 * (lo + hi)).cast<float>();
  const float radius = std::max(0.5f * static_cast<float>((hi - lo).norm()), 1e-4f);
  // the smallest distance at which every corner projects inside the free part of the view
  // (centred on the shifts, half-sizes 1 - |shift| in NDC), found by bisection: the projected
  // size shrinks monotonically with the distance for points around the target
  constexpr float kFill = 0.82f;  // fraction of the free half-width and half-height used
  const float half_width =
      std::max(free_half_width > 0.0f ? free_half_width : 1.0f - std::abs(shift_x), 0.05f);
  const float half_height =
      std::max(free_half_height > 0.0f ? free_half_height : 1.0f - std::abs(shift_y), 0.05f);
  const Eigen::Vector3f a = lo.cast<float>();
  const Eigen::Vector3f b = hi.cast<float>();
  auto fits = [&](float d) {
    OrbitCamera c = *this;
    c.distance = d;
    const Eigen::Matrix4f pv = c.projection(aspect) * c.view();
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3f corner((k & 1) ? b.x() : a.x(), (k & 2) ? b.y() : a.y(),
                                   (k & 4) ? b.z() : a.z());
      const Eigen::Vector4f clip = pv * corner.homogeneous();
      if (clip.w() <= 0.0f) return false;
      const float x = clip.x() / clip.w() - shift_x;
      const float y = clip.y() / clip.w() - shift_y;
      if (std::abs(x) > kFill * half_width || std::abs(y) > kFill * half_height) return false;
    }
    return true;
  };
  float near_d = 0.5f * radius;  // too close (corners outside or behind the eye)
  float far_d = 200.0f * radius;
  if (fits(near_d)) {
    distance = near_d;
    return;
  }
  for (int i = 0; i < 40; ++i) {
    const float mid = 0.5f * (near_d + far_d);
    (fits(mid) ? far_d : near_d) = mid;
  }
  distance = far_d;
}

void OrbitCamera::orbit(float dyaw, float dpitch) {
  constexpr float kLimit = 89.0f * std::numbers::pi_v<float> / 180.0f;
  yaw = std::remainder(yaw + dyaw, 2.0f * std::numbers::pi_v<float>);
  pitch = std::clamp(pitch + dpitch, -kLimit, kLimit);
}

void OrbitCamera::pan(float dx, float dy, int viewport_height) {
  const Eigen::Matrix4f v = view();
  const Eigen::Vector3f right = v.block<1, 3>(0, 0).transpose();
  const Eigen::Vector3f up = v.block<1, 3>(1, 0).transpose();
  const float metres_per_pixel =
      2.0f * distance * std::tan(0.5f * fov_y) / static_cast<float>(std::max(viewport_height, 1));
  target += metres_per_pixel * (-dx * right + dy * up);
}

void OrbitCamera::zoom(float factor) { distance = std::clamp(distance * factor, 1e-4f, 1e3f); }

std::optional<Eigen::Vector2f> OrbitCamera::project(const Eigen::Vector3f& p, int width,
                                                    int height) const {
  const float aspect = static_cast<float>(width) / static_cast<float>(std::max(height, 1));
  const Eigen::Vector4f clip = projection(aspect) * view() * p.homogeneous();
  if (clip.w() <= 1e-9f) return std::nullopt;
  const Eigen::Vector2f ndc = clip.head<2>() / clip.w();
  return Eigen::Vector2f((0.5f * ndc.x() + 0.5f) * static_cast<float>(width),
                         (0.5f - 0.5f * ndc.y()) * static_cast<float>(height));
}

void apply_preset(OrbitCamera& camera, CameraPreset preset, const Eigen::Vector3f& needle_axis) {
  constexpr float kDeg = std::numbers::pi_v<float> / 180.0f;
  switch (preset) {
    case CameraPreset::Front: camera.yaw = -90.0f * kDeg; camera.pitch = 12.0f * kDeg; break;
    case CameraPreset::Side: camera.yaw = 0.0f; camera.pitch = 12.0f * kDeg; break;
    case CameraPreset::Top: camera.yaw = -90.0f * kDeg; camera.pitch = 89.0f * kDeg; break;
    case CameraPreset::Oblique: camera.yaw = 0.75f; camera.pitch = 0.55f; break;
    case CameraPreset::Needle: {
      // the eye behind the base: it looks along +axis, so it sits at -axis from the target
      const Eigen::Vector3f back = -needle_axis.normalized();
      camera.pitch = std::clamp(std::asin(std::clamp(back.z(), -1.0f, 1.0f)), -89.0f * kDeg,
                                89.0f * kDeg);
      camera.yaw = std::abs(back.x()) + std::abs(back.y()) > 1e-6f
                       ? std::atan2(back.y(), back.x())
                       : -90.0f * kDeg;  // straight down: keep world y up on the screen
      break;
    }
  }
}

std::optional<Plane> cut_plane(const sim::Snapshot& snapshot, const OrbitCamera& camera,
                               CutPlane cut) {
  if (cut == CutPlane::Off) return std::nullopt;
  const Eigen::Vector3f origin = snapshot.needle_base.translation().cast<float>();
  Eigen::Vector3f axis = snapshot.needle_base.linear().col(2).cast<float>();
  if (axis.squaredNorm() < 1e-12f) axis = -Eigen::Vector3f::UnitZ();
  axis.normalize();
  // the plane contains the axis; its normal is a chosen direction made orthogonal to the axis
  Eigen::Vector3f want = Eigen::Vector3f::UnitX();
  if (cut == CutPlane::Auto) {
    const Eigen::Vector3f view = (camera.target - camera.eye()).normalized();
    if (std::abs(view.dot(axis)) > std::cos(30.0f * std::numbers::pi_v<float> / 180.0f)) {
      return std::nullopt;
    }
    // the one of x and y (made orthogonal to the axis) more along the view direction
    const Eigen::Vector3f nx = (Eigen::Vector3f::UnitX() - axis.x() * axis).normalized();
    const Eigen::Vector3f ny = (Eigen::Vector3f::UnitY() - axis.y() * axis).normalized();
    want = std::abs(view.dot(nx)) >= std::abs(view.dot(ny)) ? Eigen::Vector3f::UnitX()
                                                            : Eigen::Vector3f::UnitY();
  }
  if (cut == CutPlane::Axial) want = Eigen::Vector3f::UnitY();
  if (cut == CutPlane::Facing) want = camera.eye() - origin;
  Eigen::Vector3f normal = want - want.dot(axis) * axis;
  if (normal.squaredNorm() < 1e-10f) {  // along the axis: any orthogonal direction will do
    normal = axis.cross(std::abs(axis.x()) < 0.9f ? Eigen::Vector3f::UnitX()
                                                  : Eigen::Vector3f::UnitY());
  }
  Plane plane{origin, normal.normalized()};
  if (plane.distance(camera.eye()) < 0.0f) plane.normal = -plane.normal;
  // a hair towards the cut-away side, so that mesh faces lying exactly in the plane (a grid
  // plane through the axis) are cut on one side only
  plane.point += 1e-5f * plane.normal;
  return plane;
}

// ---------------------------------------------------------------------------------------------
// [SECTION] colours

namespace {

bool contains(const std::string& haystack, const char* needle) {
  std::string lower = haystack;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return lower.find(needle) != std::string::npos;
}

}  // namespace

Eigen::Vector3f layer_color(const std::string& name, int index) {
  // tissue-like colours for the usual phantom layer names
  struct Named {
    const char* key;
    Eigen::Vector3f color;
  };
  static const Named kNamed[] = {
      {"skin", {0.93f, 0.71f, 0.58f}},   {"fat", {0.96f, 0.84f, 0.48f}},
      {"muscle", {0.78f, 0.33f, 0.33f}}, {"liver", {0.58f, 0.25f, 0.24f}},
      {"kidney", {0.66f, 0.30f, 0.36f}}, {"prostate", {0.82f, 0.52f, 0.55f}},
      {"gel", {0.92f, 0.80f, 0.56f}},    {"bone", {0.92f, 0.90f, 0.82f}},
      {"tumo", {0.55f, 0.62f, 0.30f}},
  };
  for (const auto& n : kNamed) {
    if (contains(name, n.key)) return n.color;
  }
  // otherwise warm, distinct, light-to-dark so neighbouring layers separate
  static const Eigen::Vector3f kPalette[] = {
      {0.92f, 0.68f, 0.55f}, {0.95f, 0.82f, 0.47f}, {0.80f, 0.40f, 0.36f},
      {0.88f, 0.55f, 0.30f}, {0.62f, 0.30f, 0.30f}, {0.85f, 0.62f, 0.70f},
  };
  constexpr int kCount = static_cast<int>(std::size(kPalette));
  return kPalette[((index % kCount) + kCount) % kCount];
}

Eigen::Vector3f layer_color(const DrawOptions& options, const sim::SurfaceTopology& topology,
                            int index) {
  if (index >= 0 && index < static_cast<int>(options.layer_colors.size())) {
    return options.layer_colors[static_cast<size_t>(index)];
  }
  auto name_of = [&](int l) {
    return (l >= 0 && l < static_cast<int>(topology.layer_names.size()))
               ? topology.layer_names[static_cast<size_t>(l)]
               : std::string();
  };
  const Eigen::Vector3f base = layer_color(name_of(index), index);
  // layers with the same kind of name ("gelatin 25 kPa", "gelatin 90 kPa") would look alike:
  // each repeat gets a deeper, more saturated shade (the colour raised to a higher power)
  int repeats = 0;
  for (int l = 0; l < index; ++l) {
    if ((layer_color(name_of(l), l) - base).squaredNorm() < 1e-8f) ++repeats;
  }
  if (repeats == 0) return base;
  const float power = 1.0f + 1.6f * static_cast<float>(repeats);
  return Eigen::Vector3f(std::pow(base.x(), power), std::pow(base.y(), power),
                         std::pow(base.z(), power));
}

// ---------------------------------------------------------------------------------------------
// [SECTION] shaders and GL helpers

namespace {

constexpr const char* kLitVertex = R"(#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_color;
uniform mat4 u_model;
uniform mat4 u_view;
uniform mat4 u_projection;
uniform vec4 u_clip;  // world-space plane; the side where dot(u_clip, p) < 0 is clipped
out vec3 v_position;  // view space
out vec3 v_normal;    // view space
out vec3 v_color;
void main() {
  mat4 model_view = u_view * u_model;
  vec4 world = u_model * vec4(a_position, 1.0);
  gl_ClipDistance[0] = dot(u_clip, world);  // used only while GL_CLIP_DISTANCE0 is enabled
  vec4 p = u_view * world;
  v_position = p.xyz;
  v_normal = mat3(model_view) * a_normal;  // models are scaled uniformly
  v_color = a_color;
  gl_Position = u_projection * p;
}
)";

// Lambert with ambient from a key and a fill light fixed to the camera, plus a Blinn-Phong
// highlight for the metal needle; back faces are lit from their own side and dimmed.
constexpr const char* kLitFragment = R"(#version 330 core
in vec3 v_position;
in vec3 v_normal;
in vec3 v_color;
uniform vec3 u_tint;
uniform float u_alpha;
uniform float u_specular;
uniform float u_back_dim;
uniform float u_unlit;  // 1: the vertex colour exactly (colour-mapped faces), 0: lit
out vec4 frag_color;
void main() {
  if (u_unlit > 0.5) {
    frag_color = vec4(v_color * u_tint, u_alpha);
    return;
  }
  vec3 n = normalize(v_normal);
  if (!gl_FrontFacing) n = -n;
  vec3 to_eye = normalize(-v_position);
  const vec3 key = normalize(vec3(-0.45, 0.65, 0.62));
  const vec3 fill = normalize(vec3(0.70, -0.20, 0.50));
  float diffuse = 0.68 * max(dot(n, key), 0.0) + 0.28 * max(dot(n, fill), 0.0);
  float ambient = 0.30;
  vec3 h = normalize(key + to_eye);
  float highlight = u_specular * pow(max(dot(n, h), 0.0), 40.0);
  vec3 c = v_color * u_tint * (ambient + diffuse) + vec3(highlight);
  if (!gl_FrontFacing) c *= u_back_dim;
  frag_color = vec4(c, u_alpha);
}
)";

// A full-screen triangle from gl_VertexID, with a vertical gradient.
constexpr const char* kBackgroundVertex = R"(#version 330 core
out float v_height;
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  v_height = p.y;
  gl_Position = vec4(2.0 * p - 1.0, 0.0, 1.0);
}
)";

constexpr const char* kBackgroundFragment = R"(#version 330 core
in float v_height;
uniform vec3 u_top;
uniform vec3 u_bottom;
out vec4 frag_color;
void main() {
  float t = clamp(v_height, 0.0, 1.0);
  frag_color = vec4(mix(u_bottom, u_top, t * t * (3.0 - 2.0 * t)), 1.0);
}
)";

GLuint compile_shader(GLenum kind, const char* source, std::string* error) {
  const GLuint s = gl::CreateShader(kind);
  gl::ShaderSource(s, 1, &source, nullptr);
  gl::CompileShader(s);
  GLint ok = GL_FALSE;
  gl::GetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (ok == GL_TRUE) return s;
  GLint length = 0;
  gl::GetShaderiv(s, GL_INFO_LOG_LENGTH, &length);
  std::string log(static_cast<size_t>(std::max(length, 1)), '\0');
  gl::GetShaderInfoLog(s, length, nullptr, log.data());
  if (error) {
    *error = std::string(kind == GL_VERTEX_SHADER ? "vertex" : "fragment") +
             " shader does not compile: " + log.c_str();
  }
  gl::DeleteShader(s);
  return 0;
}

GLuint link_program(const char* vertex, const char* fragment, std::string* error) {
  const GLuint vs = compile_shader(GL_VERTEX_SHADER, vertex, error);
  if (vs == 0) return 0;
  const GLuint fs = compile_shader(GL_FRAGMENT_SHADER, fragment, error);
  if (fs == 0) {
    gl::DeleteShader(vs);
    return 0;
  }
  const GLuint p = gl::CreateProgram();
  gl::AttachShader(p, vs);
  gl::AttachShader(p, fs);
  gl::LinkProgram(p);
  gl::DeleteShader(vs);  // flagged; freed with the program
  gl::DeleteShader(fs);
  GLint ok = GL_FALSE;
  gl::GetProgramiv(p, GL_LINK_STATUS, &ok);
  if (ok == GL_TRUE) return p;
  GLint length = 0;
  gl::GetProgramiv(p, GL_INFO_LOG_LENGTH, &length);
  std::string log(static_cast<size_t>(std::max(length, 1)), '\0');
  gl::GetProgramInfoLog(p, length, nullptr, log.data());
  if (error) *error = std::string("shader program does not link: ") + log.c_str();
  gl::DeleteProgram(p);
  return 0;
}

/// One vertex of every lit mesh.
struct Vertex {
  Eigen::Vector3f position;  // [m]
  Eigen::Vector3f normal;    // unit
  Eigen::Vector3f color;     // RGB in [0, 1]
};
static_assert(sizeof(Vertex) == 9 * sizeof(float), "Vertex must be tightly packed");

/// A vertex array with its vertex buffer and (optional) index buffer.
struct Mesh {
  GLuint vao = 0;
  GLuint vbo = 0;
  GLuint ibo = 0;
  GLsizei count = 0;  // vertices (no index buffer) or indices to draw

  void create(bool indexed) {
    gl::GenVertexArrays(1, &vao);
    gl::GenBuffers(1, &vbo);
    gl::BindVertexArray(vao);
    gl::BindBuffer(GL_ARRAY_BUFFER, vbo);
    const auto stride = static_cast<GLsizei>(sizeof(Vertex));
    gl::EnableVertexAttribArray(0);
    gl::VertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, stride,
                            reinterpret_cast<const void*>(offsetof(Vertex, position)));
    gl::EnableVertexAttribArray(1);
    gl::VertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, stride,
                            reinterpret_cast<const void*>(offsetof(Vertex, normal)));
    gl::EnableVertexAttribArray(2);
    gl::VertexAttribPointer(2, 3, GL_FLOAT, GL_FALSE, stride,
                            reinterpret_cast<const void*>(offsetof(Vertex, color)));
    if (indexed) {
      gl::GenBuffers(1, &ibo);
      gl::BindBuffer(GL_ELEMENT_ARRAY_BUFFER, ibo);  // recorded in the vertex array
    }
    gl::BindVertexArray(0);
  }

  // Replaces the contents (orphaning the old storage so the GPU need not wait for it).
  void upload(const std::vector<Vertex>& vertices, const std::vector<uint32_t>* indices,
              GLenum usage) {
    gl::BindVertexArray(vao);
    gl::BindBuffer(GL_ARRAY_BUFFER, vbo);
    gl::BufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertices.size() * sizeof(Vertex)),
                   vertices.data(), usage);
    if (indices != nullptr) {
      gl::BufferData(GL_ELEMENT_ARRAY_BUFFER,
                     static_cast<GLsizeiptr>(indices->size() * sizeof(uint32_t)), indices->data(),
                     usage);
      count = static_cast<GLsizei>(indices->size());
    } else {
      count = static_cast<GLsizei>(vertices.size());
    }
    gl::BindVertexArray(0);
  }

  void draw() const {
    if (count == 0) return;
    gl::BindVertexArray(vao);
    if (ibo != 0) {
      gl::DrawElements(GL_TRIANGLES, count, GL_UNSIGNED_INT, nullptr);
    } else {
      gl::DrawArrays(GL_TRIANGLES, 0, count);
    }
  }

  void destroy() {
    if (ibo != 0) gl::DeleteBuffers(1, &ibo);
    if (vbo != 0) gl::DeleteBuffers(1, &vbo);
    if (vao != 0) gl::DeleteVertexArrays(1, &vao);
    ibo = vbo = vao = 0;
    count = 0;
  }
};

// ---------------------------------------------------------------------------------------------
// [SECTION] geometry builders (tissue, needle tube, sphere)

/// Whether two vectors hold the same bytes (a snapshot's nodes against the uploaded ones).
template <class T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

/// Node-to-triangle adjacency of a surface (compressed rows), built once per topology.
struct Adjacency {
  std::vector<int> offsets;    // node i's triangles are tris[offsets[i] .. offsets[i+1])
  std::vector<int> triangles;  // triangle indices
};

Adjacency build_adjacency(const sim::SurfaceTopology& topo, size_t node_count) {
  Adjacency a;
  a.offsets.assign(node_count + 1, 0);
  for (const auto& t : topo.triangles) {
    for (int v : t) {
      assert(v >= 0 && static_cast<size_t>(v) < node_count && "triangle names a missing node");
      ++a.offsets[static_cast<size_t>(v) + 1];
    }
  }
  for (size_t i = 0; i < node_count; ++i) a.offsets[i + 1] += a.offsets[i];
  a.triangles.resize(static_cast<size_t>(a.offsets.back()));
  std::vector<int> fill(a.offsets.begin(), a.offsets.end() - 1);
  for (size_t t = 0; t < topo.triangles.size(); ++t) {
    for (int v : topo.triangles[t])
      a.triangles[static_cast<size_t>(fill[v]++)] = static_cast<int>(t);
  }
  return a;
}

/// Three unshared vertices per surface triangle, so each triangle keeps its own layer colour
/// and (with flat shading) its own normal.
void build_tissue(const sim::Snapshot& s, const Adjacency& adjacency, const DrawOptions& options,
                  std::vector<Eigen::Vector3f>& face_normals, std::vector<Vertex>& out) {
  const sim::SurfaceTopology& topo = *s.topology;
  const size_t nt = topo.triangles.size();
  face_normals.resize(nt);
  for (size_t t = 0; t < nt; ++t) {
    const auto& tri = topo.triangles[t];
    const Eigen::Vector3f& a = s.nodes[static_cast<size_t>(tri[0])];
    const Eigen::Vector3f& b = s.nodes[static_cast<size_t>(tri[1])];
    const Eigen::Vector3f& c = s.nodes[static_cast<size_t>(tri[2])];
    face_normals[t] = (b - a).cross(c - a);  // length = twice the area (area weighting)
  }
  const bool stress =
      options.coloring == TissueColoring::VonMises && s.node_von_mises.size() == s.nodes.size();
  const float stress_scale = options.von_mises_max > 0.0f ? 1.0f / options.von_mises_max : 0.0f;
  // layer colours looked up once
  std::vector<Eigen::Vector3f> layer_colors(std::max<size_t>(topo.layer_names.size(), 1));
  for (size_t l = 0; l < layer_colors.size(); ++l) {
    layer_colors[l] = layer_color(options, topo, static_cast<int>(l));
  }
  const float crease_cos = std::cos(40.0f * std::numbers::pi_v<float> / 180.0f);

  out.resize(3 * nt);
  for (size_t t = 0; t < nt; ++t) {
    const auto& tri = topo.triangles[t];
    const Eigen::Vector3f n_face = face_normals[t].normalized();
    const int layer = t < topo.triangle_layer.size() ? topo.triangle_layer[t] : 0;
    const Eigen::Vector3f layer_rgb =
        (layer >= 0 && static_cast<size_t>(layer) < layer_colors.size())
            ? layer_colors[static_cast<size_t>(layer)]
            : layer_color(options, topo, layer);
    for (int k = 0; k < 3; ++k) {
      const auto node = static_cast<size_t>(tri[k]);
      Vertex& v = out[3 * t + static_cast<size_t>(k)];
      v.position = s.nodes[node];
      if (options.smooth_shading) {
        // average the neighbours on this side of any crease sharper than 40 degrees
        Eigen::Vector3f sum = Eigen::Vector3f::Zero();
        for (int i = adjacency.offsets[node]; i < adjacency.offsets[node + 1]; ++i) {
          const Eigen::Vector3f& m = face_normals[static_cast<size_t>(adjacency.triangles[i])];
          if (m.normalized().dot(n_face) >= crease_cos) sum += m;
        }
        v.normal = sum.squaredNorm() > 0.0f ? sum.normalized() : n_face;
      } else {
        v.normal = n_face;
      }
      v.color = stress ? viridis(s.node_von_mises[node] * stress_scale) : layer_rgb;
    }
  }
}

/// Any unit vector orthogonal to unit `t`.
Eigen::Vector3f orthogonal(const Eigen::Vector3f& t) {
  const Eigen::Vector3f a =
      std::abs(t.x()) < 0.9f ? Eigen::Vector3f::UnitX() : Eigen::Vector3f::UnitY();
  return t.cross(a).normalized();
}

/// A tube of `sides` facets along the polyline, with a flat cap at the base and a cone at the
/// tip; ring radii come from `radius_at` (so the tube keeps a minimum width on screen).
template <class RadiusAt>
void build_tube(const std::vector<Eigen::Vector3f>& points, RadiusAt radius_at,
                const Eigen::Vector3f& color, std::vector<Vertex>& vertices,
                std::vector<uint32_t>& indices, bool clear = true, bool tip_cone = true) {
  constexpr int kSides = 16;
  if (clear) {
    vertices.clear();
    indices.clear();
  }
  const auto first_vertex = static_cast<uint32_t>(vertices.size());
  // drop repeated points (zero-length segments have no direction)
  std::vector<Eigen::Vector3f> p;
  p.reserve(points.size());
  for (const auto& q : points) {
    if (p.empty() || (q - p.back()).squaredNorm() > 1e-16f) p.push_back(q);
  }
  const size_t n = p.size();
  if (n < 2) return;

  std::vector<Eigen::Vector3f> tangent(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f d = p[std::min(i + 1, n - 1)] - p[i > 0 ? i - 1 : 0];
    tangent[i] = d.normalized();
  }
  // the tip cone: its base ring sits a few radii back from the tip along the last segment
  const float tip_radius = radius_at(p[n - 1]);
  const float last = (p[n - 1] - p[n - 2]).norm();
  const float cone = tip_cone ? std::min(4.0f * tip_radius, 0.5f * last) : 0.0f;
  const Eigen::Vector3f cone_base = p[n - 1] - cone * tangent[n - 1];

  // rings: p[0] .. p[n-2], then the cone base; frames by parallel transport (no twisting)
  std::vector<Eigen::Vector3f> ring_center(p.begin(), p.end() - 1);
  std::vector<Eigen::Vector3f> ring_tangent(tangent.begin(), tangent.end() - 1);
  ring_center.push_back(cone_base);
  ring_tangent.push_back(tangent[n - 1]);
  const size_t rings = ring_center.size();

  Eigen::Vector3f u = orthogonal(ring_tangent[0]);
  std::vector<Eigen::Vector3f> ring_u(rings);
  for (size_t r = 0; r < rings; ++r) {
    const Eigen::Vector3f& t = ring_tangent[r];
    u = (u - u.dot(t) * t);
    if (u.squaredNorm() < 1e-12f) u = orthogonal(t);
    u.normalize();
    ring_u[r] = u;
  }
  auto ring_dir = [&](size_t r, int k) {
    const float a = 2.0f * std::numbers::pi_v<float> * static_cast<float>(k) / kSides;
    const Eigen::Vector3f v = ring_tangent[r].cross(ring_u[r]);
    return Eigen::Vector3f(std::cos(a) * ring_u[r] + std::sin(a) * v);
  };

  // shaft
  for (size_t r = 0; r < rings; ++r) {
    const float radius = r + 1 == rings ? tip_radius : radius_at(ring_center[r]);
    for (int k = 0; k < kSides; ++k) {
      const Eigen::Vector3f d = ring_dir(r, k);
      vertices.push_back({ring_center[r] + radius * d, d, color});
    }
  }
  for (size_t r = 0; r + 1 < rings; ++r) {
    const auto a = first_vertex + static_cast<uint32_t>(r * kSides);
    const auto b = first_vertex + static_cast<uint32_t>((r + 1) * kSides);
    for (uint32_t k = 0; k < kSides; ++k) {
      const uint32_t k1 = (k + 1) % kSides;
      indices.insert(indices.end(), {a + k, a + k1, b + k, b + k, a + k1, b + k1});
    }
  }
  // tip cone: slanted normals, one apex vertex per facet
  {
    const size_t r = rings - 1;
    const auto base = static_cast<uint32_t>(vertices.size());
    for (int k = 0; k < kSides; ++k) {
      const Eigen::Vector3f d = ring_dir(r, k);
      const Eigen::Vector3f normal = (cone * d + tip_radius * ring_tangent[r]).normalized();
      vertices.push_back({cone_base + tip_radius * d, normal, color});
    }
    const auto apex = static_cast<uint32_t>(vertices.size());
    for (int k = 0; k < kSides; ++k) {
      const Eigen::Vector3f d = ring_dir(r, k) + ring_dir(r, k + 1);
      const Eigen::Vector3f normal =
          (cone * d.normalized() + tip_radius * ring_tangent[r]).normalized();
      vertices.push_back({p[n - 1], normal, color});
    }
    for (uint32_t k = 0; k < kSides; ++k) {
      indices.insert(indices.end(), {base + k, base + (k + 1) % kSides, apex + k});
    }
  }
  // base cap
  {
    const Eigen::Vector3f normal = -ring_tangent[0];
    const float radius = radius_at(ring_center[0]);
    const auto center = static_cast<uint32_t>(vertices.size());
    vertices.push_back({ring_center[0], normal, color});
    for (int k = 0; k < kSides; ++k) {
      vertices.push_back({ring_center[0] + radius * ring_dir(0, k), normal, color});
    }
    for (uint32_t k = 0; k < kSides; ++k) {
      indices.insert(indices.end(), {center, center + 1 + (k + 1) % kSides, center + 1 + k});
    }
  }
}

/// Appends a box with corners lo, hi in the frame `pose` (its 8 corners transformed), flat
/// normals, one colour.
void append_box(const Eigen::Isometry3f& pose, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi,
                const Eigen::Vector3f& color, std::vector<Vertex>& vertices,
                std::vector<uint32_t>& indices) {
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      Eigen::Vector3f n = Eigen::Vector3f::Zero();
      n[axis] = side ? 1.0f : -1.0f;
      const auto base = static_cast<uint32_t>(vertices.size());
      for (int k = 0; k < 4; ++k) {
        Eigen::Vector3f c;
        c[axis] = side ? hi[axis] : lo[axis];
        c[u] = (k == 1 || k == 2) ? hi[u] : lo[u];
        c[v] = (k >= 2) ? hi[v] : lo[v];
        vertices.push_back({pose * c, (pose.linear() * n).normalized(), color});
      }
      // (u, v) counter-clockwise about +axis; flip on the negative side
      if (side) {
        indices.insert(indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
      } else {
        indices.insert(indices.end(), {base, base + 2, base + 1, base, base + 3, base + 2});
      }
    }
  }
}

/// The needle driver (robot end-effector) as simple geometry in the needle base frame (z along
/// the needle, origin at the base): a carriage block behind the base, a gripper clamping the
/// needle hub, and a rail the carriage rides on.
void build_driver(const Pose& base, std::vector<Vertex>& vertices, std::vector<uint32_t>& indices) {
  vertices.clear();
  indices.clear();
  const Eigen::Isometry3f pose = base.cast<float>();
  // light housing with an orange gripper, so the end-effector reads on the blue-grey backdrop
  const Eigen::Vector3f body(0.86f, 0.86f, 0.83f), grip(0.95f, 0.36f, 0.05f),
      rail(0.30f, 0.31f, 0.34f);
  // gripper around the hub: 14 x 14 x 12 mm, its front face 2 mm past the base
  append_box(pose, {-0.007f, -0.007f, -0.010f}, {0.007f, 0.007f, 0.002f}, grip, vertices, indices);
  // carriage: 36 x 24 x 30 mm behind the gripper
  append_box(pose, {-0.018f, -0.012f, -0.040f}, {0.018f, 0.012f, -0.010f}, body, vertices,
             indices);
  // rail beside the carriage along the axis, 110 mm of travel (seed 003's driver)
  append_box(pose, {0.018f, -0.006f, -0.090f}, {0.026f, 0.006f, 0.020f}, rail, vertices, indices);
}

/// A unit UV sphere (normals = positions), white.
void build_sphere(std::vector<Vertex>& vertices, std::vector<uint32_t>& indices) {
  constexpr int kStacks = 12;
  constexpr int kSlices = 20;
  const float pi = std::numbers::pi_v<float>;
  for (int i = 0; i <= kStacks; ++i) {
    const float theta = pi * static_cast<float>(i) / kStacks;
    for (int j = 0; j <= kSlices; ++j) {
      const float phi = 2.0f * pi * static_cast<float>(j) / kSlices;
      const Eigen::Vector3f d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                              std::cos(theta));
      vertices.push_back({d, d, Eigen::Vector3f::Ones()});
    }
  }
  for (uint32_t i = 0; i < kStacks; ++i) {
    for (uint32_t j = 0; j < kSlices; ++j) {
      const uint32_t a = i * (kSlices + 1) + j;
      const uint32_t b = a + kSlices + 1;
      indices.insert(indices.end(), {a, b, a + 1, a + 1, b, b + 1});
    }
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// [SECTION] Renderer

struct Renderer::Impl {
  GLuint lit = 0;
  GLuint background = 0;
  struct {
    GLint model = -1, view = -1, projection = -1, tint = -1, alpha = -1, specular = -1,
          back_dim = -1, clip = -1, unlit = -1;
  } u;
  GLint u_top = -1, u_bottom = -1;
  GLuint empty_vao = 0;  // the background triangle has no attributes, but core GL needs a VAO
  Mesh tissue, needle, sphere, cut, driver, paths;
  SectionCache cut_cache;            // the cut face's section, recomputed when it changes
  const Section* section = nullptr;  // the last cut face (null: none)
  Section no_section;
  bool cut_uploaded = false;         // r.cut holds cut_cache's section at cut_scale
  float cut_scale = 0.0f;

  // the tissue surface as uploaded: rebuilt when any of these changes
  struct {
    std::shared_ptr<const sim::SurfaceTopology> topology;
    std::vector<Eigen::Vector3f> nodes;
    std::vector<float> von_mises;
    TissueColoring coloring = TissueColoring::Layer;
    bool smooth = false;
    float von_mises_max = 0.0f;
    std::vector<Eigen::Vector3f> layer_colors;
    size_t budget = 0;
    bool valid = false;
  } uploaded;
  std::unique_ptr<SurfaceDecimator> decimator;  // when the surface is over its budget
  sim::Snapshot decimated;                      // its last output
  Adjacency decimated_adjacency;                // of decimator's triangles
  Renderer::SurfaceStats surface;

  // multisampled target, resolved through a single-sampled one (a multisample blit straight
  // into the default framebuffer requires identical formats, which a window may not have)
  GLuint msaa_fbo = 0, msaa_color = 0, msaa_depth = 0;
  GLuint resolve_fbo = 0, resolve_color = 0;
  int msaa_width = 0, msaa_height = 0, msaa_samples = 0;
  bool msaa_failed = false;

  // per-frame scratch, kept to avoid reallocating
  std::shared_ptr<const sim::SurfaceTopology> topology;  // the one `adjacency` was built for
  size_t topology_nodes = 0;
  Adjacency adjacency;
  std::vector<Eigen::Vector3f> face_normals;
  std::vector<Vertex> vertices;
  std::vector<uint32_t> indices;

  bool ensure_msaa(int width, int height, int samples);
  void destroy_msaa();
  void set_model(const Eigen::Matrix4f& m) const {
    gl::UniformMatrix4fv(u.model, 1, GL_FALSE, m.data());
  }
  void set_material(const Eigen::Vector3f& tint, float alpha, float specular) const {
    gl::Uniform3fv(u.tint, 1, tint.data());
    gl::Uniform1f(u.alpha, alpha);
    gl::Uniform1f(u.specular, specular);
  }
};

bool Renderer::Impl::ensure_msaa(int width, int height, int samples) {
  if (msaa_failed) return false;
  if (msaa_fbo != 0 && width == msaa_width && height == msaa_height && samples == msaa_samples) {
    return true;
  }
  destroy_msaa();
  GLint max_samples = 0;
  gl::GetIntegerv(GL_MAX_SAMPLES, &max_samples);
  const int n = std::min(samples, static_cast<int>(max_samples));
  if (n <= 1) {
    msaa_failed = true;
    return false;
  }
  gl::GenRenderbuffers(1, &msaa_color);
  gl::BindRenderbuffer(GL_RENDERBUFFER, msaa_color);
  gl::RenderbufferStorageMultisample(GL_RENDERBUFFER, n, GL_RGBA8, width, height);
  gl::GenRenderbuffers(1, &msaa_depth);
  gl::BindRenderbuffer(GL_RENDERBUFFER, msaa_depth);
  gl::RenderbufferStorageMultisample(GL_RENDERBUFFER, n, GL_DEPTH_COMPONENT24, width, height);
  gl::GenFramebuffers(1, &msaa_fbo);
  gl::BindFramebuffer(GL_FRAMEBUFFER, msaa_fbo);
  gl::FramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, msaa_color);
  gl::FramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, msaa_depth);
  bool ok = gl::CheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;

  gl::GenRenderbuffers(1, &resolve_color);
  gl::BindRenderbuffer(GL_RENDERBUFFER, resolve_color);
  gl::RenderbufferStorageMultisample(GL_RENDERBUFFER, 0, GL_RGBA8, width, height);
  gl::GenFramebuffers(1, &resolve_fbo);
  gl::BindFramebuffer(GL_FRAMEBUFFER, resolve_fbo);
  gl::FramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, resolve_color);
  ok = ok && gl::CheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
  gl::BindRenderbuffer(GL_RENDERBUFFER, 0);
  if (!ok) {
    destroy_msaa();
    msaa_failed = true;  // draw directly from now on
    return false;
  }
  msaa_width = width;
  msaa_height = height;
  msaa_samples = samples;
  return true;
}

void Renderer::Impl::destroy_msaa() {
  if (msaa_fbo != 0) gl::DeleteFramebuffers(1, &msaa_fbo);
  if (resolve_fbo != 0) gl::DeleteFramebuffers(1, &resolve_fbo);
  if (msaa_color != 0) gl::DeleteRenderbuffers(1, &msaa_color);
  if (msaa_depth != 0) gl::DeleteRenderbuffers(1, &msaa_depth);
  if (resolve_color != 0) gl::DeleteRenderbuffers(1, &resolve_color);
  msaa_fbo = resolve_fbo = msaa_color = msaa_depth = resolve_color = 0;
  msaa_width = msaa_height = msaa_samples = 0;
}

Renderer::Renderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

std::unique_ptr<Renderer> Renderer::create(std::string* error) {
  if (!gl_loaded()) {
    if (error) *error = "the GL functions are not loaded (call render::load_gl first)";
    return nullptr;
  }
  auto impl = std::make_unique<Impl>();
  impl->lit = link_program(kLitVertex, kLitFragment, error);
  if (impl->lit == 0) return nullptr;
  impl->background = link_program(kBackgroundVertex, kBackgroundFragment, error);
  if (impl->background == 0) {
    gl::DeleteProgram(impl->lit);
    return nullptr;
  }
  impl->u.model = gl::GetUniformLocation(impl->lit, "u_model");
  impl->u.view = gl::GetUniformLocation(impl->lit, "u_view");
  impl->u.projection = gl::GetUniformLocation(impl->lit, "u_projection");
  impl->u.tint = gl::GetUniformLocation(impl->lit, "u_tint");
  impl->u.alpha = gl::GetUniformLocation(impl->lit, "u_alpha");
  impl->u.specular = gl::GetUniformLocation(impl->lit, "u_specular");
  impl->u.back_dim = gl::GetUniformLocation(impl->lit, "u_back_dim");
  impl->u.clip = gl::GetUniformLocation(impl->lit, "u_clip");
  impl->u.unlit = gl::GetUniformLocation(impl->lit, "u_unlit");
  impl->u_top = gl::GetUniformLocation(impl->background, "u_top");
  impl->u_bottom = gl::GetUniformLocation(impl->background, "u_bottom");

  gl::GenVertexArrays(1, &impl->empty_vao);
  impl->tissue.create(false);
  impl->needle.create(true);
  impl->sphere.create(true);
  impl->cut.create(false);
  impl->driver.create(true);
  impl->paths.create(true);
  std::vector<Vertex> v;
  std::vector<uint32_t> i;
  build_sphere(v, i);
  impl->sphere.upload(v, &i, GL_STATIC_DRAW);
  return std::unique_ptr<Renderer>(new Renderer(std::move(impl)));
}

Renderer::~Renderer() {
  Impl& r = *impl_;
  r.destroy_msaa();
  r.tissue.destroy();
  r.needle.destroy();
  r.sphere.destroy();
  r.cut.destroy();
  r.driver.destroy();
  r.paths.destroy();
  if (r.empty_vao != 0) gl::DeleteVertexArrays(1, &r.empty_vao);
  if (r.lit != 0) gl::DeleteProgram(r.lit);
  if (r.background != 0) gl::DeleteProgram(r.background);
}

const Section& Renderer::last_section() const {
  return impl_->section ? *impl_->section : impl_->no_section;
}

const Renderer::SurfaceStats& Renderer::last_surface() const { return impl_->surface; }

void Renderer::draw(const sim::Snapshot& snapshot, const OrbitCamera& camera,
                    const std::vector<Marker>& markers, const DrawOptions& options, int width,
                    int height) {
  draw(snapshot, camera, markers, {}, options, width, height);
}

void Renderer::draw(const sim::Snapshot& snapshot, const OrbitCamera& camera,
                    const std::vector<Marker>& markers, const std::vector<PathOverlay>& paths,
                    const DrawOptions& options, int width, int height) {
  if (width <= 0 || height <= 0) return;
  Impl& r = *impl_;

  GLint target_fbo = 0;
  gl::GetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &target_fbo);
  const bool msaa = options.samples > 1 && r.ensure_msaa(width, height, options.samples);
  gl::BindFramebuffer(GL_FRAMEBUFFER, msaa ? r.msaa_fbo : static_cast<GLuint>(target_fbo));

  gl::Viewport(0, 0, width, height);
  gl::Disable(GL_SCISSOR_TEST);
  gl::Disable(GL_BLEND);
  gl::Disable(GL_CULL_FACE);
  gl::DepthMask(GL_TRUE);
  gl::ClearDepth(1.0);
  gl::ClearColor(options.background_bottom.x(), options.background_bottom.y(),
                 options.background_bottom.z(), 1.0f);
  gl::Clear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);

  // background gradient, behind everything
  gl::Disable(GL_DEPTH_TEST);
  gl::UseProgram(r.background);
  gl::Uniform3fv(r.u_top, 1, options.background_top.data());
  gl::Uniform3fv(r.u_bottom, 1, options.background_bottom.data());
  gl::BindVertexArray(r.empty_vao);
  gl::DrawArrays(GL_TRIANGLES, 0, 3);

  gl::Enable(GL_DEPTH_TEST);
  gl::DepthFunc(GL_LESS);
  gl::UseProgram(r.lit);
  const float aspect = static_cast<float>(width) / static_cast<float>(height);
  const Eigen::Matrix4f view = camera.view();
  const Eigen::Matrix4f projection = camera.projection(aspect);
  gl::UniformMatrix4fv(r.u.view, 1, GL_FALSE, view.data());
  gl::UniformMatrix4fv(r.u.projection, 1, GL_FALSE, projection.data());
  gl::Uniform1f(r.u.back_dim, 0.55f);
  gl::Uniform1f(r.u.unlit, 0.0f);
  r.set_model(Eigen::Matrix4f::Identity());

  // world size of one pixel at a point, for the minimum on-screen sizes
  const Eigen::Vector3f eye = camera.eye();
  const Eigen::Vector3f forward = (camera.target - eye).normalized();
  const float pixel_per_depth = 2.0f * std::tan(0.5f * camera.fov_y) / static_cast<float>(height);
  auto metres_per_pixel = [&](const Eigen::Vector3f& p) {
    return std::max((p - eye).dot(forward), 1e-6f) * pixel_per_depth;
  };

  // opaque first: needle, driver, paths and markers
  if (options.show_needle && snapshot.needle.size() >= 2) {
    const float radius = snapshot.needle_radius;
    const float min_half_pixels = 0.5f * options.needle_min_pixels;
    build_tube(
        snapshot.needle,
        [&](const Eigen::Vector3f& p) {
          return std::max(radius, min_half_pixels * metres_per_pixel(p));
        },
        Eigen::Vector3f(0.80f, 0.82f, 0.86f), r.vertices, r.indices);
    r.needle.upload(r.vertices, &r.indices, GL_STREAM_DRAW);
  }
  // the driver is left out when it stands in the line of sight to the target (it would fill
  // a view down the needle), as are markers right in front of the eye
  const float view_distance = (camera.target - eye).norm();
  bool driver = options.show_driver && options.show_needle && snapshot.needle.size() >= 2;
  if (driver) {
    const Eigen::Vector3f base = snapshot.needle_base.translation().cast<float>();
    const Eigen::Vector3f to_base = base - eye;
    const float along = to_base.dot(forward);
    const float off_axis = (to_base - along * forward).norm();
    constexpr float kDriverRadius = 0.05f;  // bounds the carriage and rail [m]
    if (to_base.norm() < 1.5f * kDriverRadius ||
        (along > 0.0f && along < view_distance && off_axis < kDriverRadius)) {
      driver = false;
    }
  }
  if (driver) {
    build_driver(snapshot.needle_base, r.vertices, r.indices);
    r.driver.upload(r.vertices, &r.indices, GL_STREAM_DRAW);
  }
  // paths: dashes become separate tubes, all in one buffer
  r.vertices.clear();
  r.indices.clear();
  std::vector<Eigen::Vector3f> piece;
  for (const PathOverlay& path : paths) {
    auto radius_at = [&](const Eigen::Vector3f& p) {
      return std::max(path.radius, 0.5f * path.min_pixels * metres_per_pixel(p));
    };
    if (path.points.size() < 2) continue;
    if (path.arrow) {
      // the head: a cone 2.5 times the shaft's width, 6 head radii long, its point at the end
      const Eigen::Vector3f tip = path.points.back();
      const Eigen::Vector3f back = tip - path.points[path.points.size() - 2];
      if (back.squaredNorm() > 1e-16f) {
        const float head = 2.5f * radius_at(tip);
        const Eigen::Vector3f base = tip - back.normalized() * (6.0f * head);
        const float length = (tip - base).norm();
        auto cone_at = [&](const Eigen::Vector3f& q) {
          return head * std::max(0.0f, 1.0f - (q - base).norm() / length);
        };
        build_tube({base, tip}, cone_at, path.color, r.vertices, r.indices, false, false);
      }
    }
    if (path.dash <= 0.0f) {
      build_tube(path.points, radius_at, path.color, r.vertices, r.indices, false, false);
      continue;
    }
    // walk the polyline, emitting every other dash-long piece
    float along = 0.0f;
    bool on = true;
    piece.assign(1, path.points[0]);
    for (size_t i = 1; i < path.points.size(); ++i) {
      Eigen::Vector3f a = path.points[i - 1];
      const Eigen::Vector3f b = path.points[i];
      float left = (b - a).norm();
      while (left > 0.0f) {
        const float step = std::min(left, path.dash - along);
        const Eigen::Vector3f c = a + (b - a).normalized() * step;
        if (on) piece.push_back(c);
        along += step;
        left -= step;
        a = c;
        if (along >= path.dash - 1e-7f) {
          if (on && piece.size() >= 2) {
            build_tube(piece, radius_at, path.color, r.vertices, r.indices, false, false);
          }
          on = !on;
          along = 0.0f;
          piece.assign(1, c);
        }
      }
    }
    if (on && piece.size() >= 2) {
      build_tube(piece, radius_at, path.color, r.vertices, r.indices, false, false);
    }
  }
  r.paths.upload(r.vertices, &r.indices, GL_STREAM_DRAW);

  auto draw_instruments = [&](float alpha) {
    if (options.show_needle && snapshot.needle.size() >= 2) {
      r.set_model(Eigen::Matrix4f::Identity());
      r.set_material(Eigen::Vector3f::Ones(), alpha, 0.7f);
      r.needle.draw();
    }
    if (driver) {
      r.set_model(Eigen::Matrix4f::Identity());
      r.set_material(Eigen::Vector3f::Ones(), alpha, 0.25f);
      r.driver.draw();
    }
    r.set_model(Eigen::Matrix4f::Identity());
    r.set_material(Eigen::Vector3f::Ones(), alpha, 0.2f);
    r.paths.draw();
    if (options.show_markers) {
      for (const Marker& m : markers) {
        if ((m.position - eye).dot(forward) < 0.2f * view_distance) continue;
        const float mpp = metres_per_pixel(m.position);
        const float radius =
            std::clamp(m.radius, 0.5f * options.marker_min_pixels * mpp,
                       0.5f * std::max(options.marker_max_pixels, options.marker_min_pixels) * mpp);
        Eigen::Matrix4f model = Eigen::Matrix4f::Identity();
        model.topLeftCorner<3, 3>() *= radius;
        model.block<3, 1>(0, 3) = m.position;
        r.set_model(model);
        r.set_material(m.color, alpha, 0.35f);
        r.sphere.draw();
      }
    }
    r.set_model(Eigen::Matrix4f::Identity());
  };
  draw_instruments(1.0f);

  // tissue last: the cut face (opaque, unlit colour map), then the clipped surface:
  // translucent back faces, then front faces over them (exact for a convex block)
  r.section = nullptr;
  r.surface = {};
  if (options.show_tissue && snapshot.topology && !snapshot.topology->triangles.empty()) {
    const std::optional<Plane> plane = cut_plane(snapshot, camera, options.cut);
    const bool clip = plane.has_value() && !snapshot.topology->tets.empty();
    const float stress_scale = options.von_mises_max > 0.0f ? 1.0f / options.von_mises_max : 0.0f;
    if (clip) {
      r.section = &r.cut_cache.cut(snapshot, *plane);
      if (r.cut_cache.recomputed() || !r.cut_uploaded || stress_scale != r.cut_scale) {
        r.vertices.clear();
        for (const SectionPolygon& poly : r.section->polygons) {
          for (int k = 1; k + 1 < poly.count; ++k) {
            for (int j : {0, k, k + 1}) {
              const SectionVertex& v = r.section->vertices[static_cast<size_t>(poly.first + j)];
              r.vertices.push_back({v.position, plane->normal, viridis(v.von_mises * stress_scale)});
            }
          }
        }
        r.cut.upload(r.vertices, nullptr, GL_STREAM_DRAW);
        r.cut_uploaded = true;
        r.cut_scale = stress_scale;
      }
      gl::Uniform1f(r.u.unlit, 1.0f);
      r.set_material(Eigen::Vector3f::Ones(), 1.0f, 0.0f);
      r.cut.draw();
      gl::Uniform1f(r.u.unlit, 0.0f);
      // keep the side away from the eye: dot(u_clip, p) = -distance(p)
      const Eigen::Vector4f c(-plane->normal.x(), -plane->normal.y(), -plane->normal.z(),
                              plane->normal.dot(plane->point));
      gl::Uniform4fv(r.u.clip, 1, c.data());
      gl::Enable(GL_CLIP_DISTANCE0);
    }
    // the surface: rebuilt (decimated over the budget) only when what it shows changed
    auto& up = r.uploaded;
    const bool stress_colours = options.coloring == TissueColoring::VonMises;
    const bool same_nodes = same_bytes(up.nodes, snapshot.nodes);
    const bool same_stress = !stress_colours || same_bytes(up.von_mises, snapshot.node_von_mises);
    const size_t budget = options.max_surface_triangles;
    const size_t triangles = snapshot.topology->triangles.size();
    const bool decimate = budget > 0 && triangles > budget;
    r.surface.triangles = triangles;
    r.surface.decimated = decimate;
    if (!(up.valid && up.topology == snapshot.topology && same_nodes && same_stress &&
          up.coloring == options.coloring && up.smooth == options.smooth_shading &&
          (!stress_colours || up.von_mises_max == options.von_mises_max) &&
          up.layer_colors == options.layer_colors && up.budget == budget)) {
      if (decimate) {
        const bool fresh = !r.decimator || !r.decimator->fits(snapshot, budget);
        if (fresh) r.decimator = std::make_unique<SurfaceDecimator>(snapshot, budget);
        r.decimator->apply(snapshot, r.decimated);
        if (fresh) {
          r.decimated_adjacency = build_adjacency(*r.decimated.topology, r.decimated.nodes.size());
        }
        build_tissue(r.decimated, r.decimated_adjacency, options, r.face_normals, r.vertices);
      } else {
        r.decimator.reset();
        if (r.topology != snapshot.topology || r.topology_nodes != snapshot.nodes.size()) {
          r.topology = snapshot.topology;
          r.topology_nodes = snapshot.nodes.size();
          r.adjacency = build_adjacency(*r.topology, r.topology_nodes);
        }
        build_tissue(snapshot, r.adjacency, options, r.face_normals, r.vertices);
      }
      r.tissue.upload(r.vertices, nullptr, GL_STREAM_DRAW);
      up.topology = snapshot.topology;
      up.nodes = snapshot.nodes;
      up.von_mises = stress_colours ? snapshot.node_von_mises : std::vector<float>{};
      up.coloring = options.coloring;
      up.smooth = options.smooth_shading;
      up.von_mises_max = options.von_mises_max;
      up.layer_colors = options.layer_colors;
      up.budget = budget;
      up.valid = true;
      r.surface.rebuilt = true;
    }
    r.surface.drawn = static_cast<size_t>(r.tissue.count) / 3;
    const float alpha = std::clamp(options.tissue_opacity, 0.0f, 1.0f);
    r.set_material(Eigen::Vector3f::Ones(), alpha, 0.12f);
    if (alpha >= 0.999f) {
      r.tissue.draw();
    } else {
      gl::Enable(GL_BLEND);
      gl::BlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
      gl::Enable(GL_CULL_FACE);
      gl::CullFace(GL_FRONT);
      r.tissue.draw();
      gl::CullFace(GL_BACK);
      r.tissue.draw();
      gl::Disable(GL_CULL_FACE);
      gl::Disable(GL_BLEND);
    }
    if (clip) gl::Disable(GL_CLIP_DISTANCE0);
    // x-ray pass: the parts of needle and markers hidden by the tissue, drawn faintly over it
    // (the depth test passes only where the tissue is nearer than they are)
    if (options.occluded_opacity > 0.0f) {
      gl::Enable(GL_BLEND);
      gl::BlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
      gl::DepthMask(GL_FALSE);
      gl::DepthFunc(GL_GREATER);
      gl::Enable(GL_CULL_FACE);  // closed meshes: else their own far halves pass the test
      gl::CullFace(GL_BACK);
      draw_instruments(std::min(options.occluded_opacity, 1.0f));
      gl::Disable(GL_CULL_FACE);
      gl::DepthFunc(GL_LESS);
      gl::DepthMask(GL_TRUE);
      gl::Disable(GL_BLEND);
    }
  }

  gl::BindVertexArray(0);
  gl::UseProgram(0);
  gl::Disable(GL_DEPTH_TEST);

  if (msaa) {
    // resolve the samples, then copy into the caller's framebuffer
    gl::BindFramebuffer(GL_READ_FRAMEBUFFER, r.msaa_fbo);
    gl::BindFramebuffer(GL_DRAW_FRAMEBUFFER, r.resolve_fbo);
    gl::BlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_COLOR_BUFFER_BIT, GL_NEAREST);
    gl::BindFramebuffer(GL_READ_FRAMEBUFFER, r.resolve_fbo);
    gl::BindFramebuffer(GL_DRAW_FRAMEBUFFER, static_cast<GLuint>(target_fbo));
    gl::BlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_COLOR_BUFFER_BIT, GL_NEAREST);
  }
  gl::BindFramebuffer(GL_FRAMEBUFFER, static_cast<GLuint>(target_fbo));
}

}  // namespace acus::render
