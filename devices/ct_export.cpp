#include "devices/ct_export.h"

#include <gdcmAttribute.h>
#include <gdcmImageReader.h>
#include <gdcmImageWriter.h>
#include <gdcmUIDGenerator.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace acus::devices {

namespace fs = std::filesystem;

namespace {

constexpr double kMmPerM = 1e3;

std::string mm_text(double metres) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", metres * kMmPerM);
  return buf;
}

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return {};
  const size_t b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

// Parses "(a,b,c)" into three numbers; false when it is not that.
bool parse_triple(const std::string& s, Eigen::Vector3d& out) {
  double a = 0, b = 0, c = 0;
  char tail = 0;
  if (std::sscanf(s.c_str(), " (%lf ,%lf ,%lf ) %c", &a, &b, &c, &tail) != 3) return false;
  out = Eigen::Vector3d(a, b, c);
  return out.allFinite();
}

}  // namespace

std::string write_nrrd(const CtVolume& v, const std::string& path) {
  if (const std::string bad = check_volume(v); !bad.empty()) return "volume " + bad;
  std::ofstream out(path, std::ios::binary);
  if (!out) return "cannot create " + path;
  out << "NRRD0004\n"
      << "# Acus simulated CT: CT numbers in HU; the scanner frame F_c written as LPS, in mm\n"
      << "type: int16\n"
      << "dimension: 3\n"
      << "space: left-posterior-superior\n"
      << "sizes: " << v.dims.x() << " " << v.dims.y() << " " << v.dims.z() << "\n"
      << "space directions: (" << mm_text(v.spacing.x()) << ",0,0) (0," << mm_text(v.spacing.y())
      << ",0) (0,0," << mm_text(v.spacing.z()) << ")\n"
      << "kinds: domain domain domain\n"
      << "endian: little\n"
      << "encoding: raw\n"
      << "space units: \"mm\" \"mm\" \"mm\"\n"
      << "space origin: (" << mm_text(v.origin.x()) << "," << mm_text(v.origin.y()) << ","
      << mm_text(v.origin.z()) << ")\n\n";
  // little-endian regardless of the host
  std::vector<unsigned char> bytes(v.hu.size() * 2);
  for (size_t n = 0; n < v.hu.size(); ++n) {
    const auto u = static_cast<uint16_t>(v.hu[n]);
    bytes[2 * n] = static_cast<unsigned char>(u & 0xff);
    bytes[2 * n + 1] = static_cast<unsigned char>(u >> 8);
  }
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) return "cannot write " + path;
  return {};
}

CtVolumeLoad read_nrrd(const std::string& path) {
  CtVolumeLoad r;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    r.error = path + ": cannot open";
    return r;
  }
  auto fail = [&](int line, const std::string& what) {
    r.error = path + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " + what;
    return r;
  };
  std::string line;
  if (!std::getline(in, line) || line.rfind("NRRD000", 0) != 0) {
    return fail(1, "not a NRRD file (the first line must be NRRD0001 .. NRRD0005)");
  }
  std::map<std::string, std::pair<std::string, int>> fields;  // key -> (value, line)
  int number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) break;  // the data follows
    if (line[0] == '#') continue;
    size_t colon = line.find(": ");
    if (colon == std::string::npos) {
      if (line.find(":=") != std::string::npos) continue;  // key/value pairs: ignored
      return fail(number, "expected 'field: value', got '" + line + "'");
    }
    fields[trim(line.substr(0, colon))] = {trim(line.substr(colon + 2)), number};
  }
  auto field = [&](const std::string& k) -> const std::pair<std::string, int>* {
    const auto it = fields.find(k);
    return it == fields.end() ? nullptr : &it->second;
  };
  for (const char* k : {"type", "dimension", "sizes", "encoding"}) {
    if (!field(k)) return fail(number, std::string("missing field '") + k + "'");
  }
  const std::string type = field("type")->first;
  if (type != "int16" && type != "short" && type != "signed short" && type != "int16_t" &&
      type != "short int" && type != "signed short int") {
    return fail(field("type")->second, "type must be int16 (short), got '" + type + "'");
  }
  if (field("dimension")->first != "3") {
    return fail(field("dimension")->second, "dimension must be 3, got " + field("dimension")->first);
  }
  CtVolume v;
  {
    std::istringstream s(field("sizes")->first);
    long long a = 0, b = 0, c = 0;
    if (!(s >> a >> b >> c) || a <= 0 || b <= 0 || c <= 0 || a * b * c > 2'000'000'000LL) {
      return fail(field("sizes")->second,
                  "sizes must be three positive integers (at most 2e9 voxels), got '" +
                      field("sizes")->first + "'");
    }
    v.dims = Eigen::Vector3i(static_cast<int>(a), static_cast<int>(b), static_cast<int>(c));
  }
  if (field("encoding")->first != "raw") {
    return fail(field("encoding")->second, "encoding must be raw, got '" + field("encoding")->first + "'");
  }
  bool big = false;
  if (const auto* e = field("endian")) {
    if (e->first != "little" && e->first != "big") {
      return fail(e->second, "endian must be little or big, got '" + e->first + "'");
    }
    big = e->first == "big";
  }
  if (const auto* d = field("data file")) return fail(d->second, "detached data files are not supported");
  if (const auto* d = field("space directions")) {
    std::istringstream s(d->first);
    std::string part;
    for (int axis = 0; axis < 3; ++axis) {
      Eigen::Vector3d dir;
      if (!(s >> part) || !parse_triple(part, dir)) {
        return fail(d->second, "space directions must be three vectors (a,b,c), got '" + d->first + "'");
      }
      for (int o = 0; o < 3; ++o) {
        if (o != axis && dir[o] != 0.0) {
          return fail(d->second, "space directions must be axis-aligned (only diagonal entries)");
        }
      }
      if (!(dir[axis] > 0.0)) {
        return fail(d->second, "spacing must be positive, got " + std::to_string(dir[axis]) +
                                   " mm on axis " + std::to_string(axis));
      }
      v.spacing[axis] = dir[axis] / kMmPerM;
    }
  } else if (const auto* sp = field("spacings")) {
    std::istringstream s(sp->first);
    for (int axis = 0; axis < 3; ++axis) {
      double x = 0;
      if (!(s >> x) || !(x > 0.0) || !std::isfinite(x)) {
        return fail(sp->second, "spacings must be three positive numbers, got '" + sp->first + "'");
      }
      v.spacing[axis] = x / kMmPerM;
    }
  } else {
    return fail(number, "missing field 'space directions' (the voxel size)");
  }
  if (const auto* o = field("space origin")) {
    Eigen::Vector3d origin;
    if (!parse_triple(o->first, origin)) {
      return fail(o->second, "space origin must be (x,y,z) in mm, got '" + o->first + "'");
    }
    v.origin = origin / kMmPerM;
  }
  const size_t count = static_cast<size_t>(v.dims.x()) * v.dims.y() * v.dims.z();
  std::vector<unsigned char> bytes(count * 2);
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (static_cast<size_t>(in.gcount()) != bytes.size()) {
    return fail(0, "data is truncated: " + std::to_string(in.gcount()) + " bytes for " +
                       std::to_string(count) + " int16 voxels");
  }
  v.hu.resize(count);
  for (size_t n = 0; n < count; ++n) {
    const unsigned lo = bytes[2 * n + (big ? 1 : 0)], hi = bytes[2 * n + (big ? 0 : 1)];
    v.hu[n] = static_cast<int16_t>(static_cast<uint16_t>(lo | (hi << 8)));
  }
  r.volume = std::move(v);
  return r;
}

std::string write_dicom_series(const CtVolume& v, const std::string& dir,
                               const std::string& description) {
  if (const std::string bad = check_volume(v); !bad.empty()) return "volume " + bad;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir, ec)) return "cannot create directory " + dir;
  gdcm::UIDGenerator uids;
  const std::string study = uids.Generate();
  const std::string series = uids.Generate();
  const std::string frame = uids.Generate();
  const size_t slice = static_cast<size_t>(v.dims.x()) * v.dims.y();
  for (int k = 0; k < v.dims.z(); ++k) {
    gdcm::ImageWriter w;
    gdcm::Image& im = w.GetImage();
    im.SetNumberOfDimensions(2);
    im.SetDimension(0, static_cast<unsigned>(v.dims.x()));
    im.SetDimension(1, static_cast<unsigned>(v.dims.y()));
    im.SetPixelFormat(gdcm::PixelFormat::INT16);
    im.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
    for (unsigned d = 0; d < 3; ++d) im.SetSpacing(d, v.spacing[d] * kMmPerM);
    const Eigen::Vector3d origin = v.centre(0, 0, k) * kMmPerM;
    for (unsigned d = 0; d < 3; ++d) im.SetOrigin(d, origin[d]);
    const double cosines[6] = {1, 0, 0, 0, 1, 0};
    im.SetDirectionCosines(cosines);
    im.SetIntercept(0.0);
    im.SetSlope(1.0);
    std::vector<char> buf(slice * 2);
    for (size_t n = 0; n < slice; ++n) {
      const auto u = static_cast<uint16_t>(v.hu[k * slice + n]);
      buf[2 * n] = static_cast<char>(u & 0xff);
      buf[2 * n + 1] = static_cast<char>(u >> 8);
    }
    gdcm::DataElement pixels(gdcm::Tag(0x7fe0, 0x0010));
    pixels.SetByteValue(buf.data(), static_cast<uint32_t>(buf.size()));
    im.SetDataElement(pixels);

    gdcm::DataSet& ds = w.GetFile().GetDataSet();
    auto put = [&ds](uint16_t group, uint16_t element, const std::string& value) {
      gdcm::DataElement de(gdcm::Tag(group, element));
      std::string s = value;
      if (s.size() % 2) s.push_back(' ');  // DICOM values have even length
      de.SetByteValue(s.data(), static_cast<uint32_t>(s.size()));
      ds.Replace(de);
    };
    auto put_uid = [&ds](uint16_t group, uint16_t element, const std::string& value) {
      gdcm::DataElement de(gdcm::Tag(group, element));
      std::string s = value;
      if (s.size() % 2) s.push_back('\0');  // UIDs are padded with NUL
      de.SetByteValue(s.data(), static_cast<uint32_t>(s.size()));
      de.SetVR(gdcm::VR::UI);
      ds.Replace(de);
    };
    put_uid(0x0008, 0x0016, "1.2.840.10008.5.1.4.1.1.2");  // SOP class: CT Image Storage
    put_uid(0x0008, 0x0018, uids.Generate());              // SOP instance
    put(0x0008, 0x0008, "DERIVED\\SECONDARY\\AXIAL");      // image type: simulated
    put(0x0008, 0x0060, "CT");                             // modality
    put(0x0028, 0x0004, "MONOCHROME2");                    // photometric interpretation
    put(0x0008, 0x0070, "Acus");                           // manufacturer
    put(0x0008, 0x103e, description);                      // series description
    put(0x0010, 0x0010, "Acus^Phantom");                   // patient name
    put(0x0010, 0x0020, "ACUS");                           // patient ID
    put(0x0018, 0x0050, mm_text(v.spacing.z()));           // slice thickness [mm]
    put_uid(0x0020, 0x000d, study);
    put_uid(0x0020, 0x000e, series);
    put_uid(0x0020, 0x0052, frame);                        // frame of reference
    put(0x0020, 0x0011, "1");                              // series number
    put(0x0020, 0x0013, std::to_string(k + 1));            // instance number
    put(0x0020, 0x1041, mm_text(v.centre(0, 0, k).z()));   // slice location [mm]

    char name[32];
    std::snprintf(name, sizeof name, "IM%04d.dcm", k + 1);
    const std::string file = (fs::path(dir) / name).string();
    w.SetFileName(file.c_str());
    if (!w.Write()) return "GDCM could not write " + file;
  }
  return {};
}

CtVolumeLoad read_dicom_series(const std::string& dir) {
  CtVolumeLoad r;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    r.error = dir + ": not a directory";
    return r;
  }
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_regular_file() && e.path().extension() == ".dcm") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    r.error = dir + ": no .dcm files";
    return r;
  }
  struct Slice {
    double z = 0.0;  // position along the normal [mm]
    Eigen::Vector3d origin;
    std::vector<int16_t> hu;
    std::string file;
  };
  std::vector<Slice> slices;
  unsigned nx = 0, ny = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  for (const std::string& file : files) {
    gdcm::ImageReader reader;
    reader.SetFileName(file.c_str());
    if (!reader.Read()) {
      r.error = file + ": GDCM cannot read it as a DICOM image";
      return r;
    }
    const gdcm::Image& im = reader.GetImage();
    const unsigned* d = im.GetDimensions();
    if (im.GetPixelFormat() != gdcm::PixelFormat::INT16 &&
        im.GetPixelFormat() != gdcm::PixelFormat::UINT16) {
      r.error = file + ": pixels must be 16-bit integers";
      return r;
    }
    const double* dc = im.GetDirectionCosines();
    if (std::abs(dc[0] - 1) > 1e-6 || std::abs(dc[4] - 1) > 1e-6 || std::abs(dc[1]) > 1e-6 ||
        std::abs(dc[2]) > 1e-6 || std::abs(dc[3]) > 1e-6 || std::abs(dc[5]) > 1e-6) {
      r.error = file + ": only axis-aligned slices (orientation 1\\0\\0\\0\\1\\0) are read";
      return r;
    }
    if (slices.empty()) {
      nx = d[0];
      ny = d[1];
      pixel = Eigen::Vector2d(im.GetSpacing(0), im.GetSpacing(1));
    } else if (d[0] != nx || d[1] != ny) {
      r.error = file + ": slice size differs from the series' first slice";
      return r;
    }
    Slice s;
    s.file = file;
    s.origin = Eigen::Vector3d(im.GetOrigin(0), im.GetOrigin(1), im.GetOrigin(2));
    s.z = s.origin.z();
    std::vector<char> buf(im.GetBufferLength());
    if (buf.size() != static_cast<size_t>(nx) * ny * 2 || !im.GetBuffer(buf.data())) {
      r.error = file + ": pixel data is missing or of the wrong length";
      return r;
    }
    s.hu.resize(static_cast<size_t>(nx) * ny);
    const bool is_signed = im.GetPixelFormat() == gdcm::PixelFormat::INT16;
    for (size_t n = 0; n < s.hu.size(); ++n) {
      uint16_t raw = 0;
      std::memcpy(&raw, buf.data() + 2 * n, 2);  // GDCM hands pixels in host order
      const double stored = is_signed ? static_cast<int16_t>(raw) : raw;
      const double value = stored * im.GetSlope() + im.GetIntercept();
      s.hu[n] = static_cast<int16_t>(std::clamp(std::lround(value), -32768L, 32767L));
    }
    slices.push_back(std::move(s));
  }
  std::sort(slices.begin(), slices.end(), [](const Slice& a, const Slice& b) { return a.z < b.z; });
  CtVolume v;
  v.dims = Eigen::Vector3i(static_cast<int>(nx), static_cast<int>(ny), static_cast<int>(slices.size()));
  const double dz = slices.size() > 1 ? slices[1].z - slices[0].z : 1.0;
  for (size_t k = 1; k < slices.size(); ++k) {
    if (std::abs(slices[k].z - slices[k - 1].z - dz) > 1e-3 * std::abs(dz) || !(dz > 0.0)) {
      r.error = slices[k].file + ": slices are not evenly spaced (or two share a position)";
      return r;
    }
  }
  v.spacing = Eigen::Vector3d(pixel.x(), pixel.y(), dz) / kMmPerM;
  v.origin = slices.front().origin / kMmPerM;
  v.hu.reserve(static_cast<size_t>(nx) * ny * slices.size());
  for (const Slice& s : slices) v.hu.insert(v.hu.end(), s.hu.begin(), s.hu.end());
  if (const std::string bad = check_volume(v); !bad.empty()) {
    r.error = dir + ": volume " + bad;
    return r;
  }
  r.volume = std::move(v);
  return r;
}

}  // namespace acus::devices
