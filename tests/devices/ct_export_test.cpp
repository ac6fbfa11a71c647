#include "devices/ct_export.h"

#include <gdcmAttribute.h>
#include <gdcmImageReader.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace acus::devices {
namespace {

namespace fs = std::filesystem;

// A 7 x 5 x 4 volume whose values encode their voxel (so any axis mix-up shows).
CtVolume pattern() {
  CtVolume v;
  v.dims = Eigen::Vector3i(7, 5, 4);
  v.spacing = Eigen::Vector3d(0.46e-3, 0.5e-3, 0.75e-3);
  v.origin = Eigen::Vector3d(-12.5e-3, 3.25e-3, -40e-3);
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 7; ++i) v.hu.push_back(static_cast<int16_t>(1000 * k + 100 * j + i - 1500));
  v.hu[3] = -32768;
  v.hu[4] = 32767;
  return v;
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("acus_ct_export_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string slurp_header(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::string text, line;
  while (std::getline(in, line) && !line.empty()) text += line + "\n";
  return text;
}

TEST(CtExport, NrrdHeaderHasTheGeometryInMillimetresAndTheDataRoundTrips) {
  const fs::path file = temp_dir("nrrd") / "scan.nrrd";
  const CtVolume v = pattern();
  ASSERT_EQ(write_nrrd(v, file.string()), "");
  const std::string header = slurp_header(file);
  EXPECT_NE(header.find("type: int16\n"), std::string::npos);
  EXPECT_NE(header.find("sizes: 7 5 4\n"), std::string::npos);
  EXPECT_NE(header.find("space: left-posterior-superior\n"), std::string::npos);
  EXPECT_NE(header.find("space directions: (0.46000000000000002,0,0) (0,0.5,0) (0,0,0.75)\n"),
            std::string::npos)
      << header;
  EXPECT_NE(header.find("space origin: (-12.5,3.25,-40)\n"), std::string::npos) << header;
  EXPECT_NE(header.find("endian: little\n"), std::string::npos);
  // the file is the header plus 2 bytes per voxel, little-endian: voxel 1 holds -1499
  EXPECT_EQ(fs::file_size(file), header.size() + 1 + 2 * 140);
  std::ifstream in(file, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(header.size() + 1 + 2));
  unsigned char b[2];
  in.read(reinterpret_cast<char*>(b), 2);
  EXPECT_EQ(static_cast<int16_t>(b[0] | (b[1] << 8)), -1499);

  const CtVolumeLoad back = read_nrrd(file.string());
  ASSERT_TRUE(back.volume) << back.error;
  EXPECT_EQ(back.volume->dims, v.dims);
  EXPECT_TRUE(back.volume->spacing.isApprox(v.spacing, 1e-15));
  EXPECT_TRUE(back.volume->origin.isApprox(v.origin, 1e-15));
  EXPECT_EQ(back.volume->hu, v.hu);
}

TEST(CtExport, BadNrrdFilesGetMessagesNamingTheFileAndLine) {
  const fs::path dir = temp_dir("bad_nrrd");
  const CtVolume v = pattern();
  const fs::path good = dir / "good.nrrd";
  ASSERT_EQ(write_nrrd(v, good.string()), "");
  std::ifstream in(good, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto variant = [&](const std::string& from, const std::string& to) {
    std::string t = text;
    const size_t at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    t.replace(at, from.size(), to);
    const fs::path p = dir / "bad.nrrd";
    std::ofstream(p, std::ios::binary) << t;
    return read_nrrd(p.string());
  };
  const std::string bad = (dir / "bad.nrrd").string();
  CtVolumeLoad r = variant("(0,0.5,0)", "(0,0,0)");  // zero spacing, header line 7
  EXPECT_FALSE(r.volume);
  EXPECT_EQ(r.error.rfind(bad + ":7: ", 0), 0u) << r.error;
  EXPECT_NE(r.error.find("spacing must be positive"), std::string::npos) << r.error;
  r = variant("sizes: 7 5 4", "sizes: 7 5 40");  // more voxels than data
  EXPECT_FALSE(r.volume);
  EXPECT_NE(r.error.find("truncated"), std::string::npos) << r.error;
  r = variant("sizes: 7 5 4", "sizes: 7 -5 4");
  EXPECT_NE(r.error.find(bad + ":6: sizes must be"), std::string::npos) << r.error;
  r = variant("space origin: (-12.5,", "space origin: (nan,");
  EXPECT_NE(r.error.find("space origin must be"), std::string::npos) << r.error;
  r = variant("type: int16", "type: float");
  EXPECT_NE(r.error.find(bad + ":3: type must be int16"), std::string::npos) << r.error;
  r = variant("NRRD0004", "P5 image");
  EXPECT_NE(r.error.find("not a NRRD file"), std::string::npos) << r.error;
  r = read_nrrd((dir / "missing.nrrd").string());
  EXPECT_NE(r.error.find("cannot open"), std::string::npos);
}

TEST(CtExport, DicomSeriesReadsBackWithGdcmWithItsGeometryAndValues) {
  const fs::path dir = temp_dir("dicom");
  const CtVolume v = pattern();
  ASSERT_EQ(write_dicom_series(v, dir.string()), "");
  // four slices; the third read independently with GDCM's own reader
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.path().extension() == ".dcm";
  EXPECT_EQ(files, 4);
  gdcm::ImageReader reader;
  reader.SetFileName((dir / "IM0003.dcm").string().c_str());
  ASSERT_TRUE(reader.Read());
  const gdcm::Image& im = reader.GetImage();
  EXPECT_EQ(im.GetDimensions()[0], 7u);
  EXPECT_EQ(im.GetDimensions()[1], 5u);
  EXPECT_NEAR(im.GetSpacing(0), 0.46, 1e-9);
  EXPECT_NEAR(im.GetSpacing(1), 0.5, 1e-9);
  // image position of slice k = 2: the first voxel's centre, -40 + 2 * 0.75 mm
  EXPECT_NEAR(im.GetOrigin(0), -12.5, 1e-9);
  EXPECT_NEAR(im.GetOrigin(1), 3.25, 1e-9);
  EXPECT_NEAR(im.GetOrigin(2), -38.5, 1e-9);
  EXPECT_EQ(im.GetPixelFormat(), gdcm::PixelFormat::INT16);
  std::vector<char> buf(im.GetBufferLength());
  ASSERT_EQ(buf.size(), 70u);
  ASSERT_TRUE(im.GetBuffer(buf.data()));
  int16_t px = 0;
  std::memcpy(&px, buf.data() + 2 * (3 + 7 * 4), 2);  // voxel (3, 4, 2)
  EXPECT_EQ(px, 2000 + 400 + 3 - 1500);
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  gdcm::Attribute<0x0008, 0x0060> modality;
  modality.SetFromDataSet(ds);
  EXPECT_EQ(modality.GetValue(), "CT");
  gdcm::Attribute<0x0020, 0x0013> instance;
  instance.SetFromDataSet(ds);
  EXPECT_EQ(instance.GetValue(), 3);

  const CtVolumeLoad back = read_dicom_series(dir.string());
  ASSERT_TRUE(back.volume) << back.error;
  EXPECT_EQ(back.volume->dims, v.dims);
  EXPECT_TRUE(back.volume->spacing.isApprox(v.spacing, 1e-9));
  EXPECT_TRUE(back.volume->origin.isApprox(v.origin, 1e-9));
  EXPECT_EQ(back.volume->hu, v.hu);

  // a corrupt slice is named
  std::ofstream(dir / "IM0002.dcm", std::ios::binary | std::ios::trunc) << "not dicom";
  const CtVolumeLoad broken = read_dicom_series(dir.string());
  EXPECT_FALSE(broken.volume);
  EXPECT_NE(broken.error.find("IM0002.dcm"), std::string::npos) << broken.error;
}

TEST(CtExport, RefusesCorruptVolumes) {
  CtVolume v = pattern();
  v.spacing.x() = 0.0;
  EXPECT_NE(write_nrrd(v, (temp_dir("corrupt") / "x.nrrd").string()).find("spacing"),
            std::string::npos);
  v = pattern();
  v.hu.pop_back();
  EXPECT_NE(write_dicom_series(v, temp_dir("corrupt2").string()).find("values"), std::string::npos);
}

}  // namespace
}  // namespace acus::devices
