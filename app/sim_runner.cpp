#include "app/sim_runner.h"

#include <algorithm>
#include <chrono>

namespace acus::app {

namespace {
using Clock = std::chrono::steady_clock;
constexpr double kMaxLagSeconds = 0.25;  // a simulation slower than real time drops the backlog
constexpr std::chrono::milliseconds kDeviceRefresh{100};  // paused: device panels refreshed
}  // namespace

SimulationRunner::SimulationRunner(Session& session, bool running, Pacing pacing)
    : session_(session), pacing_(pacing), running_(running) {
  publish();  // the UI has a state to draw before the first step
  thread_ = std::thread([this] { loop(); });
}

SimulationRunner::~SimulationRunner() {
  stop_ = true;
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void SimulationRunner::push(Queued q) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(q));
  }
  cv_.notify_all();
}

void SimulationRunner::post(RunnerCommand c) { push(c); }
void SimulationRunner::post(const Jog& jog) { push(jog); }
void SimulationRunner::post_record(const std::string& path) { push(RecordStart{path}); }
void SimulationRunner::post_igtl(std::shared_ptr<IgtlServer> server) {
  push(IgtlAttach{std::move(server)});
}
void SimulationRunner::post_target(const Eigen::Vector3d& target) { push(TargetMove{target}); }
void SimulationRunner::post_obstacle(const guidance::ObstacleSphere& obstacle) { push(obstacle); }
void SimulationRunner::post_assistant(const std::string& method) { push(AssistantChange{method}); }

void SimulationRunner::publish() {
  Published& p = buffer_.write_slot();
  p.snapshot = session_.snapshot();  // same sizes after the first copy: no reallocation
  p.status = session_.status();
  p.running = running_;
  p.real_time_factor = real_time_factor_;
  p.publications = ++publications_;
  if (igtl_) igtl_->publish(igtl_publisher_.frame(session_.scenario(), p.snapshot, p.status));
  buffer_.publish();
}

void SimulationRunner::loop() {
  const double h = session_.scenario().model.solver.time_step;
  rate_wall_ = Clock::now();
  rate_sim_ = session_.snapshot().time;
  double sim_clock = session_.snapshot().time;  // where real time says the simulation should be
  auto last = Clock::now();
  auto last_refresh = last;
  while (!stop_) {
    // commands, between steps
    std::deque<Queued> commands;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      if (queue_.empty() && (!running_ || session_.simulation().paused())) {
        cv_.wait_for(lock, std::chrono::milliseconds(50));
      }
      commands.swap(queue_);
    }
    bool changed = false;
    if (igtl_) {
      // the server's connections and closes go to the Log panel too
      for (const std::string& line : igtl_->take_log()) {
        session_.log("igtl: " + line);
        changed = true;
      }
      // TRANSFORMs received over OpenIGTLink, applied between steps like the commands
      for (const IgtlIncoming& in : igtl_->take_incoming()) {
        const std::string line = apply_igtl(session_, in, &igtl_ignored_);
        if (!line.empty()) session_.log(line);
        changed = true;  // e.g. an external tip pose: the Devices panel counts it
      }
    }
    for (const Queued& q : commands) {
      if (const Jog* jog = std::get_if<Jog>(&q)) {
        session_.jog(jog->translation, jog->rotation);  // takes effect at the next step;
        continue;  // the real-time clock keeps running (jogs arrive every UI frame)
      }
      changed = true;
      if (const IgtlAttach* a = std::get_if<IgtlAttach>(&q)) {
        igtl_ = a->server;
        igtl_publisher_ = IgtlPublisher();
        continue;
      }
      if (const TargetMove* t = std::get_if<TargetMove>(&q)) {
        session_.set_target(t->target);
        continue;
      }
      if (const auto* o = std::get_if<guidance::ObstacleSphere>(&q)) {
        session_.add_obstacle(*o);
        continue;
      }
      if (const RecordStart* r = std::get_if<RecordStart>(&q)) {
        std::string error;
        if (!session_.start_recording(r->path, &error)) session_.log("error: " + error);
        continue;
      }
      if (const AssistantChange* a = std::get_if<AssistantChange>(&q)) {
        session_.set_assistant(a->method, nullptr);  // a failure is in the session's log
        continue;
      }
      switch (std::get<RunnerCommand>(q)) {
        case RunnerCommand::Start: running_ = true; break;
        case RunnerCommand::Pause: running_ = false; break;
        case RunnerCommand::Toggle: running_ = !running_; break;
        case RunnerCommand::Step:
          if (!running_) session_.step();
          break;
        case RunnerCommand::Reset: session_.reset(); break;
        case RunnerCommand::Manual: session_.set_mode(DriveMode::Manual); break;
        case RunnerCommand::Scripted: session_.set_mode(DriveMode::Scripted); break;
        case RunnerCommand::Teleop: session_.set_mode(DriveMode::Teleop); break;
        case RunnerCommand::PedalDown: session_.set_pedal(true); break;
        case RunnerCommand::PedalUp: session_.set_pedal(false); break;
        case RunnerCommand::Assisted: session_.set_mode(DriveMode::Assisted); break;
        case RunnerCommand::Autonomous: session_.set_mode(DriveMode::Autonomous); break;
        case RunnerCommand::ApplySuggestion: session_.apply_suggestion(); break;
        case RunnerCommand::ClearObstacles: session_.clear_obstacles(); break;
        case RunnerCommand::StopRecording: {
          std::string error;
          if (!session_.finish_recording(&error)) session_.log("error: " + error);
          break;
        }
      }
    }
    const auto now = Clock::now();
    const double dt = std::min(std::chrono::duration<double>(now - last).count(), 0.1);
    last = now;
    if (changed) sim_clock = session_.snapshot().time;
    if (!running_ || session_.simulation().paused()) {
      real_time_factor_ = 0.0;
      rate_wall_ = now;
      rate_sim_ = session_.snapshot().time;
      // the device thread keeps ticking: its state and statistics stay live in the panels
      if (session_.devices_threaded() && now - last_refresh >= kDeviceRefresh) {
        session_.refresh_devices();
        last_refresh = now;
        changed = true;
      }
      if (changed) publish();
      continue;
    }
    if (pacing_ == Pacing::RealTime) {
      sim_clock += dt;
      if (session_.snapshot().time + 0.5 * h >= sim_clock) {
        // ahead of real time: sleep until the next step is due (or a command arrives)
        const double wait = session_.snapshot().time + h - sim_clock;
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait_for(lock, std::chrono::duration<double>(std::max(0.0, wait)),
                     [this] { return stop_ || !queue_.empty(); });
        continue;
      }
    }
    session_.step();
    // real-time factor over the wall time since the last measured step (sleeps included)
    const auto after = Clock::now();
    const double wall = std::chrono::duration<double>(after - rate_wall_).count();
    if (wall >= 0.1) {
      const double rate = (session_.snapshot().time - rate_sim_) / wall;
      real_time_factor_ = real_time_factor_ == 0.0 ? rate : 0.7 * real_time_factor_ + 0.3 * rate;
      rate_wall_ = after;
      rate_sim_ = session_.snapshot().time;
    }
    publish();
    if (pacing_ == Pacing::RealTime && sim_clock - session_.snapshot().time > kMaxLagSeconds) {
      sim_clock = session_.snapshot().time;
    }
  }
}

}  // namespace acus::app
