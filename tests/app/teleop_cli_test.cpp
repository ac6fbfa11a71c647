// `acus master` and `acus slave`: both ends in one process over loopback UDP, garbage at the
// slave's port, and the command line's answer to a bad HOST:PORT.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <future>
#include <limits>
#include <random>
#include <sstream>
#include <thread>

#include "app/teleop_commands.h"
#include "devices/udp_transport.h"

namespace acus::app {
namespace {

using namespace acus::devices;

TEST(TeleopCommands, SlaveFollowsTheMasterOverLoopback) {
  SlaveOptions so;
  so.listen = "127.0.0.1:0";
  so.run.seconds = 3.0;
  so.run.realtime = false;
  std::promise<uint16_t> port;
  std::ostringstream slave_err;
  int slave_code = -1;
  std::optional<SlaveReport> slave;
  std::thread t([&] {
    slave = run_slave(so, slave_err, &slave_code, [&](uint16_t p) { port.set_value(p); });
  });
  MasterOptions mo;
  mo.connect = "127.0.0.1:" + std::to_string(port.get_future().get());
  mo.run.seconds = 2.5;
  mo.run.realtime = false;
  mo.travel_mm = 40.0;
  std::ostringstream master_err;
  int master_code = -1;
  const auto master = run_master(mo, master_err, &master_code);
  t.join();
  ASSERT_TRUE(master) << master_err.str();
  ASSERT_TRUE(slave) << slave_err.str();
  EXPECT_EQ(master_code, 0);
  EXPECT_EQ(slave_code, 0);
  EXPECT_TRUE(slave->ever_engaged);
  EXPECT_GT(slave->link.accepted, 1000u);
  EXPECT_EQ(slave->link.total_dropped(), 0u);
  EXPECT_GT(master->link.accepted, 1000u);
  // the slave saw where the master ended, and moved half of the master's stroke (scale 0.5)
  EXPECT_NEAR(slave->master_position.z(), master->final_position.z(), 1e-3);
  EXPECT_NEAR(master->final_position.z(), 0.040, 1e-3);
  EXPECT_NEAR(slave->insertion, 0.5 * (slave->master_position.z() - slave->master_index.z()), 1e-4);
  EXPECT_NEAR(slave->insertion, 0.020, 1e-3);
  EXPECT_NEAR(slave->rotation, 0.5, 0.02);
  std::ostringstream text;
  print_report(*slave, text);
  print_report(*master, text);
  EXPECT_NE(text.str().find("p99.9"), std::string::npos);
  EXPECT_NE(text.str().find("accepted"), std::string::npos);
}

TEST(TeleopCommands, GarbageAtTheSlavePortNeverMovesIt) {
  SlaveOptions so;
  so.listen = "127.0.0.1:0";
  so.run.seconds = 0.8;
  so.run.realtime = false;
  std::promise<uint16_t> port;
  std::ostringstream err;
  int code = -1;
  std::optional<SlaveReport> slave;
  std::thread t([&] { slave = run_slave(so, err, &code, [&](uint16_t p) { port.set_value(p); }); });
  std::string why;
  auto ep = parse_endpoint("127.0.0.1:" + std::to_string(port.get_future().get()), false, &why);
  auto tx = UdpTransport::connect(*ep, &why);
  ASSERT_TRUE(tx) << why;
  std::mt19937 rng(9);
  CommandPayload c;
  c.buttons = kButtonPedal;
  c.position = Eigen::Vector3d(0, 0, 0.05);
  std::array<uint8_t, kCommandPacketSize> p{};
  int sent = 0;
  for (uint32_t i = 1; i <= 600; ++i) {
    PacketHeader h;
    h.sequence = i;
    h.send_time_ns = to_wire_time(monotonic_now());
    std::vector<uint8_t> d;
    switch (i % 5) {
      case 0: {  // random bytes
        d.resize(rng() % 300);
        for (auto& x : d) x = static_cast<uint8_t>(rng());
        break;
      }
      case 1: {  // a valid packet with one corrupted byte
        encode_command(h, c, p);
        p[rng() % p.size()] ^= static_cast<uint8_t>(1 + rng() % 255);
        d.assign(p.begin(), p.end());
        break;
      }
      case 2: {  // truncated
        encode_command(h, c, p);
        d.assign(p.begin(), p.begin() + static_cast<long>(rng() % p.size()));
        break;
      }
      case 3: {  // NaN position, correct CRC
        CommandPayload n = c;
        n.position.z() = std::numeric_limits<double>::quiet_NaN();
        encode_command(h, n, p);
        d.assign(p.begin(), p.end());
        break;
      }
      default: {  // another protocol version, correct CRC
        PacketHeader v = h;
        v.version = 2;
        encode_command(v, c, p);
        d.assign(p.begin(), p.end());
        break;
      }
    }
    sent += tx->send(d) ? 1 : 0;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  t.join();
  ASSERT_TRUE(slave) << err.str();
  EXPECT_GT(slave->link.received, 0u);
  EXPECT_EQ(slave->link.accepted, 0u);
  EXPECT_EQ(slave->link.total_dropped(), slave->link.received);
  EXPECT_GT(slave->link.drops(DropReason::kNonFinite), 0u);
  EXPECT_GT(slave->link.drops(DropReason::kWrongVersion), 0u);
  EXPECT_GT(slave->link.drops(DropReason::kWrongSize), 0u);
  EXPECT_FALSE(slave->ever_engaged);
  EXPECT_EQ(slave->max_insertion, 0.0);
  EXPECT_EQ(slave->insertion, 0.0);
  EXPECT_EQ(slave->link.sent, 0u);  // no valid sender: nothing is sent back
}

int run_acus(const std::string& args, std::string* err_text) {
  const std::string err = ::testing::TempDir() + "acus_teleop_err.txt";
  const std::string cmd = std::string("'") + ACUS_BINARY + "' " + args + " >/dev/null 2>'" + err + "'";
  const int status = std::system(cmd.c_str());
  std::ifstream f(err);
  std::stringstream s;
  s << f.rdbuf();
  *err_text = s.str();
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(TeleopCommands, BadAddressesExitWith2AndSayWhatWasExpected) {
  std::string err;
  EXPECT_EQ(run_acus("master --connect 127.0.0.1:99999 --seconds 0.2", &err), 2);
  EXPECT_NE(err.find("bad address '127.0.0.1:99999'"), std::string::npos) << err;
  EXPECT_NE(err.find("expected HOST:PORT"), std::string::npos) << err;
  EXPECT_EQ(run_acus("master --connect nohost --seconds 0.2", &err), 2);
  EXPECT_EQ(run_acus("slave --listen example.org:5000 --seconds 0.2", &err), 2);
  EXPECT_NE(err.find("dotted IPv4"), std::string::npos) << err;
  EXPECT_EQ(run_acus("master --connect 127.0.0.1:47000 --mode sideways --seconds 0.2", &err), 2);
  EXPECT_NE(err.find("absolute or increment"), std::string::npos) << err;
}

}  // namespace
}  // namespace acus::app
