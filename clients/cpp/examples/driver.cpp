// A paced driver loop on the qpkin datagram tick path (1 kHz by default).
//
//   qpkin_driver --endpoint udp://127.0.0.1:50052 --token <32 hex> --q0 0,0,0,-1.57,0,1.57,0.78
//                [--ticks 5000] [--rate 1000] [--warmup 250]
//                [--circle x,y,z,qw,qx,qy,qz --task tcp --radius 0.1 --period 2.1 --target-dt 0.002]
//                [--log ticks.csv] [--samples rtt.txt] [--phase-us 0]
//                [--busy-poll-us 0] [--spin-pace 0]
//
// Each period: tick(q) -> the command; the "robot" here is ideal (q <- q_next), as a position-
// controlled arm would be. With --circle, every request also carries a frame target moving on a
// horizontal circle through the given pose (and its world-aligned feedforward twist), the same
// target as benchmarks/service.py. The token comes from a session opened over gRPC
// (Python: Client(...).session_token.hex()); --token may also be given as QPKIN_TOKEN.
//
// Prints one JSON line: ticks, timeouts, statuses, and the round-trip percentiles (µs) of
// tick() after the warmup. --log writes one CSV line per tick: seq, status, final, the q sent,
// the target sent (position, quaternion w x y z, twist), qdot and q_next received. --samples
// writes each round trip after the warmup (µs, one per line). --phase-us delays the first tick
// by that much, so that several drivers started together tick at different phases of the period.
// --busy-poll-us N polls for each reply for up to N µs before blocking
// (DatagramClient::set_busy_poll); --spin-pace 1 waits for the next period by spinning instead
// of sleeping, as a driver whose loop never sleeps does (ur_rtde's waitPeriod spins the last
// part of its period): both keep the driver's CPU awake at the cost of spinning it.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "qpkin/client.hpp"

namespace {

std::vector<double> parse_list(const std::string& text) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::stod(item));
  return out;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  double pos = p / 100.0 * static_cast<double>(v.size() - 1);  // numpy's default (linear)
  size_t lo = static_cast<size_t>(std::floor(pos));
  size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

void usage() {
  std::fprintf(stderr,
               "usage: qpkin_driver --endpoint udp://HOST:PORT|uds://PATH --token HEX --q0 a,b,... "
               "[--ticks N] [--rate HZ] [--warmup N] [--timeout-us US] [--circle x,y,z,qw,qx,qy,qz] "
               "[--task NAME] [--radius M] [--period S] [--target-dt S] [--log FILE] [--samples FILE] "
               "[--phase-us US] [--busy-poll-us US] [--spin-pace 0|1]\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> opt = {{"--ticks", "5000"}, {"--rate", "1000"},   {"--warmup", "250"},
                                            {"--task", "tcp"},    {"--radius", "0.1"},  {"--period", "2.1"},
                                            {"--timeout-us", "50000"}, {"--busy-poll-us", "0"},
                                            {"--spin-pace", "0"}};
  if (const char* t = std::getenv("QPKIN_TOKEN")) opt["--token"] = t;
  for (int i = 1; i + 1 < argc; i += 2) opt[argv[i]] = argv[i + 1];
  if (argc % 2 == 0 || !opt.count("--endpoint") || !opt.count("--token") || !opt.count("--q0")) {
    usage();
    return 2;
  }
  const long ticks = std::stol(opt["--ticks"]);
  const double rate = std::stod(opt["--rate"]);
  const long warmup = std::stol(opt["--warmup"]);
  const double target_dt = opt.count("--target-dt") ? std::stod(opt["--target-dt"]) : 1.0 / rate;
  const double radius = std::stod(opt["--radius"]), period = std::stod(opt["--period"]);
  std::vector<double> q = parse_list(opt["--q0"]);
  std::vector<double> center;
  if (opt.count("--circle")) center = parse_list(opt["--circle"]);
  if (!center.empty() && center.size() != 7) {
    std::fprintf(stderr, "--circle needs x,y,z,qw,qx,qy,qz\n");
    return 2;
  }
  FILE* log = opt.count("--log") ? std::fopen(opt["--log"].c_str(), "w") : nullptr;

  qpkin::DatagramClient client(qpkin::Endpoint::parse(opt["--endpoint"]), opt["--token"],
                               std::chrono::microseconds(std::stol(opt["--timeout-us"])));
  client.set_busy_poll(std::chrono::microseconds(std::stol(opt["--busy-poll-us"])));
  const bool spin_pace = opt["--spin-pace"] != "0";
  qpkin::Command cmd;
  std::vector<double> rtt_us;
  rtt_us.reserve(static_cast<size_t>(ticks));
  std::map<int, long> statuses;
  const auto period_ns = std::chrono::nanoseconds(static_cast<long>(1e9 / rate));
  auto next = std::chrono::steady_clock::now();
  if (opt.count("--phase-us")) {
    next += std::chrono::microseconds(std::stol(opt["--phase-us"]));
    std::this_thread::sleep_until(next);
  }
  const double w = 2.0 * M_PI / period;
  long k = 0;
  for (; k < ticks; ++k) {
    double target[13] = {0};
    if (!center.empty()) {  // pose and world-aligned twist of the circle at t = k * target_dt
      const double t = static_cast<double>(k) * target_dt;
      target[0] = center[0] + radius * (std::cos(w * t) - 1.0);
      target[1] = center[1] + radius * std::sin(w * t);
      target[2] = center[2];
      for (int i = 0; i < 4; ++i) target[3 + i] = center[3 + i];
      target[7] = -radius * w * std::sin(w * t);
      target[8] = radius * w * std::cos(w * t);
      auto* frame = client.next_request().add_targets();
      frame->set_task(opt["--task"]);
      auto* f = frame->mutable_frame();
      auto* p = f->mutable_pose()->mutable_position();
      p->set_x(target[0]);
      p->set_y(target[1]);
      p->set_z(target[2]);
      auto* o = f->mutable_pose()->mutable_orientation();
      o->set_w(target[3]);
      o->set_x(target[4]);
      o->set_y(target[5]);
      o->set_z(target[6]);
      auto* lin = f->mutable_twist()->mutable_linear();
      lin->set_x(target[7]);
      lin->set_y(target[8]);
      lin->set_z(0.0);
      f->mutable_twist()->mutable_angular();
      f->mutable_twist()->set_frame(qpkin::v1::TWIST_FRAME_WORLD);
    }
    const std::vector<double> q_sent = q;
    const auto t0 = std::chrono::steady_clock::now();
    qpkin::TickResult r = client.tick(q, cmd);
    const auto t1 = std::chrono::steady_clock::now();
    if (r == qpkin::TickResult::kClosed) break;
    if (k >= warmup) rtt_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    const bool ok = r == qpkin::TickResult::kOk;
    statuses[ok ? static_cast<int>(cmd.status) : -1] += 1;
    if (log != nullptr) {
      std::fprintf(log, "%llu,%d,%d", static_cast<unsigned long long>(client.seq()),
                   ok ? static_cast<int>(cmd.status) : -1, ok && cmd.final ? 1 : 0);
      for (double v : q_sent) std::fprintf(log, ",%.17g", v);
      for (int i = 0; i < 13; ++i) std::fprintf(log, ",%.17g", target[i]);
      if (ok) {
        for (double v : cmd.qdot) std::fprintf(log, ",%.17g", v);
        for (double v : cmd.q_next) std::fprintf(log, ",%.17g", v);
      }
      std::fprintf(log, "\n");
    }
    if (ok && cmd.final) {
      ++k;
      break;
    }
    if (ok && !cmd.q_next.empty()) q = cmd.q_next;  // an ideal position-controlled arm
    next += period_ns;
    if (spin_pace) {
      while (std::chrono::steady_clock::now() < next) {
      }
    } else {
      std::this_thread::sleep_until(next);
    }
  }
  if (log != nullptr) std::fclose(log);
  if (opt.count("--samples")) {
    if (FILE* f = std::fopen(opt["--samples"].c_str(), "w")) {
      for (double v : rtt_us) std::fprintf(f, "%.1f\n", v);
      std::fclose(f);
    }
  }
  std::printf("{\"ticks\": %ld, \"timeouts\": %llu, \"discarded\": %llu, \"statuses\": {", k,
              static_cast<unsigned long long>(client.timeouts()),
              static_cast<unsigned long long>(client.discarded()));
  bool first = true;
  for (auto& [s, n] : statuses) {
    std::printf("%s\"%d\": %ld", first ? "" : ", ", s, n);
    first = false;
  }
  std::printf("}, \"p50_us\": %.1f, \"p99_us\": %.1f, \"p99.9_us\": %.1f, \"max_us\": %.1f}\n",
              percentile(rtt_us, 50), percentile(rtt_us, 99), percentile(rtt_us, 99.9),
              rtt_us.empty() ? 0.0 : *std::max_element(rtt_us.begin(), rtt_us.end()));
  return 0;
}
