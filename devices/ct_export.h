#pragma once
// CT volumes to and from files (issue 8 item 1): NRRD (raw little-endian int16, geometry in
// mm, 3D Slicer opens it) and a DICOM series of CT Image Storage slices written and read with
// GDCM. Both write F_c coordinates as DICOM patient coordinates (LPS): the volume's axes are
// the patient x, y, z axes, the origin is the centre of the first voxel, in millimetres.

#include <string>

#include "devices/ct_scanner.h"

namespace acus::devices {

/// Result of reading a volume: the volume, or "file:line: what" / "file: what".
struct CtVolumeLoad {
  std::optional<CtVolume> volume;
  std::string error;
};

/// Writes `v` as a NRRD file (header + raw int16 little-endian data). Returns "" or the error.
std::string write_nrrd(const CtVolume& v, const std::string& path);

/// Reads a NRRD file as write_nrrd() writes it: 3-D, int16 (short), raw encoding, either
/// endianness, axis-aligned space directions in mm. Anything else is refused with a message
/// naming the file and the header line.
CtVolumeLoad read_nrrd(const std::string& path);

/// Writes `v` as a DICOM series into directory `dir` (created if needed): one CT Image Storage
/// file per z slice, IM0001.dcm ..., sharing study, series and frame-of-reference UIDs, int16
/// pixels with rescale slope 1 and intercept 0 (the stored value is the CT number in HU).
/// Returns "" or the error.
std::string write_dicom_series(const CtVolume& v, const std::string& dir,
                               const std::string& description = "Acus simulated CT");

/// Reads every .dcm file of `dir` with GDCM as one series: slices sorted by their position
/// along the slice normal, rescale applied; the slices must be axis-aligned, of one size, and
/// evenly spaced.
CtVolumeLoad read_dicom_series(const std::string& dir);

}  // namespace acus::devices
