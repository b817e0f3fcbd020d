// qpkin C++17 client: the lockstep datagram tick of a qpkin server (`qpkin serve --udp PORT`
// or `--uds PATH`).
//
// A session is opened over gRPC by whoever owns the robot's configuration (the Python
// `qpkin.client.Client`, a supervisor, ...); this library takes that session's token (the 16
// bytes of `OpenSessionResponse.session_token`, as 32 hex digits) and ticks with it. It has no
// gRPC dependency, only libprotobuf, and does no allocation on the tick path once the vectors
// have their size.
//
// Wire format (qpkin/service/framing.py): request = "QPK1" | token (16 bytes) | ControlRequest,
// reply = "QPK1" | ControlReply. One reply per request, echoing `seq`.
//
//   qpkin::DatagramClient client(qpkin::Endpoint::udp("127.0.0.1", 50052), token_hex);
//   qpkin::Command cmd;
//   if (client.tick(q, cmd) == qpkin::TickResult::kOk) send_to_robot(cmd.qdot);
//
// A tick that gets no reply within the timeout returns kTimeout: hold the robot (zero velocity
// / the last position) and tick again next period; the seq advances, so the server sees a gap
// and answers that next tick with a STATUS_STALE_STATE hold, then resumes. Not thread-safe:
// one client per control thread.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "qpkin/v1/controller.pb.h"

namespace qpkin {

// Where the server's tick socket is.
struct Endpoint {
  enum class Kind { kUdp, kUds };
  Kind kind = Kind::kUdp;
  std::string host;   // UDP: an IPv4 or IPv6 literal
  uint16_t port = 0;  // UDP
  std::string path;   // UDS: the server's socket path

  static Endpoint udp(std::string host, uint16_t port);
  static Endpoint uds(std::string path);
  // "udp://127.0.0.1:50052" or "uds:///run/qpkin/tick.sock"; throws std::invalid_argument.
  static Endpoint parse(const std::string& url);
};

using Token = std::array<uint8_t, 16>;
// 32 hex digits -> 16 bytes; throws std::invalid_argument.
Token token_from_hex(const std::string& hex);

// The reply to one tick.
struct Command {
  uint64_t seq = 0;
  uint64_t tick = 0;
  std::vector<double> qdot;    // rad/s
  std::vector<double> q_next;  // rad; empty: hold where you are
  qpkin::v1::Status status = qpkin::v1::STATUS_UNSPECIFIED;
  std::string message;
  std::string field;
  double solve_time_us = 0.0;
  bool final = false;  // the server ended the stream (shutdown, lease lost): stop ticking
};

enum class TickResult {
  kOk,       // `out` holds the reply to this seq
  kTimeout,  // no reply in time: hold, tick again next period
  kClosed,   // a final reply came earlier: the session is over for this client
};

class DatagramClient {
 public:
  DatagramClient(const Endpoint& endpoint, const Token& token,
                 std::chrono::microseconds timeout = std::chrono::milliseconds(50));
  DatagramClient(const Endpoint& endpoint, const std::string& token_hex,
                 std::chrono::microseconds timeout = std::chrono::milliseconds(50))
      : DatagramClient(endpoint, token_from_hex(token_hex), timeout) {}
  ~DatagramClient();
  DatagramClient(const DatagramClient&) = delete;
  DatagramClient& operator=(const DatagramClient&) = delete;

  // One lockstep tick: send the measured q (rad; qdot in rad/s, optional) and whatever is in
  // `next_request()` (targets), wait for the reply to this seq. The targets are sent once.
  TickResult tick(const std::vector<double>& q, Command& out,
                  const std::vector<double>* qdot = nullptr);
  // The request the next tick sends: add targets here (e.g. add_targets()->mutable_frame()).
  qpkin::v1::ControlRequest& next_request() { return request_; }

  // Busy polling (0, the default: off): after sending, read the socket without blocking for up
  // to `window` before blocking for the rest of the timeout. A blocked thread pays the kernel's
  // wake-up (and, on a VM, a halted vCPU's) when its reply comes; a polling one is running
  // already. It spins the CPU for as long as it waits (docs/service.md, "For the tightest
  // latency"). Negative windows count as 0.
  void set_busy_poll(std::chrono::microseconds window) {
    busy_poll_ = window.count() > 0 ? window : std::chrono::microseconds(0);
  }
  std::chrono::microseconds busy_poll() const { return busy_poll_; }

  uint64_t seq() const { return seq_; }          // the seq of the last tick sent
  uint64_t timeouts() const { return timeouts_; }  // ticks without a reply
  uint64_t discarded() const { return discarded_; }  // late or foreign datagrams ignored

 private:
  void set_timeout(std::chrono::microseconds t);

  int fd_ = -1;
  Token token_{};
  std::chrono::microseconds timeout_;
  std::chrono::microseconds busy_poll_{0};
  uint64_t seq_ = 0;
  uint64_t timeouts_ = 0;
  uint64_t discarded_ = 0;
  bool closed_ = false;
  qpkin::v1::ControlRequest request_;
  qpkin::v1::ControlReply reply_;
  std::vector<uint8_t> send_buf_;
  std::vector<uint8_t> recv_buf_;
};

}  // namespace qpkin
