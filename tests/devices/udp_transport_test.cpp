#include "devices/udp_transport.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "devices/device_loop.h"

namespace acus::devices {
namespace {

TEST(Endpoint, ParsesHostAndPortAndExplainsMistakes) {
  std::string err;
  auto e = parse_endpoint("127.0.0.1:47000", false, &err);
  ASSERT_TRUE(e) << err;
  EXPECT_EQ(e->port, 47000);
  EXPECT_EQ(e->str(), "127.0.0.1:47000");
  EXPECT_TRUE(parse_endpoint("localhost:1", false, &err));
  EXPECT_TRUE(parse_endpoint("0.0.0.0:0", true, &err));
  for (const char* bad : {"", "127.0.0.1", ":5000", "127.0.0.1:", "127.0.0.1:http",
                          "127.0.0.1:70000", "127.0.0.1:0", "nosuchhost:5000", "1.2.3:5000",
                          "127.0.0.1:50x"}) {
    err.clear();
    EXPECT_FALSE(parse_endpoint(bad, false, &err)) << bad;
    EXPECT_NE(err.find("expected HOST:PORT"), std::string::npos) << bad << ": " << err;
  }
}

// waits (bounded) for a datagram on a real socket
std::optional<size_t> wait_receive(UdpTransport& t, std::span<uint8_t> buf) {
  const double until = monotonic_now() + 2.0;
  while (monotonic_now() < until) {
    if (auto n = t.receive(buf)) return n;
    std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
  return std::nullopt;
}

TEST(UdpTransport, LoopbackBothWaysRepliesOnlyToAcceptedSenders) {
  std::string err;
  auto server = UdpTransport::listen(*parse_endpoint("127.0.0.1:0", true, &err), &err);
  ASSERT_TRUE(server) << err;
  const uint16_t port = server->local_port();
  ASSERT_NE(port, 0);
  auto remote = parse_endpoint("127.0.0.1:" + std::to_string(port), false, &err);
  auto client = UdpTransport::connect(*remote, &err);
  auto stranger = UdpTransport::connect(*remote, &err);
  ASSERT_TRUE(client && stranger) << err;
  EXPECT_FALSE(server->send(std::vector<uint8_t>{1}));  // no peer yet

  std::array<uint8_t, 2048> buf{};
  ASSERT_TRUE(client->send(std::vector<uint8_t>{1, 2, 3}));
  auto n = wait_receive(*server, buf);
  ASSERT_TRUE(n);
  EXPECT_EQ(*n, 3u);
  server->accept_peer();
  ASSERT_TRUE(stranger->send(std::vector<uint8_t>{9}));  // received but not accepted
  ASSERT_TRUE(wait_receive(*server, buf));
  ASSERT_TRUE(server->send(std::vector<uint8_t>{4, 5}));
  n = wait_receive(*client, buf);
  ASSERT_TRUE(n);
  EXPECT_EQ(*n, 2u);
  EXPECT_EQ(buf[0], 4);
  EXPECT_FALSE(stranger->receive(buf));

  // an oversized datagram reports its real size
  ASSERT_TRUE(client->send(std::vector<uint8_t>(3000, 7)));
  n = wait_receive(*server, buf);
  ASSERT_TRUE(n);
  EXPECT_EQ(*n, 3000u);
}

TEST(UdpTransport, ListeningTwiceOnAPortFails) {
  std::string err;
  auto a = UdpTransport::listen(*parse_endpoint("127.0.0.1:0", true, &err), &err);
  ASSERT_TRUE(a);
  auto b = UdpTransport::listen(*parse_endpoint("127.0.0.1:" + std::to_string(a->local_port()), false, &err), &err);
  EXPECT_FALSE(b);
  EXPECT_NE(err.find("cannot listen on"), std::string::npos) << err;
}

TEST(ImpairedTransport, DelaysByLatencyPlusJitterDeterministically) {
  auto run = [](uint64_t seed) {
    auto [a, b] = make_memory_pair();
    ImpairedTransport t(a, {.latency = 0.005, .jitter = 0.002, .seed = seed});
    std::vector<int> arrival(20, -1);
    std::array<uint8_t, 8> buf{};
    for (int ms = 0; ms < 40; ++ms) {
      t.advance(ms * 1e-3);
      if (ms < 20) t.send(std::vector<uint8_t>{static_cast<uint8_t>(ms)});
      while (b.receive(buf)) arrival[buf[0]] = ms;
    }
    for (int i = 0; i < 20; ++i) {
      EXPECT_GE(arrival[i] - i, 5) << i;
      EXPECT_LE(arrival[i] - i, 8) << i;  // 5 + 2 ms, released on the next 1 ms advance
    }
    return arrival;
  };
  EXPECT_EQ(run(1), run(1));
  EXPECT_NE(run(1), run(2));
}

}  // namespace
}  // namespace acus::devices
