#include "render/section.h"

#include <algorithm>
#include <array>
#include <cassert>

namespace acus::render {

namespace {

// The point where the edge (a, b) with signed distances da, db of opposite signs meets the
// plane, with the stress interpolated at the same parameter.
SectionVertex edge_point(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float da, float db,
                         float sa, float sb) {
  const float w = da / (da - db);  // da and db differ in sign, so the divisor is not zero
  return {a + w * (b - a), sa + w * (sb - sa)};
}

// Appends the segment where the triangle (a, b, c) crosses the plane, if it does.
void trace_triangle(const std::array<int, 3>& tri, const std::vector<Eigen::Vector3f>& nodes,
                    const std::vector<float>& d, std::vector<SectionSegment>& out) {
  Eigen::Vector3f p[2];
  int n = 0;
  for (int k = 0; k < 3 && n < 2; ++k) {
    const int i = tri[static_cast<size_t>(k)];
    const int j = tri[static_cast<size_t>((k + 1) % 3)];
    const bool si = d[static_cast<size_t>(i)] >= 0.0f;
    const bool sj = d[static_cast<size_t>(j)] >= 0.0f;
    if (si == sj) continue;
    const float di = d[static_cast<size_t>(i)];
    const float dj = d[static_cast<size_t>(j)];
    const float w = di / (di - dj);
    p[n++] = nodes[static_cast<size_t>(i)] +
             w * (nodes[static_cast<size_t>(j)] - nodes[static_cast<size_t>(i)]);
  }
  if (n == 2) out.push_back({p[0], p[1]});
}

}  // namespace

void cut_section(const sim::Snapshot& s, const Plane& plane, Section& out) {
  out.vertices.clear();
  out.polygons.clear();
  out.interfaces.clear();
  out.outline.clear();
  out.max_von_mises = 0.0f;
  if (!s.topology || s.topology->tets.empty()) return;
  const sim::SurfaceTopology& topo = *s.topology;
  const size_t n = s.nodes.size();
  const bool stress = s.node_von_mises.size() == n;

  // signed distances of every node once (a node is shared by ~20 tetrahedra)
  thread_local std::vector<float> d;
  d.resize(n);
  for (size_t i = 0; i < n; ++i) d[i] = plane.distance(s.nodes[i]);
  auto vm = [&](int i) { return stress ? s.node_von_mises[static_cast<size_t>(i)] : 0.0f; };

  for (size_t e = 0; e < topo.tets.size(); ++e) {
    const std::array<int, 4>& t = topo.tets[e];
    int pos[4], neg[4];
    int np = 0, nn = 0;
    for (int k = 0; k < 4; ++k) {
      assert(t[static_cast<size_t>(k)] >= 0 && static_cast<size_t>(t[static_cast<size_t>(k)]) < n);
      if (d[static_cast<size_t>(t[static_cast<size_t>(k)])] >= 0.0f) {
        pos[np++] = t[static_cast<size_t>(k)];
      } else {
        neg[nn++] = t[static_cast<size_t>(k)];
      }
    }
    if (np == 0 || nn == 0) continue;
    auto point = [&](int a, int b) {
      return edge_point(s.nodes[static_cast<size_t>(a)], s.nodes[static_cast<size_t>(b)],
                        d[static_cast<size_t>(a)], d[static_cast<size_t>(b)], vm(a), vm(b));
    };
    SectionPolygon poly;
    poly.first = static_cast<int>(out.vertices.size());
    poly.layer = e < topo.tet_layer.size() ? topo.tet_layer[e] : 0;
    poly.tet = static_cast<int>(e);
    if (np == 1 || nn == 1) {
      // one node alone on its side: a triangle on the three edges leaving it
      const int lone = np == 1 ? pos[0] : neg[0];
      const int* others = np == 1 ? neg : pos;
      for (int k = 0; k < 3; ++k) out.vertices.push_back(point(lone, others[k]));
      poly.count = 3;
    } else {
      // two and two: the quadrilateral on the four crossing edges, in cyclic order
      out.vertices.push_back(point(pos[0], neg[0]));
      out.vertices.push_back(point(pos[0], neg[1]));
      out.vertices.push_back(point(pos[1], neg[1]));
      out.vertices.push_back(point(pos[1], neg[0]));
      poly.count = 4;
    }
    // counter-clockwise about the normal
    const Eigen::Vector3f& a = out.vertices[static_cast<size_t>(poly.first)].position;
    const Eigen::Vector3f& b = out.vertices[static_cast<size_t>(poly.first + 1)].position;
    const Eigen::Vector3f& c = out.vertices[static_cast<size_t>(poly.first + 2)].position;
    if ((b - a).cross(c - a).dot(plane.normal) < 0.0f) {
      std::reverse(out.vertices.begin() + poly.first,
                   out.vertices.begin() + poly.first + poly.count);
    }
    for (int k = 0; k < poly.count; ++k) {
      out.max_von_mises =
          std::max(out.max_von_mises, out.vertices[static_cast<size_t>(poly.first + k)].von_mises);
    }
    out.polygons.push_back(poly);
  }

  const size_t boundary = static_cast<size_t>(topo.boundary_triangles);
  for (size_t t = 0; t < topo.triangles.size(); ++t) {
    trace_triangle(topo.triangles[t], s.nodes, d, t < boundary ? out.outline : out.interfaces);
  }
}

double section_area(const Section& section) {
  double area = 0.0;
  for (const SectionPolygon& p : section.polygons) {
    const Eigen::Vector3f& o = section.vertices[static_cast<size_t>(p.first)].position;
    for (int k = 1; k + 1 < p.count; ++k) {
      const Eigen::Vector3f& b = section.vertices[static_cast<size_t>(p.first + k)].position;
      const Eigen::Vector3f& c = section.vertices[static_cast<size_t>(p.first + k + 1)].position;
      area += 0.5 * static_cast<double>((b - o).cross(c - o).norm());
    }
  }
  return area;
}

}  // namespace acus::render
