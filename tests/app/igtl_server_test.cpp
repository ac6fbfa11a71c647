// The OpenIGTLink server (issue 8 item 6), driven with the OpenIGTLink library's own client
// classes on loopback with an ephemeral port: the state it streams (against the world-to-RAS
// map worked by hand), several clients, a client that never reads, malformed messages of each
// kind (only that client is closed), and a TRANSFORM that moves the target.

#include "app/igtl_server.h"

#include <gtest/gtest.h>
#include <igtlClientSocket.h>
#include <igtlImageMessage.h>
#include <igtlMessageHeader.h>
#include <igtlStatusMessage.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_util.h>
#include <arpa/inet.h>
#include <sys/socket.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <thread>

#include "app/igtl_receiver.h"
#include "app/igtl_session.h"
#include "app/scenario.h"
#include "app/session.h"
#include "app/sim_runner.h"
#include "devices/ultrasound.h"
#include "guidance/ct_segmentation.h"
#include "sim/core/units.h"

namespace acus::app {
namespace {

using namespace std::chrono_literals;

// waits (bounded: a failing test ends instead of hanging) until `pred` holds
template <typename Pred>
bool eventually(Pred pred) {
  for (int i = 0; i < 4000; ++i) {
    if (pred()) return true;
    std::this_thread::sleep_for(2ms);
  }
  return false;
}

std::unique_ptr<IgtlServer> start_server(IgtlServerOptions o = {}) {
  o.port = 0;  // ephemeral
  o.log_to_stderr = false;
  std::string error;
  auto s = IgtlServer::start(o, &error);
  EXPECT_TRUE(s) << error;
  return s;
}

// A client made of the library's classes.
class Client : public igtl::ClientSocket {
 public:
  typedef Client Self;
  typedef igtl::ClientSocket Superclass;
  typedef igtl::SmartPointer<Self> Pointer;
  typedef igtl::SmartPointer<const Self> ConstPointer;
  igtlTypeMacro(Client, igtl::ClientSocket);
  igtlNewMacro(Client);
  int fd() { return GetSocketDescriptor(); }
};

struct Received {
  std::string type, device;
  igtl::Matrix4x4 matrix;
  std::string text;
  int code = -1;
  int dims[3] = {0, 0, 0};
  float spacing[3] = {0, 0, 0};
  int scalar_type = -1;
  std::vector<int16_t> voxels;
  std::vector<uint8_t> gray;  // uint8 images
};

// The name the server gives a client: its address and port as the server sees them.
std::string name_of(Client* c) {
  sockaddr_in a{};
  socklen_t len = sizeof a;
  getsockname(c->fd(), reinterpret_cast<sockaddr*>(&a), &len);
  return "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
}

IgtlClientStats stats_of(const IgtlServer& s, const std::string& name) {
  for (const IgtlClientStats& c : s.clients()) {
    if (c.name == name) return c;
  }
  return {};
}

Client::Pointer connect(int port) {
  Client::Pointer c = Client::New();
  EXPECT_EQ(c->ConnectToServer("127.0.0.1", port), 0);
  c->SetReceiveTimeout(5000);
  return c;
}

// Reads one message (false at a timeout or a closed socket).
bool receive(Client* c, Received* out) {
  igtl::MessageHeader::Pointer h = igtl::MessageHeader::New();
  h->InitPack();
  if (c->Receive(h->GetPackPointer(), h->GetPackSize()) != h->GetPackSize()) return false;
  h->Unpack();
  out->type = h->GetDeviceType();
  out->device = h->GetDeviceName();
  auto body = [&](igtl::MessageBase* m) {
    m->SetMessageHeader(h);
    m->AllocatePack();
    if (m->GetPackBodySize() > 0 &&
        c->Receive(m->GetPackBodyPointer(), m->GetPackBodySize()) != m->GetPackBodySize()) {
      return false;
    }
    return (m->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) != 0;
  };
  if (out->type == "TRANSFORM") {
    igtl::TransformMessage::Pointer m = igtl::TransformMessage::New();
    if (!body(m.GetPointer())) return false;
    m->GetMatrix(out->matrix);
  } else if (out->type == "STATUS") {
    igtl::StatusMessage::Pointer m = igtl::StatusMessage::New();
    if (!body(m.GetPointer())) return false;
    out->code = m->GetCode();
    out->text = m->GetStatusString();
  } else if (out->type == "STRING") {
    igtl::StringMessage::Pointer m = igtl::StringMessage::New();
    if (!body(m.GetPointer())) return false;
    out->text = m->GetString();
  } else if (out->type == "IMAGE") {
    igtl::ImageMessage::Pointer m = igtl::ImageMessage::New();
    if (!body(m.GetPointer())) return false;
    m->GetDimensions(out->dims);
    m->GetSpacing(out->spacing);
    m->GetMatrix(out->matrix);
    out->scalar_type = m->GetScalarType();
    const size_t n = static_cast<size_t>(out->dims[0]) * out->dims[1] * out->dims[2];
    if (out->scalar_type == igtl::ImageMessage::TYPE_UINT8) {
      const auto* p = static_cast<const uint8_t*>(m->GetScalarPointer());
      out->gray.assign(p, p + n);
    } else {
      const auto* p = static_cast<const int16_t*>(m->GetScalarPointer());
      out->voxels.assign(p, p + n);
    }
  } else {
    return false;
  }
  return true;
}

// Reads until a TRANSFORM named `device` whose (r, c) element satisfies `pred`.
template <typename Pred>
bool receive_transform(Client* c, const std::string& device, Pred pred, Received* out) {
  for (int i = 0; i < 100000; ++i) {
    if (!receive(c, out)) return false;
    if (out->type == "TRANSFORM" && out->device == device && pred(*out)) return true;
  }
  return false;
}

IgtlFrame tip_frame(double x_mm) {
  IgtlFrame f;
  IgtlTransform t{"NeedleTip", Eigen::Matrix4d::Identity()};
  t.matrix(0, 3) = x_mm;
  f.transforms.push_back(t);
  return f;
}

std::unique_ptr<Session> small_session(const std::string& extra = "") {
  const ScenarioLoad load = parse_scenario(R"([scenario]
name = "igtl"
[phantom]
size_mm = [20, 20, 20]
[phantom.generator]
element_size_mm = 5
refined_size_mm = 5
depth_size_mm = 5
[[phantom.layers]]
name = "gel"
thickness_mm = 20
young_modulus_kpa = 25
[[targets]]
name = "T"
position_mm = [1, 2, 12]
)" + extra, "igtl.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  std::string error;
  auto s = Session::create(*load.scenario, &error);
  EXPECT_TRUE(s) << error;
  return s;
}

// ---- bytes of messages, made with the library, then spoiled ----

std::vector<uint8_t> bytes_of(igtl::MessageBase* m) {
  m->Pack();
  const auto* p = static_cast<const uint8_t*>(m->GetPackPointer());
  return {p, p + m->GetPackSize()};
}

std::vector<uint8_t> transform_bytes(const std::string& device, float x, float y, float z) {
  igtl::TransformMessage::Pointer m = igtl::TransformMessage::New();
  m->SetDeviceName(device.c_str());
  igtl::Matrix4x4 mat;
  igtl::IdentityMatrix(mat);
  mat[0][3] = x;
  mat[1][3] = y;
  mat[2][3] = z;
  m->SetMatrix(mat);
  return bytes_of(m.GetPointer());
}

void put_be(uint8_t* p, int n, uint64_t v) {
  for (int i = n - 1; i >= 0; --i, v >>= 8) p[i] = static_cast<uint8_t>(v & 0xff);
}

// Re-seals a message whose body was edited: the CRC-64 of the body into the header.
void reseal(std::vector<uint8_t>* b) {
  put_be(b->data() + 50, 8, crc64(b->data() + 58, b->size() - 58, 0));
}

std::vector<uint8_t> nan_transform() {
  std::vector<uint8_t> b = transform_bytes("Target", 1, 2, 3);
  // element 10 of the body is the y translation (12 big-endian floats, column by column)
  const float nan = std::numeric_limits<float>::quiet_NaN();
  uint32_t bits;
  std::memcpy(&bits, &nan, 4);
  put_be(b.data() + 58 + 4 * 10, 4, bits);
  reseal(&b);
  return b;
}

std::vector<uint8_t> string_bytes(const std::string& text) {
  igtl::StringMessage::Pointer m = igtl::StringMessage::New();
  m->SetDeviceName("Note");
  m->SetString(text.c_str());
  return bytes_of(m.GetPointer());
}

// ---- receiver, byte by byte ----

std::string feed_error(const std::vector<uint8_t>& b) {
  IgtlReceiver r;
  std::vector<IgtlIncoming> out;
  return r.feed(b.data(), b.size(), &out) ? "" : r.error();
}

TEST(IgtlReceiver, AcceptsTheLibrarysMessagesSplitAnywhere) {
  std::vector<uint8_t> b = transform_bytes("Target", 10.5f, -3.0f, 42.0f);
  const std::vector<uint8_t> s = string_bytes("hello");
  b.insert(b.end(), s.begin(), s.end());
  for (size_t cut : {size_t{1}, size_t{57}, size_t{58}, size_t{80}, b.size() - 1}) {
    IgtlReceiver r;
    std::vector<IgtlIncoming> out;
    ASSERT_TRUE(r.feed(b.data(), cut, &out)) << r.error();
    ASSERT_TRUE(r.feed(b.data() + cut, b.size() - cut, &out)) << r.error();
    ASSERT_EQ(out.size(), 2u);
    EXPECT_EQ(out[0].kind, IgtlIncoming::Kind::Transform);
    EXPECT_EQ(out[0].device, "Target");
    EXPECT_DOUBLE_EQ(out[0].matrix(0, 3), 10.5);
    EXPECT_DOUBLE_EQ(out[0].matrix(1, 3), -3.0);
    EXPECT_DOUBLE_EQ(out[0].matrix(2, 3), 42.0);
    EXPECT_EQ(out[1].kind, IgtlIncoming::Kind::String);
    EXPECT_EQ(out[1].text, "hello");
    EXPECT_FALSE(r.mid_message());
  }
}

TEST(IgtlReceiver, AcceptsAVersion2TransformWithMetadata) {
  // header version 2: extended header (12 bytes), content, metadata header and metadata
  const std::vector<uint8_t> v1 = transform_bytes("Target", 7, 8, 9);
  std::vector<uint8_t> b(v1.begin(), v1.begin() + 58);
  const uint8_t ext[12] = {0, 12, 0, 2, 0, 0, 0, 3, 0, 0, 0, 1};  // sizes 12, 2, 3; id 1
  b.insert(b.end(), ext, ext + 12);
  b.insert(b.end(), v1.begin() + 58, v1.end());
  const uint8_t meta[5] = {0, 0, 'a', 'b', 'c'};
  b.insert(b.end(), meta, meta + 5);
  put_be(b.data(), 2, 2);
  put_be(b.data() + 42, 8, b.size() - 58);
  reseal(&b);
  IgtlReceiver r;
  std::vector<IgtlIncoming> out;
  ASSERT_TRUE(r.feed(b.data(), b.size(), &out)) << r.error();
  ASSERT_EQ(out.size(), 1u);
  EXPECT_DOUBLE_EQ(out[0].matrix(1, 3), 8.0);
}

TEST(IgtlReceiver, NamesTheFieldOfEachDefect) {
  std::vector<uint8_t> b = transform_bytes("Target", 1, 2, 3);
  std::vector<uint8_t> bad = b;
  put_be(bad.data(), 2, 7);
  EXPECT_EQ(feed_error(bad), "header version: 7 (expected 1 or 2)");
  bad = b;
  std::memcpy(bad.data() + 2, "BOGUS\0\0\0\0\0\0\0", 12);
  EXPECT_EQ(feed_error(bad), "header type: unknown message type 'BOGUS'");
  bad = b;
  put_be(bad.data() + 42, 8, uint64_t{1} << 40);
  EXPECT_NE(feed_error(bad).find("header body_size: 1099511627776 bytes for TRANSFORM"), std::string::npos);
  bad = b;
  bad[60] ^= 0x01;  // a body bit, CRC not updated
  EXPECT_EQ(feed_error(bad), "CRC-64 of the TRANSFORM body does not match the header");
  EXPECT_EQ(feed_error(nan_transform()), "TRANSFORM 'Target' matrix[1][3]: NaN");
  bad = b;
  bad[20] = 0x07;  // in the device name
  EXPECT_EQ(feed_error(bad), "header device_name: non-printable byte 0x07");
  bad = string_bytes("abc");
  put_be(bad.data() + 58 + 2, 2, 60000);  // the STRING's length field lies
  reseal(&bad);
  EXPECT_EQ(feed_error(bad), "STRING length: 60000 bytes, the body holds 3");
  // truncated: the stream ends inside the body
  IgtlReceiver r;
  std::vector<IgtlIncoming> out;
  ASSERT_TRUE(r.feed(b.data(), b.size() - 10, &out));
  EXPECT_TRUE(r.mid_message());
  EXPECT_EQ(r.describe_partial(), "truncated body of TRANSFORM 'Target' (38 of 48 bytes)");
}

// ---- the server on loopback ----

TEST(IgtlServer, StreamsTheSessionsTipBaseAndTargetInRasMillimetres) {
  auto session = small_session();
  session->run_until(0.05);
  auto server = start_server();
  ASSERT_TRUE(server);
  Client::Pointer c = connect(server->port());
  ASSERT_TRUE(eventually([&] { return !server->clients().empty(); }));
  IgtlPublisher pub;
  server->publish(pub.frame(session->scenario(), session->snapshot(), session->status()));
  std::map<std::string, Received> got;
  Received m;
  while (got.size() < 3 && receive(c.GetPointer(), &m)) {
    if (m.type == "TRANSFORM" && m.device.rfind("Needle", 0) == 0) got[m.device] = m;
    if (m.type == "TRANSFORM" && m.device == "Target") got[m.device] = m;
  }
  ASSERT_EQ(got.size(), 3u);
  // identity CT frame: RAS = 1000 * (-x, -y, z) (F_c as LPS), by hand
  auto expect_ras = [](const Received& r, const Eigen::Vector3d& world_m) {
    EXPECT_NEAR(r.matrix[0][3], -1000.0 * world_m.x(), 1e-3) << r.device;
    EXPECT_NEAR(r.matrix[1][3], -1000.0 * world_m.y(), 1e-3) << r.device;
    EXPECT_NEAR(r.matrix[2][3], 1000.0 * world_m.z(), 1e-3) << r.device;
  };
  expect_ras(got["NeedleTip"], session->snapshot().needle_tip);
  expect_ras(got["NeedleBase"], session->snapshot().needle_base.translation());
  expect_ras(got["Target"], Eigen::Vector3d(1e-3, 2e-3, 12e-3));
  // the base's axis: world z stays S; its rotation is a proper one
  const igtl::Matrix4x4& b = got["NeedleBase"].matrix;
  const Eigen::Vector3d z = session->snapshot().needle_base.linear().col(2);
  EXPECT_NEAR(b[0][2], -z.x(), 1e-6);
  EXPECT_NEAR(b[1][2], -z.y(), 1e-6);
  EXPECT_NEAR(b[2][2], z.z(), 1e-6);
}

TEST(IgtlServer, ServesTwoClientsAtOnce) {
  IgtlServerOptions o;
  o.max_rate_hz = 0.0;
  auto server = start_server(o);
  ASSERT_TRUE(server);
  Client::Pointer a = connect(server->port()), b = connect(server->port());
  ASSERT_TRUE(eventually([&] { return server->clients().size() == 2; }));
  server->publish(tip_frame(12.5));
  for (Client* c : {a.GetPointer(), b.GetPointer()}) {
    Received m;
    ASSERT_TRUE(receive_transform(c, "NeedleTip", [](const Received& r) { return r.matrix[0][3] == 12.5f; }, &m));
  }
}

TEST(IgtlServer, AClientThatNeverReadsLosesFramesAndStallsNobody) {
  IgtlServerOptions o;
  o.max_rate_hz = 0.0;
  o.queue_frames = 4;
  o.send_buffer_bytes = 4096;
  auto server = start_server(o);
  ASSERT_TRUE(server);
  Client::Pointer idle = connect(server->port());
  const int small = 4096;
  setsockopt(idle->fd(), SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  Client::Pointer reader = connect(server->port());
  ASSERT_TRUE(eventually([&] { return server->clients().size() == 2; }));
  // the reader keeps reading on its own thread
  std::atomic<float> newest{-1.0f};
  std::atomic<bool> done{false};
  std::thread t([&] {
    Received m;
    while (!done && receive(reader.GetPointer(), &m)) {
      if (m.type == "TRANSFORM") newest = m.matrix[0][3];
    }
  });
  // publish, one frame at a time, until the idle client's queue has overflowed
  int64_t dropped = 0;
  int k = 0;
  for (; k < 20000 && dropped == 0; ++k) {
    const int64_t before = server->frames_packed();
    server->publish(tip_frame(k));
    ASSERT_TRUE(eventually([&] { return server->frames_packed() > before; }));
    for (const IgtlClientStats& c : server->clients()) {
      if (c.frames_sent < k / 2) dropped = std::max(dropped, c.frames_dropped);
    }
  }
  ASSERT_GT(dropped, 0) << "after " << k << " frames";
  // the publisher never waited on it, and the reader still gets the newest frame
  const float last = static_cast<float>(k - 1);
  EXPECT_TRUE(eventually([&] { return newest.load() == last; }));
  done = true;
  server->publish(tip_frame(-5));  // wakes the reader's last Receive
  t.join();
  int open = 0;
  for (const IgtlClientStats& c : server->clients()) open += c.open;
  EXPECT_EQ(open, 2);  // slow is not malformed: the idle client stays connected
}

TEST(IgtlServer, EachMalformedMessageClosesOnlyItsClient) {
  IgtlServerOptions o;
  o.max_rate_hz = 0.0;
  auto server = start_server(o);
  ASSERT_TRUE(server);
  Client::Pointer good = connect(server->port());
  ASSERT_TRUE(eventually([&] { return server->clients().size() == 1; }));
  std::vector<uint8_t> base = transform_bytes("Target", 1, 2, 3);
  struct Case {
    std::string field;
    std::vector<uint8_t> bytes;
    bool close_after = false;  // the client hangs up after sending (a truncated body)
  };
  std::vector<Case> cases;
  std::vector<uint8_t> b = base;
  put_be(b.data(), 2, 9);
  cases.push_back({"header version", b});
  b = base;
  put_be(b.data() + 42, 8, ~uint64_t{0});
  cases.push_back({"header body_size", b});
  b = base;
  std::memcpy(b.data() + 2, "NOPE\0\0\0\0\0\0\0\0", 12);
  cases.push_back({"unknown message type", b});
  b = base;
  b[70] ^= 0x40;
  cases.push_back({"CRC-64", b});
  cases.push_back({"matrix[1][3]: NaN", nan_transform()});
  b.assign(base.begin(), base.end() - 20);
  cases.push_back({"truncated body", b, true});
  float x = 100.0f;
  for (const Case& c : cases) {
    Client::Pointer bad = connect(server->port());
    const std::string name = name_of(bad.GetPointer());
    ASSERT_TRUE(eventually([&] { return stats_of(*server, name).open && !stats_of(*server, name).name.empty(); })) << c.field;
    bad->Send(c.bytes.data(), static_cast<int>(c.bytes.size()));
    if (c.close_after) bad->CloseSocket();
    ASSERT_TRUE(eventually([&] { return !stats_of(*server, name).open; })) << c.field;
    const IgtlClientStats closed = stats_of(*server, name);
    EXPECT_NE(closed.closed_because.find(c.field), std::string::npos)
        << c.field << ": " << closed.closed_because;
    // the good client is still served
    server->publish(tip_frame(x));
    Received m;
    ASSERT_TRUE(receive_transform(good.GetPointer(), "NeedleTip",
                                  [&](const Received& r) { return r.matrix[0][3] == x; }, &m))
        << c.field;
    x += 1.0f;
  }
  int open = 0;
  for (const IgtlClientStats& c : server->clients()) open += c.open;
  EXPECT_EQ(open, 1);
  EXPECT_TRUE(server->take_incoming().empty());  // nothing malformed reached the inbox
}

TEST(IgtlServer, ATransformNamedTargetMovesTheSessionsTarget) {
  auto session = small_session();
  IgtlServerOptions o;
  o.max_rate_hz = 0.0;
  std::shared_ptr<IgtlServer> server = start_server(o);
  ASSERT_TRUE(server);
  SimulationRunner runner(*session, /*running=*/false);
  runner.post_igtl(server);
  Client::Pointer c = connect(server->port());
  ASSERT_TRUE(eventually([&] { return server->clients().size() == 1; }));
  // RAS (-4, -5, 15) mm is world (4, 5, 15) mm with the identity CT frame
  const std::vector<uint8_t> other = transform_bytes("Probe", 0, 0, 0);  // ignored
  c->Send(other.data(), static_cast<int>(other.size()));
  const std::vector<uint8_t> t = transform_bytes("Target", -4, -5, 15);
  c->Send(t.data(), static_cast<int>(t.size()));
  ASSERT_TRUE(eventually([&] {
    runner.update();
    return runner.latest().status.target_moved;
  }));
  const SessionStatus& st = runner.latest().status;
  EXPECT_NEAR(st.target.x(), 4e-3, 1e-9);
  EXPECT_NEAR(st.target.y(), 5e-3, 1e-9);
  EXPECT_NEAR(st.target.z(), 15e-3, 1e-9);
  // target depth along the procedure's axis (-z from the entry point at the top surface)
  const ProcedureParams& p = session->scenario().procedure;
  EXPECT_NEAR(st.target_depth, (st.target - p.entry_point).dot(p.direction.normalized()), 1e-12);
  bool ignored_logged = false;
  for (const std::string& l : st.log) ignored_logged |= l.find("'Probe' ignored") != std::string::npos;
  EXPECT_TRUE(ignored_logged);
  // and the Target streamed back is where it was sent
  runner.post(RunnerCommand::Step);
  Received m;
  EXPECT_TRUE(receive_transform(c.GetPointer(), "Target", [](const Received& r) {
    return std::abs(r.matrix[0][3] + 4.0f) < 1e-4f && std::abs(r.matrix[1][3] + 5.0f) < 1e-4f &&
           std::abs(r.matrix[2][3] - 15.0f) < 1e-4f;
  }, &m));
  runner.post_igtl(nullptr);
}

// A TRANSFORM with a rotation about RAS x by `angle` (its z column is the tool's axis).
std::vector<uint8_t> tilted_transform_bytes(const std::string& device, float x, float y, float z,
                                            double angle) {
  igtl::TransformMessage::Pointer m = igtl::TransformMessage::New();
  m->SetDeviceName(device.c_str());
  igtl::Matrix4x4 mat;
  igtl::IdentityMatrix(mat);
  mat[1][1] = static_cast<float>(std::cos(angle));
  mat[1][2] = static_cast<float>(-std::sin(angle));
  mat[2][1] = static_cast<float>(std::sin(angle));
  mat[2][2] = static_cast<float>(std::cos(angle));
  mat[0][3] = x;
  mat[1][3] = y;
  mat[2][3] = z;
  m->SetMatrix(mat);
  return bytes_of(m.GetPointer());
}

TEST(IgtlServer, AnExternalTrackersTipReplacesTheSimulatedOneAndGoesStaleWhenItStops) {
  auto session = small_session();  // the straight-line assistant (stale after 0.25 s)
  IgtlServerOptions o;
  o.max_rate_hz = 0.0;
  std::shared_ptr<IgtlServer> server = start_server(o);
  ASSERT_TRUE(server);
  SimulationRunner runner(*session, /*running=*/false, Pacing::AsFastAsPossible);
  runner.post_igtl(server);
  Client::Pointer c = connect(server->port());
  ASSERT_TRUE(eventually([&] { return server->clients().size() == 1; }));
  auto published = [&](auto pred) {
    return eventually([&] {
      runner.update();
      return pred(runner.latest());
    });
  };
  // PLUS's name for a tracked needle tip, 3 mm beside the simulated needle's axis: RAS (-1, -5,
  // 17) mm is world (1, 5, 17) mm with the identity CT frame; the tool's z axis turned about
  // RAS x by 170 deg is the world direction D (0, -sin a, cos a) = (0, sin a, cos a)
  const double a = 170.0 * M_PI / 180.0;
  const Eigen::Vector3d dir(0.0, std::sin(a), std::cos(a));
  const std::vector<uint8_t> t = tilted_transform_bytes("NeedleTipToTracker", -1, -5, 17, a);
  c->Send(t.data(), static_cast<int>(t.size()));
  ASSERT_TRUE(published([](const Published& p) { return p.status.devices.external_tip_samples == 1; }));
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(published([](const Published& p) { return p.snapshot.step == 1; }));
  {
    const SessionStatus& st = runner.latest().status;
    EXPECT_EQ(st.devices.tip_source, "OpenIGTLink 'NeedleTipToTracker'");
    ASSERT_TRUE(st.em_tip);
    EXPECT_LT((*st.em_tip - Eigen::Vector3d(1e-3, 5e-3, 17e-3)).norm(), 1e-9);
    // the simulated needle is elsewhere: the assistant really measured the external tip
    EXPECT_GT((*st.em_tip - runner.latest().snapshot.needle_tip).norm(), 2e-3);
    ASSERT_TRUE(st.assistance.valid);
    EXPECT_FALSE(st.assistance.stale);
    ASSERT_GE(st.assistance.predicted_path.size(), 2u);
    EXPECT_LT((st.assistance.predicted_path.front() - *st.em_tip).norm(), 1e-12);
    const Eigen::Vector3d along =
        (st.assistance.predicted_path[1] - st.assistance.predicted_path[0]).normalized();
    EXPECT_LT((along - dir).norm(), 1e-6);
    bool logged = false;
    for (const std::string& l : st.log) logged |= l.find("is the tracked needle tip") != std::string::npos;
    EXPECT_TRUE(logged);
  }
  // the tracker stops: 0.3 s later the tip is 0.3 s old and the assistance stale
  for (int i = 0; i < 30; ++i) runner.post(RunnerCommand::Step);
  ASSERT_TRUE(published([](const Published& p) { return p.snapshot.step == 31; }));
  {
    const SessionStatus& st = runner.latest().status;
    EXPECT_TRUE(st.assistance.stale);
    ASSERT_TRUE(st.em_tip);  // the old external pose, not the simulated sensor's
    EXPECT_LT((*st.em_tip - Eigen::Vector3d(1e-3, 5e-3, 17e-3)).norm(), 1e-9);
  }
  // it resumes: fresh again
  const std::vector<uint8_t> t2 = tilted_transform_bytes("NeedleTipToTracker", -1, -5, 16, a);
  c->Send(t2.data(), static_cast<int>(t2.size()));
  ASSERT_TRUE(published([](const Published& p) { return p.status.devices.external_tip_samples == 2; }));
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(published([](const Published& p) { return p.snapshot.step == 32; }));
  const SessionStatus& st = runner.latest().status;
  EXPECT_FALSE(st.assistance.stale);
  ASSERT_TRUE(st.em_tip);
  EXPECT_LT((*st.em_tip - Eigen::Vector3d(1e-3, 5e-3, 16e-3)).norm(), 1e-9);
  runner.post_igtl(nullptr);
}

TEST(IgtlServer, AnExternalTipWithoutAUsableAxisIsIgnoredWithALogLine) {
  auto session = small_session();
  IgtlIncoming in;
  in.kind = IgtlIncoming::Kind::Transform;
  in.device = "needletiptotracker";  // any case
  in.matrix = Eigen::Matrix4d::Identity();
  in.matrix.block<3, 1>(0, 2).setZero();  // no z column
  std::set<std::string> ignored;
  const std::string line = apply_igtl(*session, in, &ignored);
  EXPECT_NE(line.find("z column"), std::string::npos) << line;
  EXPECT_EQ(session->status().devices.external_tip_samples, 0);
  EXPECT_EQ(apply_igtl(*session, in, &ignored), "");  // logged once
  // a scenario that names no external tip ignores it like any other name
  auto plain = small_session("[devices.em_tracker]\nigtl_tip = \"\"\n");
  in.matrix = Eigen::Matrix4d::Identity();
  const std::string other = apply_igtl(*plain, in, &ignored);
  EXPECT_NE(other.find("ignored (only 'Target' is accepted)"), std::string::npos) << other;
  EXPECT_EQ(plain->status().devices.external_tip_samples, 0);
}

TEST(IgtlServer, SendsTheImageWithItsCentreAndAnswersGetImage) {
  auto server = start_server();
  ASSERT_TRUE(server);
  devices::CtVolume v;
  v.dims = {3, 4, 5};
  v.spacing = {1e-3, 2e-3, 0.5e-3};
  v.origin = {10e-3, 20e-3, 30e-3};
  for (int i = 0; i < 60; ++i) v.hu.push_back(static_cast<int16_t>(i * 7 - 100));
  server->publish_image(std::make_shared<const IgtlImage>(igtl_image(v)));
  Client::Pointer c = connect(server->port());
  Received m;
  ASSERT_TRUE(receive(c.GetPointer(), &m));
  ASSERT_EQ(m.type, "IMAGE");
  EXPECT_EQ(m.dims[0], 3);
  EXPECT_EQ(m.dims[2], 5);
  EXPECT_EQ(m.voxels, v.hu);
  // OpenIGTLink's origin is the volume's centre: F_c (LPS) centre (11, 23, 31) mm -> RAS
  EXPECT_NEAR(m.matrix[0][3], -11.0, 1e-4);
  EXPECT_NEAR(m.matrix[1][3], -23.0, 1e-4);
  EXPECT_NEAR(m.matrix[2][3], 31.0, 1e-4);
  EXPECT_NEAR(m.matrix[0][0], -1.0, 1e-6);  // i along L: -R
  // GET_IMAGE: sent again
  igtl::GetImageMessage::Pointer get = igtl::GetImageMessage::New();
  get->SetDeviceName("CT");
  const std::vector<uint8_t> g = bytes_of(get.GetPointer());
  c->Send(g.data(), static_cast<int>(g.size()));
  Received again;
  ASSERT_TRUE(receive(c.GetPointer(), &again));
  EXPECT_EQ(again.type, "IMAGE");
  EXPECT_EQ(again.voxels, v.hu);
}

// events and log lines go out as STRING once each, also after a reset and after the log's
// front is trimmed (it keeps its newest 200 lines)
TEST(IgtlPublisher, SendsEachEventAndLogLineOnce) {
  Scenario scenario;
  sim::Snapshot snap;
  SessionStatus status;
  IgtlPublisher pub;
  auto strings = [&](const std::string& name) {
    std::vector<std::string> out;
    for (const IgtlString& s : pub.frame(scenario, snap, status).strings) {
      if (s.name == name) out.push_back(s.text);
    }
    return out;
  };
  sim::SimEvent contact;
  contact.kind = "contact";
  contact.t_s = 0.5;
  contact.depth_m = 0.0;
  sim::SimEvent puncture;
  puncture.kind = "puncture";
  puncture.layer = 1;
  puncture.layer_name = "muscle";
  puncture.t_s = 1.25;
  puncture.depth_m = 0.0123;
  snap.events = {contact, puncture};
  status.log = {"model: 10 nodes", "warning: x"};
  EXPECT_EQ(strings("Event"),
            (std::vector<std::string>{"contact at t=0.500 s depth 0.00 mm",
                                      "puncture layer 1 (muscle) at t=1.250 s depth 12.30 mm"}));
  EXPECT_TRUE(strings("Log").empty());  // sent with the events above
  EXPECT_TRUE(strings("Event").empty());
  snap.events.clear();  // a reset
  snap.events.push_back(contact);
  EXPECT_EQ(strings("Event").size(), 1u);
  for (int i = 0; i < 198; ++i) status.log.push_back("line " + std::to_string(i));
  EXPECT_EQ(strings("Log").size(), 198u);
  status.log.erase(status.log.begin(), status.log.begin() + 3);  // trimmed, then 3 new lines
  status.log.insert(status.log.end(), {"a", "b", "c"});
  EXPECT_EQ(strings("Log"), (std::vector<std::string>{"a", "b", "c"}));
}

// ---- the ultrasound slice (IMAGE "Ultrasound") ----

const char* const kUltrasound = R"(
[devices.ultrasound]
pixel_mm = 0.2
width_mm = 16
depth_mm = 20
rate_hz = 25
)";

Eigen::Matrix4d matrix_of(const Received& m) {
  Eigen::Matrix4d out;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) out(r, c) = m.matrix[r][c];
  }
  return out;
}

Eigen::Vector3d to_ras(const Scenario& s, const Eigen::Vector3d& world_m) {
  return (ras_from_world(s) * world_m.homogeneous()).head<3>();
}

TEST(IgtlPublisher, RendersTheUltrasoundSliceAtTheProbesRateOnlyWithItsTable) {
  auto session = small_session(kUltrasound);
  ASSERT_TRUE(session);
  ASSERT_TRUE(session->scenario().ultrasound_present);
  auto plain = small_session();
  ASSERT_FALSE(plain->scenario().ultrasound_present);
  IgtlPublisher pub, plain_pub;
  int images = 0, plain_images = 0;
  const double seconds = 0.4;  // simulated: 25 Hz gives the frames of t = 0, 0.04, ..., 0.4
  const double h = session->scenario().model.solver.time_step;
  images += pub.frame(session->scenario(), session->snapshot(), session->status()).image != nullptr;
  while (session->snapshot().time + 0.5 * h < seconds) {
    session->step();
    plain->step();
    images += pub.frame(session->scenario(), session->snapshot(), session->status()).image != nullptr;
    plain_images +=
        plain_pub.frame(plain->scenario(), plain->snapshot(), plain->status()).image != nullptr;
  }
  EXPECT_NEAR(images, seconds * 25.0 + 1.0, 1.0);
  EXPECT_EQ(plain_images, 0);
}

TEST(IgtlServer, StreamsTheUltrasoundSliceAcrossTheTip) {
  auto session = small_session(kUltrasound);
  ASSERT_TRUE(session);
  // the tip 8 mm into the 20 mm gel (past the puncture: the plane behind it cuts tissue)
  while (session->status().insertion_depth < 8e-3 && session->snapshot().time < 10.0) session->step();
  ASSERT_GE(session->status().insertion_depth, 8e-3);
  auto server = start_server();
  ASSERT_TRUE(server);
  Client::Pointer c = connect(server->port());
  ASSERT_TRUE(eventually([&] { return !server->clients().empty(); }));
  IgtlPublisher pub;  // new: its first frame renders this snapshot
  const IgtlFrame f = pub.frame(session->scenario(), session->snapshot(), session->status());
  ASSERT_TRUE(f.image);
  server->publish(f);
  Received m;
  bool got = false;
  for (int i = 0; i < 1000 && !got && receive(c.GetPointer(), &m); ++i) {
    got = m.type == "IMAGE" && m.device == "Ultrasound";
  }
  ASSERT_TRUE(got);
  // size and spacing from the scenario: 16 x 20 mm of 0.2 mm pixels, the 1 mm slice (default)
  EXPECT_EQ(m.scalar_type, igtl::ImageMessage::TYPE_UINT8);
  EXPECT_EQ(m.dims[0], 80);
  EXPECT_EQ(m.dims[1], 100);
  EXPECT_EQ(m.dims[2], 1);
  EXPECT_NEAR(m.spacing[0], 0.2, 1e-6);
  EXPECT_NEAR(m.spacing[1], 0.2, 1e-6);
  EXPECT_NEAR(m.spacing[2], 1.0, 1e-6);
  // the pixels: the frame a probe of the same settings renders of this snapshot
  devices::UltrasoundProbe probe(session->scenario().ultrasound);
  const devices::UltrasoundFrame ref = probe.render(session->snapshot());
  ASSERT_TRUE(ref.truth.needle_crosses);
  EXPECT_EQ(m.gray, ref.image.gray);
  // the plane: the true tip in the image's (i, j, k) axes, from OpenIGTLink's centre
  const Eigen::Matrix4d M = matrix_of(m);
  const Eigen::Vector3d tip = to_ras(session->scenario(), session->snapshot().needle_tip);
  const Eigen::Vector3d d = M.block<3, 3>(0, 0).transpose() * (tip - M.block<3, 1>(0, 3));
  // the plane lies lag = 0.5 mm behind the tip, within 4 sigma of the placement noise (0.2 mm)
  const devices::UltrasoundParams& us = session->scenario().ultrasound;
  EXPECT_NEAR(d.z(), units::to_mm(us.lag), 4.0 * units::to_mm(us.placement_noise));
  // in the plane: the tip's pixel is where the probe says the needle crosses (it is nearly
  // along the axis), and the needle's echo is bright there against the tissue's speckle
  const double i = d.x() / m.spacing[0] + 0.5 * (m.dims[0] - 1);
  const double j = d.y() / m.spacing[1] + 0.5 * (m.dims[1] - 1);
  EXPECT_NEAR(i, ref.truth.crossing_pixel.x(), 1.0);
  EXPECT_NEAR(j, ref.truth.crossing_pixel.y(), 1.0);
  int peak = 0;
  double mean = 0.0;
  for (uint8_t g : m.gray) mean += g;
  mean /= static_cast<double>(m.gray.size());
  for (int dj = -3; dj <= 3; ++dj) {
    for (int di = -3; di <= 3; ++di) {
      const int col = static_cast<int>(std::lround(i)) + di, row = static_cast<int>(std::lround(j)) + dj;
      if (col >= 0 && col < m.dims[0] && row >= 0 && row < m.dims[1]) {
        peak = std::max<int>(peak, m.gray[static_cast<size_t>(row) * m.dims[0] + col]);
      }
    }
  }
  EXPECT_GT(peak, 200) << "mean " << mean << " at " << i << ", " << j << " tip " << tip.transpose()
                       << " depth " << session->status().insertion_depth;
  EXPECT_LT(mean, 100.0);
  // GET_IMAGE "Ultrasound" answers with the newest slice
  igtl::GetImageMessage::Pointer get = igtl::GetImageMessage::New();
  get->SetDeviceName("Ultrasound");
  const std::vector<uint8_t> g = bytes_of(get.GetPointer());
  c->Send(g.data(), static_cast<int>(g.size()));
  got = false;
  Received again;
  for (int k = 0; k < 1000 && !got && receive(c.GetPointer(), &again); ++k) {
    got = again.type == "IMAGE" && again.device == "Ultrasound";
  }
  ASSERT_TRUE(got);
  EXPECT_EQ(again.gray, ref.image.gray);
}

// A client that never reads loses ultrasound frames with the other frames; the simulation's
// publisher is not held up and the reading client gets the newest slice.
TEST(IgtlServer, AClientThatNeverReadsDropsUltrasoundFrames) {
  IgtlServerOptions o;
  o.max_rate_hz = 0.0;
  o.queue_frames = 2;
  o.send_buffer_bytes = 4096;
  auto server = start_server(o);
  ASSERT_TRUE(server);
  Client::Pointer idle = connect(server->port());
  const int small = 4096;
  setsockopt(idle->fd(), SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  ASSERT_TRUE(eventually([&] { return server->clients().size() == 1; }));
  auto image = std::make_shared<IgtlImage>();
  image->name = "Ultrasound";
  image->dims = {100, 100, 1};
  image->gray.assign(10000, 7);
  // each frame holds a 10 kB image: the socket's buffers fill after a few
  const std::string name = name_of(idle.GetPointer());
  int k = 0;
  for (; k < 2000 && stats_of(*server, name).frames_dropped == 0; ++k) {
    const int64_t before = server->frames_packed();
    IgtlFrame f = tip_frame(k);
    f.image = image;
    server->publish(f);  // never waits for the client
    ASSERT_TRUE(eventually([&] { return server->frames_packed() > before; }));
  }
  const IgtlClientStats st = stats_of(*server, name);
  EXPECT_GT(st.frames_dropped, 0) << "after " << k << " frames";
  EXPECT_LT(st.frames_sent, k);
  EXPECT_TRUE(st.open);  // slow is not malformed
}

// ---- a GUI scan served: IMAGE "CT" on GET_IMAGE, TRANSFORMs CtToEm and CtToEmReference0 ----

TEST(IgtlServer, ServesAGuiScanOnGetImageWithItsRegistration) {
  const ScenarioLoad load =
      load_scenario(std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/default.toml");
  ASSERT_TRUE(load.ok()) << load.error;
  Scenario sc = *load.scenario;
  sc.ct.voxel_size = 0.6e-3;  // fast
  // a CT frame that is neither the world nor aligned with it
  sc.ct.frame.linear() = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
                          Eigen::AngleAxisd(-0.1, Eigen::Vector3d::UnitX())).toRotationMatrix();
  sc.ct.frame.translation() = Eigen::Vector3d(0.004, -0.007, 0.002);
  std::string error;
  auto session = Session::create(sc, &error);
  ASSERT_TRUE(session) << error;
  session->run_until(0.1);  // a few EM frames: the references are measured
  IgtlServerOptions o;
  o.max_rate_hz = 0.0;
  auto server = start_server(o);
  ASSERT_TRUE(server);
  Client::Pointer c = connect(server->port());
  ASSERT_TRUE(eventually([&] { return server->clients().size() == 1; }));
  // the GUI's path (app/frame.cpp): a scan job on its worker thread, polled, then serve_ct()
  CtScanJob job;
  ASSERT_TRUE(job.start(session->snapshot(), session->scenario(),
                        measured_references(session->status().devices), "gui"));
  bool done = false;
  for (int i = 0; i < 100000 && !done; ++i) {  // a hang guard, not a time limit on the scan
    done = job.poll();
    if (!done) std::this_thread::sleep_for(2ms);
  }
  ASSERT_TRUE(done);
  const CtImage& im = *job.image();
  ASSERT_TRUE(im.volume) << im.error;
  ASSERT_TRUE(im.registered) << im.error;
  ASSERT_TRUE(serve_ct(*server, session->scenario(), im));
  // the volume is pushed once, then sent again on GET_IMAGE
  auto next_image = [&](Received* m) {
    for (int i = 0; i < 1000 && receive(c.GetPointer(), m); ++i) {
      if (m->type == "IMAGE" && m->device == "CT") return true;
    }
    return false;
  };
  Received pushed, asked;
  ASSERT_TRUE(next_image(&pushed));
  igtl::GetImageMessage::Pointer get = igtl::GetImageMessage::New();
  get->SetDeviceName("CT");
  const std::vector<uint8_t> g = bytes_of(get.GetPointer());
  c->Send(g.data(), static_cast<int>(g.size()));
  ASSERT_TRUE(next_image(&asked));
  for (const Received* r : {&pushed, &asked}) {
    EXPECT_EQ(r->dims[0], im.volume->dims.x());
    EXPECT_EQ(r->dims[1], im.volume->dims.y());
    EXPECT_EQ(r->dims[2], im.volume->dims.z());
    EXPECT_NEAR(r->spacing[0], 0.6, 1e-5);
    EXPECT_TRUE(r->voxels == im.volume->hu);
  }
  // the registration with the next frame
  IgtlPublisher pub;
  server->publish(pub.frame(session->scenario(), session->snapshot(), session->status()));
  std::map<std::string, Received> got;
  Received m;
  while (got.size() < 3 && receive(c.GetPointer(), &m)) {
    if (m.type == "TRANSFORM" &&
        (m.device == "CtToEm" || m.device == "CtToEmReference0" || m.device == "EmReference0")) {
      got[m.device] = m;
    }
  }
  ASSERT_EQ(got.size(), 3u);
  const Eigen::Matrix4d ct_to_em = matrix_of(got["CtToEm"]);
  const Eigen::Matrix4d ct_to_ref0 = matrix_of(got["CtToEmReference0"]);
  const Eigen::Matrix4d ref0 = matrix_of(got["EmReference0"]);
  // the markers' true positions (holders on the references' true poses), where the IMAGE puts
  // them (1000 D p_c with the scanner's true pose) and where the streamed frame has them: the
  // same point, so each transform is checked against the registration's error
  double sum_em = 0.0, sum_chain = 0.0, max_em = 0.0, off_identity = 0.0;
  int n = 0;
  for (const devices::CtMarkerHolder& h : sc.ct.holders) {
    for (const Eigen::Vector3d& mk : h.markers) {
      const Eigen::Vector3d q = to_ras(sc, h.reference * mk);
      const double e_em = ((ct_to_em * q.homogeneous()).head<3>() - q).norm();
      sum_em += e_em;
      max_em = std::max(max_em, e_em);
      sum_chain += ((ref0 * ct_to_ref0 * q.homogeneous()).head<3>() - q).norm();
      off_identity = std::max(off_identity, ((ct_to_ref0 * q.homogeneous()).head<3>() - q).norm());
      ++n;
    }
  }
  ASSERT_EQ(n, 18);
  const double rms_mm = units::to_mm(im.icp_rms);
  std::printf("CtToEm: mean %.3f mm, max %.3f mm at the markers; reference chain mean %.3f mm; "
              "ICP RMS %.3f mm\n", sum_em / n, max_em, sum_chain / n, rms_mm);
  // against the truth: the registration's error (reference noise 0.3 mm RMS, 0.6 mm voxels)
  EXPECT_LT(sum_em / n, 1.0);
  EXPECT_LT(sum_chain / n, 1.0);
  EXPECT_GT(off_identity, 5.0);   // CtToEmReference0 alone is far from the identity
  // the streamed CtToEm reproduces the registration's residual, eq. (12) of seed 003: the
  // markers segmented in the CT (their IMAGE RAS) moved by it against the holders' markers on
  // the measured reference poses (their streamed RAS), nearest pairs
  guidance::MarkerSegmentationParams sp;
  sp.diameter = sc.ct.marker_diameter;
  sp.threshold = static_cast<int>(std::lround(0.7 * sc.ct.marker_hu));
  const guidance::MarkerSegmentation seg = guidance::segment_markers(*im.volume, sp);
  ASSERT_EQ(seg.markers.size(), 18u);
  const std::vector<Pose> refs = measured_references(session->status().devices);
  std::vector<Eigen::Vector3d> em_ras;
  for (size_t h = 0; h < sc.ct.holders.size(); ++h) {
    for (const Eigen::Vector3d& mk : sc.ct.holders[h].markers) em_ras.push_back(to_ras(sc, refs[h] * mk));
  }
  double sq = 0.0;
  for (const guidance::SegmentedMarker& mk : seg.markers) {
    const Eigen::Vector3d ct_ras(-mk.centre.x() * 1e3, -mk.centre.y() * 1e3, mk.centre.z() * 1e3);
    const Eigen::Vector3d p = (ct_to_em * ct_ras.homogeneous()).head<3>();
    double best = 1e300;
    for (const Eigen::Vector3d& q : em_ras) best = std::min(best, (p - q).squaredNorm());
    sq += best;
  }
  const double residual_mm = std::sqrt(sq / static_cast<double>(seg.markers.size()));
  std::printf("CtToEm residual over the segmented markers %.4f mm\n", residual_mm);
  EXPECT_NEAR(residual_mm, rms_mm, 1e-3);
  // the streamed matrices are the functions' (float precision)
  const Eigen::Matrix4d want = ct_to_em_ras(sc, im);
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 4; ++k) EXPECT_NEAR(ct_to_em(r, k), want(r, k), 1e-4) << r << k;
  }
}

TEST(IgtlServer, RefusesABadBindAddress) {
  IgtlServerOptions o;
  o.bind = "localhost:1";
  std::string error;
  EXPECT_FALSE(IgtlServer::start(o, &error));
  EXPECT_EQ(error, "--igtl-bind: 'localhost:1' is not an IPv4 address");
}

}  // namespace
}  // namespace acus::app
