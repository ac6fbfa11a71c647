// The safety behaviour of issue 6, item 3, on the two link ends stepped with an explicit clock
// over an in-memory link (deterministic, no sleeps).

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "devices/datagram_transport.h"
#include "devices/haptic_master.h"
#include "devices/needle_driver.h"
#include "devices/teleop_master.h"
#include "devices/teleop_safety.h"
#include "devices/teleop_slave.h"

namespace acus::devices {
namespace {

constexpr double kDt = 1e-3;

TEST(SafetyMachine, TransitionsOfTheTable) {
  SafetyMachine m;
  using S = SafetyState;
  EXPECT_EQ(m.update({.link_alive = true, .pedal = true}), SafetyEvent::kNone);  // pedal held at start
  EXPECT_EQ(m.state(), S::kInit);
  EXPECT_EQ(m.update({.link_alive = true}), SafetyEvent::kReady);
  EXPECT_EQ(m.update({.link_alive = false, .pedal = true}), SafetyEvent::kNone);  // no link: no engage
  EXPECT_EQ(m.update({.link_alive = true, .pedal = true}), SafetyEvent::kEngage);
  EXPECT_EQ(m.update({.link_alive = true, .pedal = false}), SafetyEvent::kDisengage);
  EXPECT_EQ(m.update({.link_alive = true, .pedal = true}), SafetyEvent::kEngage);
  EXPECT_EQ(m.update({.link_alive = false, .pedal = true}), SafetyEvent::kWatchdog);
  EXPECT_EQ(m.state(), S::kPedalUp);
  EXPECT_EQ(m.update({.link_alive = true, .pedal = true}), SafetyEvent::kNone);  // needs the clutch
  EXPECT_EQ(m.update({.link_alive = true, .pedal = false}), SafetyEvent::kNone);
  EXPECT_EQ(m.update({.link_alive = true, .pedal = true}), SafetyEvent::kEngage);
  EXPECT_EQ(m.update({.link_alive = true, .pedal = true, .robot_fault = true}), SafetyEvent::kFault);
  EXPECT_EQ(m.update({.link_alive = true, .pedal = true}), SafetyEvent::kNone);  // latched
  EXPECT_EQ(m.update({.link_alive = true, .estop = true}), SafetyEvent::kEStop);  // wins over Fault
  EXPECT_EQ(m.update({.link_alive = true, .estop = true, .reinit = true}), SafetyEvent::kNone);
  EXPECT_EQ(m.update({.link_alive = true}), SafetyEvent::kNone);  // released: still EStop
  EXPECT_EQ(m.state(), S::kEStop);
  EXPECT_EQ(m.update({.link_alive = true, .reinit = true}), SafetyEvent::kReinit);
  EXPECT_EQ(m.state(), S::kInit);
}

// Cuts a link on demand (both directions are wrapped separately).
class Cuttable : public DatagramTransport {
 public:
  explicit Cuttable(DatagramTransport& inner) : inner_(inner) {}
  bool send(std::span<const uint8_t> b) override { return cut ? true : inner_.send(b); }
  std::optional<size_t> receive(std::span<uint8_t> b) override {
    if (cut) {
      while (inner_.receive(b)) {
      }
      return std::nullopt;
    }
    return inner_.receive(b);
  }
  bool cut = false;

 private:
  DatagramTransport& inner_;
};

// Master and slave ends over memory; the test moves the virtual master and steps the clock.
class Teleop : public ::testing::Test {
 protected:
  Teleop()
      : pair_(make_memory_pair()), master_link_(pair_.first), slave_link_(pair_.second),
        master_end_(master_params_, master_, master_link_),
        slave_end_(slave_params_, driver_, slave_link_, [this](const Pose&) { return env_force_; }) {}

  void tick() {
    t_ += kDt;
    master_end_.tick(t_);
    slave_end_.tick(t_);
  }
  void run(double seconds) {
    const int n = static_cast<int>(std::lround(seconds / kDt));
    for (int i = 0; i < n; ++i) tick();
  }
  void set_master_z(double z) {
    Pose p = Pose::Identity();
    p.translation().z() = z;
    master_.set_pose(p);
  }
  // moves the master to z at `speed` [m/s], stepping the clock
  void move_master_to(double z, double speed = 0.02) {
    double cur = master_z_;
    while (std::abs(z - cur) > 1e-12) {
      cur += std::clamp(z - cur, -speed * kDt, speed * kDt);
      set_master_z(cur);
      tick();
    }
    master_z_ = z;
  }
  void engage() {
    master_.set_buttons({.pedal = false});
    run(0.01);
    master_.set_buttons({.pedal = true});
    run(0.01);
    ASSERT_EQ(slave_end_.state(), SafetyState::kEngaged);
  }
  double insertion() const { return driver_.joint_positions()[0]; }

  TeleopMasterParams master_params_;
  TeleopSlaveParams slave_params_;
  VirtualMaster master_;
  NeedleDriver driver_;
  std::pair<MemoryTransport, MemoryTransport> pair_;
  Cuttable master_link_, slave_link_;
  TeleopMaster master_end_;
  TeleopSlave slave_end_;
  Eigen::Vector3d env_force_ = Eigen::Vector3d::Zero();
  double t_ = 0.0;
  double master_z_ = 0.0;
};

TEST_F(Teleop, EngagesOnlyAfterThePedalIsSeenUp) {
  master_.set_buttons({.pedal = true});
  run(0.1);
  EXPECT_EQ(slave_end_.state(), SafetyState::kInit);
  engage();
  EXPECT_EQ(master_end_.status().slave_state, SafetyState::kEngaged);
}

TEST_F(Teleop, SlaveFollowsTheScaledMaster) {
  engage();
  move_master_to(0.020);
  run(0.3);
  // motion scale 0.5: 20 mm at the master is 10 mm of insertion
  EXPECT_NEAR(insertion(), 0.010, 1e-5);
  EXPECT_NEAR(master_end_.status().slave_tool_position.z(), 0.010, 1e-4);
}

TEST_F(Teleop, ClutchingReindexesWithoutAJump) {
  engage();
  move_master_to(0.010);
  run(0.2);
  ASSERT_NEAR(insertion(), 0.005, 1e-5);
  master_.set_buttons({.pedal = false});
  move_master_to(0.0);  // re-centre the hand with the pedal up
  run(0.2);
  EXPECT_NEAR(insertion(), 0.005, 1e-5);
  master_.set_buttons({.pedal = true});
  tick();
  ASSERT_EQ(slave_end_.state(), SafetyState::kEngaged);
  // the first target after engaging is where the tool is: no jump
  EXPECT_NEAR(slave_end_.status().target.translation().z(), insertion(), 1e-5);
  move_master_to(0.010);
  run(0.2);
  EXPECT_NEAR(insertion(), 0.010, 1e-5);
}

TEST_F(Teleop, SilentLinkHoldsDisengagesFadesTheForceAndNeedsTheClutch) {
  env_force_ = Eigen::Vector3d(0.0, 0.0, 4.0);
  engage();
  run(0.1);
  ASSERT_NEAR(master_end_.status().force.z(), 4.0, 1e-9);  // ramped in, scale 1
  // keep the master moving, then cut the link both ways
  for (int i = 0; i < 100; ++i) {
    master_z_ += 0.02 * kDt;
    set_master_z(master_z_);
    tick();
  }
  master_link_.cut = slave_link_.cut = true;
  const double t_cut = t_;
  double trip = -1.0, force_zero = -1.0, last_force = 4.0;
  const double at_cut = insertion();
  for (int i = 0; i < 200; ++i) {
    master_z_ += 0.02 * kDt;  // the operator keeps moving: nothing arrives
    set_master_z(master_z_);
    tick();
    if (trip < 0 && slave_end_.state() != SafetyState::kEngaged) trip = t_;
    const double f = master_end_.status().force.norm();
    EXPECT_LE(f, last_force + 1e-12) << "the force only decreases";
    EXPECT_LE(last_force - f, 4.0 * kDt / master_params_.force_ramp_time + 1e-9) << "a ramp, no step";
    last_force = f;
    if (force_zero < 0 && f == 0.0) force_zero = t_;
  }
  // the last command was accepted at t_cut: silent for more than 30 ms disengages
  EXPECT_GT(trip - t_cut, 0.030 - 1e-9);
  EXPECT_LE(trip - t_cut, 0.031 + 1e-9);
  EXPECT_EQ(slave_end_.state(), SafetyState::kPedalUp);
  EXPECT_EQ(slave_end_.status().last_event, SafetyEvent::kWatchdog);
  // the master's own watchdog trips at the same time; the force is zero within 50 ms of it
  EXPECT_GT(force_zero, 0.0);
  EXPECT_LE(force_zero - (t_cut + 0.030), 0.050);
  // the slave holds: moved less than the stopping distance and the lag, then at rest
  const double v = 0.02 * slave_params_.motion_scale;
  EXPECT_LT(insertion() - at_cut, v * 0.031 + v * v / (2 * 0.5) + v * 0.005 + 1e-5);
  const double held = insertion();
  run(0.1);
  EXPECT_NEAR(insertion(), held, 1e-9);
  // link back with the pedal still pressed: no engagement until released and pressed again
  master_link_.cut = slave_link_.cut = false;
  run(0.1);
  EXPECT_EQ(slave_end_.state(), SafetyState::kPedalUp);
  EXPECT_NEAR(insertion(), held, 1e-9);
  EXPECT_NE(master_end_.status().slave_flags & kFlagWatchdog, 0);
  EXPECT_EQ(master_end_.status().force.norm(), 0.0);
  master_.set_buttons({.pedal = false});
  run(0.01);
  master_.set_buttons({.pedal = true});
  run(0.01);
  EXPECT_EQ(slave_end_.state(), SafetyState::kEngaged);
  EXPECT_NEAR(insertion(), held, 1e-6);  // re-indexed: the far master does not pull the tool
}

TEST_F(Teleop, MasterJumpIsRejected) {
  engage();
  move_master_to(0.004);
  run(0.2);
  const double before = insertion();
  set_master_z(0.030);  // 26 mm in one packet
  tick();
  EXPECT_EQ(slave_end_.link_stats().drops(DropReason::kJump), 1u);
  EXPECT_EQ(slave_end_.status().jump_rejections, 1u);
  run(0.005);  // every packet from that far pose is rejected
  EXPECT_NEAR(insertion(), before, 1e-6);
  EXPECT_NE(master_end_.status().slave_flags & kFlagJumpRejected, 0);
  set_master_z(0.004);  // the glitch is over
  master_z_ = 0.004;
  run(0.01);
  EXPECT_EQ(slave_end_.state(), SafetyState::kEngaged);
  move_master_to(0.010);
  run(0.2);
  EXPECT_NEAR(insertion(), 0.005, 1e-5);
}

TEST_F(Teleop, CommandsBeyondTheLimitsAreClampedAndFlagged) {
  slave_params_.motion_scale = 2.0;
  TeleopSlave slave(slave_params_, driver_, slave_link_);
  auto step = [&] { t_ += kDt; master_end_.tick(t_); slave.tick(t_); };
  master_.set_buttons({.pedal = false});
  for (int i = 0; i < 10; ++i) step();
  master_.set_buttons({.pedal = true});
  for (int i = 0; i < 10; ++i) step();
  ASSERT_EQ(slave.state(), SafetyState::kEngaged);
  double max_insertion = 0.0;
  bool flagged = false;
  for (int i = 0; i <= 3000; ++i) {  // master to 60 mm: 120 mm asked, the range ends at 110
    set_master_z(std::min(0.060, i * 0.03 * kDt));
    step();
    max_insertion = std::max(max_insertion, insertion());
    flagged = flagged || (master_end_.status().slave_flags & kFlagClamped);
  }
  EXPECT_GT(slave.status().clamped_commands, 0u);
  EXPECT_TRUE(flagged);
  EXPECT_LE(max_insertion, 0.110);
  EXPECT_NEAR(insertion(), 0.110, 1e-6);
  EXPECT_NEAR(slave.status().target.translation().z(), 0.120, 1e-6);  // what was asked
}

TEST_F(Teleop, FollowingErrorFaultNamesTheJointAndStopsMotion) {
  engage();
  driver_.joint(0).set_stalled(true);
  int n = 0;
  while (slave_end_.state() != SafetyState::kFault && n < 3000) {
    master_z_ += 0.02 * kDt;
    set_master_z(master_z_);
    tick();
    ++n;
  }
  ASSERT_EQ(slave_end_.state(), SafetyState::kFault);
  EXPECT_NE(slave_end_.status().fault.find("'insertion'"), std::string::npos);
  tick();
  EXPECT_EQ(master_end_.status().slave_state, SafetyState::kFault);
  EXPECT_EQ(master_end_.status().fault_joint, 0);
  driver_.joint(0).set_stalled(false);
  const Eigen::VectorXd q = driver_.joint_positions();
  move_master_to(master_z_ + 0.01);
  run(0.1);
  EXPECT_EQ(driver_.joint_positions(), q);
  // re-initialisation from the master, then the normal start sequence
  master_.set_buttons({.pedal = false, .reinit = true});
  run(0.005);
  EXPECT_EQ(slave_end_.state(), SafetyState::kPedalUp);
  master_.set_buttons({.pedal = true});
  run(0.005);
  EXPECT_EQ(slave_end_.state(), SafetyState::kEngaged);
}

TEST_F(Teleop, EStopStopsMotionWithinOneCycleAndNeedsReinitialisation) {
  engage();
  for (int i = 0; i < 300; ++i) {  // moving at 10 mm/s at the tool
    master_z_ += 0.02 * kDt;
    set_master_z(master_z_);
    tick();
  }
  ASSERT_GT(driver_.joint(0).velocity(), 0.005);
  master_.set_buttons({.pedal = true, .estop = true});
  t_ += kDt;
  master_end_.tick(t_);
  const Eigen::VectorXd q = driver_.joint_positions();
  slave_end_.tick(t_);  // the cycle that receives the E-stop
  EXPECT_EQ(slave_end_.state(), SafetyState::kEStop);
  EXPECT_EQ(driver_.joint_positions(), q);
  master_.set_buttons({.pedal = true});  // released: still stopped
  move_master_to(master_z_ + 0.005);
  run(0.1);
  EXPECT_EQ(slave_end_.state(), SafetyState::kEStop);
  EXPECT_EQ(driver_.joint_positions(), q);
  master_.set_buttons({.pedal = false, .reinit = true});
  run(0.005);
  master_.set_buttons({.pedal = false});
  run(0.005);
  EXPECT_EQ(slave_end_.state(), SafetyState::kPedalUp);
  // a local E-stop on the slave side works the same way
  engage();
  slave_end_.request_estop();
  const Eigen::VectorXd q2 = driver_.joint_positions();
  move_master_to(master_z_ + 0.005);
  EXPECT_EQ(slave_end_.state(), SafetyState::kEStop);
  EXPECT_EQ(driver_.joint_positions(), q2);
}

TEST_F(Teleop, ForceIsSaturatedZeroedWhenNaNAndZeroWhenStale) {
  env_force_ = Eigen::Vector3d(0.0, 0.0, 50.0);  // above the 20 N limit
  engage();
  run(0.1);
  EXPECT_NEAR(master_end_.status().force.norm(), master_.params().force_limit, 1e-9);
  EXPECT_GT(master_.saturated_count(), 0u);
  env_force_ = Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0.0, 1.0);
  run(0.1);
  EXPECT_EQ(master_end_.status().force, Eigen::Vector3d::Zero());  // sent as zero
  EXPECT_GT(slave_end_.status().invalid_forces, 0u);
  EXPECT_NE(master_end_.status().slave_flags & kFlagForceInvalid, 0);
}

TEST(TeleopStale, FeedbackOlderThanTheWatchdogIsNeverRendered) {
  // the feedback path has 40 ms of latency: every feedback packet is stale at the master
  auto [a, b] = make_memory_pair();
  ImpairedTransport slow_feedback(b, {.latency = 0.040});
  VirtualMaster m;
  NeedleDriver d;
  TeleopMaster master({}, m, a);
  TeleopSlave slave({}, d, slow_feedback, [](const Pose&) { return Eigen::Vector3d(0, 0, 5); });
  double t = 0.0, peak = 0.0;
  for (int i = 0; i < 500; ++i) {
    m.set_buttons({.pedal = i >= 10});
    t += kDt;
    master.tick(t);
    slave.tick(t);
    peak = std::max(peak, master.status().force.norm());
  }
  EXPECT_EQ(slave.state(), SafetyState::kEngaged);
  EXPECT_GT(master.link_stats().drops(DropReason::kStale), 400u);
  EXPECT_EQ(master.link_stats().accepted, 0u);
  EXPECT_EQ(peak, 0.0);
}

TEST(TeleopModes, IncrementModeFollowsLikeAbsolute) {
  auto [a, b] = make_memory_pair();
  VirtualMaster m;
  NeedleDriver d;
  TeleopMasterParams mp;
  mp.mode = CommandMode::kIncrement;
  TeleopMaster master(mp, m, a);
  TeleopSlave slave({}, d, b);
  double t = 0.0;
  for (int i = 0; i < 1500; ++i) {
    m.set_buttons({.pedal = i >= 10});
    Pose p = Pose::Identity();
    p.translation().z() = std::min(0.016, std::max(0, i - 20) * 0.02 * kDt);
    p.linear() = Eigen::AngleAxisd(std::min(0.5, std::max(0, i - 20) * kDt), Eigen::Vector3d::UnitZ())
                     .toRotationMatrix();
    m.set_pose(p);
    t += kDt;
    master.tick(t);
    slave.tick(t);
  }
  EXPECT_NEAR(d.joint_positions()[0], 0.008, 1e-6);
  EXPECT_NEAR(d.joint_positions()[1], 0.5, 1e-6);  // rotation scale 1
}

TEST(TeleopGarbage, MalformedDatagramsNeverMoveTheSlave) {
  auto [a, b] = make_memory_pair();
  NeedleDriver d;
  TeleopSlave slave({}, d, b);
  std::mt19937 rng(3);
  std::array<uint8_t, kCommandPacketSize> good{};
  CommandPayload c;
  c.buttons = kButtonPedal;
  c.position = {0, 0, 0.05};
  double t = 0.0;
  for (int i = 0; i < 3000; ++i) {
    t += kDt;
    std::vector<uint8_t> junk(rng() % 200);
    for (auto& x : junk) x = static_cast<uint8_t>(rng());
    a.send(junk);
    // a well-formed packet with one corrupted byte
    encode_command({.sequence = static_cast<uint32_t>(i + 1), .send_time_ns = to_wire_time(t)}, c, good);
    good[rng() % good.size()] ^= static_cast<uint8_t>(1 + rng() % 255);
    a.send(good);
    slave.tick(t);
  }
  EXPECT_EQ(slave.link_stats().accepted, 0u);
  EXPECT_EQ(slave.link_stats().received, 6000u);
  EXPECT_EQ(slave.link_stats().total_dropped(), 6000u);
  EXPECT_EQ(slave.state(), SafetyState::kInit);
  EXPECT_EQ(d.joint_positions(), Eigen::Vector2d::Zero());
}

TEST(TeleopImpairment, JitterReordersLossLosesAndTheSlaveStillFollows) {
  auto [a, b] = make_memory_pair();
  ImpairedTransport lossy(a, {.latency = 0.002, .jitter = 0.004, .loss = 0.1, .duplicate = 0.05,
                              .seed = 11});
  VirtualMaster m;
  NeedleDriver d;
  TeleopMaster master({}, m, lossy);
  TeleopSlave slave({}, d, b);
  double t = 0.0;
  for (int i = 0; i < 3000; ++i) {
    m.set_buttons({.pedal = i >= 10});
    Pose p = Pose::Identity();
    p.translation().z() = std::min(0.030, std::max(0, i - 20) * 0.02 * kDt);
    m.set_pose(p);
    t += kDt;
    master.tick(t);
    slave.tick(t);
  }
  const LinkStats& s = slave.link_stats();
  EXPECT_EQ(slave.state(), SafetyState::kEngaged);
  EXPECT_NEAR(d.joint_positions()[0], 0.015, 1e-6);
  EXPECT_GT(s.drops(DropReason::kReordered), 100u);
  EXPECT_GT(s.drops(DropReason::kDuplicate), 0u);
  EXPECT_NEAR(static_cast<double>(lossy.dropped()) / 3000.0, 0.1, 0.02);
  EXPECT_GT(s.lost, 0u);
}

}  // namespace
}  // namespace acus::devices
