// qpkin C++ datagram client (see include/qpkin/client.hpp).
#include "qpkin/client.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <system_error>

namespace qpkin {
namespace {

constexpr char kMagic[4] = {'Q', 'P', 'K', '1'};
constexpr size_t kHeader = sizeof(kMagic) + 16;
constexpr size_t kMaxReply = 65507;

[[noreturn]] void fail(const char* what) {
  throw std::system_error(errno, std::generic_category(), what);
}

double monotonic_s() {
  using namespace std::chrono;
  return duration<double>(steady_clock::now().time_since_epoch()).count();
}

int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace

Endpoint Endpoint::udp(std::string host, uint16_t port) {
  Endpoint e;
  e.kind = Kind::kUdp;
  e.host = std::move(host);
  e.port = port;
  return e;
}

Endpoint Endpoint::uds(std::string path) {
  Endpoint e;
  e.kind = Kind::kUds;
  e.path = std::move(path);
  return e;
}

Endpoint Endpoint::parse(const std::string& url) {
  if (url.rfind("uds://", 0) == 0) return uds(url.substr(6));
  if (url.rfind("udp://", 0) == 0) {
    std::string rest = url.substr(6);
    size_t colon = rest.rfind(':');
    if (colon == std::string::npos) throw std::invalid_argument("udp endpoint needs host:port: " + url);
    std::string host = rest.substr(0, colon);
    if (host.size() > 1 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
    int port = std::stoi(rest.substr(colon + 1));
    if (port <= 0 || port > 65535) throw std::invalid_argument("udp port out of range: " + url);
    return udp(host, static_cast<uint16_t>(port));
  }
  throw std::invalid_argument("endpoint must start with udp:// or uds://: " + url);
}

Token token_from_hex(const std::string& hex) {
  Token t{};
  if (hex.size() != 2 * t.size()) throw std::invalid_argument("token: expected 32 hex digits");
  for (size_t i = 0; i < t.size(); ++i) {
    int hi = hex_digit(hex[2 * i]), lo = hex_digit(hex[2 * i + 1]);
    if (hi < 0 || lo < 0) throw std::invalid_argument("token: not a hex digit");
    t[i] = static_cast<uint8_t>(hi * 16 + lo);
  }
  return t;
}

DatagramClient::DatagramClient(const Endpoint& endpoint, const Token& token, std::chrono::microseconds timeout)
    : token_(token), timeout_(timeout), send_buf_(kHeader), recv_buf_(kMaxReply) {
  if (endpoint.kind == Endpoint::Kind::kUdp) {
    sockaddr_storage addr{};
    socklen_t len = 0;
    auto* v4 = reinterpret_cast<sockaddr_in*>(&addr);
    auto* v6 = reinterpret_cast<sockaddr_in6*>(&addr);
    if (inet_pton(AF_INET, endpoint.host.c_str(), &v4->sin_addr) == 1) {
      v4->sin_family = AF_INET;
      v4->sin_port = htons(endpoint.port);
      len = sizeof(*v4);
    } else if (inet_pton(AF_INET6, endpoint.host.c_str(), &v6->sin6_addr) == 1) {
      v6->sin6_family = AF_INET6;
      v6->sin6_port = htons(endpoint.port);
      len = sizeof(*v6);
    } else {
      throw std::invalid_argument("udp host must be an IP literal: " + endpoint.host);
    }
    fd_ = ::socket(addr.ss_family, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) fail("socket");
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&addr), len) != 0) fail("connect");
  } else {
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    if (endpoint.path.size() >= sizeof(addr.sun_path)) throw std::invalid_argument("uds path too long");
    std::memcpy(addr.sun_path, endpoint.path.c_str(), endpoint.path.size() + 1);
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) fail("socket");
    sa_family_t family = AF_UNIX;  // Linux autobind: an abstract address the server can answer
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&family), sizeof(family)) != 0) fail("bind");
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) fail("connect");
  }
  std::memcpy(send_buf_.data(), kMagic, sizeof(kMagic));
  std::memcpy(send_buf_.data() + sizeof(kMagic), token_.data(), token_.size());
  set_timeout(timeout_);
}

DatagramClient::~DatagramClient() {
  if (fd_ >= 0) ::close(fd_);
}

void DatagramClient::set_timeout(std::chrono::microseconds t) {
  if (t.count() < 1) t = std::chrono::microseconds(1);
  timeval tv{};
  tv.tv_sec = static_cast<time_t>(t.count() / 1000000);
  tv.tv_usec = static_cast<suseconds_t>(t.count() % 1000000);
  if (::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv)) != 0) fail("setsockopt SO_RCVTIMEO");
}

TickResult DatagramClient::tick(const std::vector<double>& q, Command& out, const std::vector<double>* qdot) {
  if (closed_) return TickResult::kClosed;
  ++seq_;
  request_.set_seq(seq_);
  request_.set_timestamp_s(monotonic_s());
  request_.clear_q();
  for (double v : q) request_.add_q(v);
  request_.clear_qdot();
  if (qdot != nullptr)
    for (double v : *qdot) request_.add_qdot(v);
  const size_t body = request_.ByteSizeLong();
  if (send_buf_.size() < kHeader + body) send_buf_.resize(kHeader + body);
  request_.SerializeWithCachedSizesToArray(send_buf_.data() + kHeader);
  request_.clear_targets();  // targets are latest-value: sent once
  if (::send(fd_, send_buf_.data(), kHeader + body, 0) < 0) {
    ++timeouts_;  // e.g. ECONNREFUSED after an ICMP error: as good as lost
    return TickResult::kTimeout;
  }
  const auto deadline = std::chrono::steady_clock::now() + timeout_;
  bool shortened = false;
  TickResult result = TickResult::kTimeout;
  for (;;) {
    ssize_t n = -1;
    bool polled = false;
    if (busy_poll_.count() > 0) {  // spin until a datagram, the poll window or the deadline
      const auto poll_end = std::min(deadline, std::chrono::steady_clock::now() + busy_poll_);
      do {
        n = ::recv(fd_, recv_buf_.data(), recv_buf_.size(), MSG_DONTWAIT);
      } while (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK) && std::chrono::steady_clock::now() < poll_end);
      polled = n >= 0 || errno == EINTR || errno == ECONNREFUSED;
      if (!polled) {  // nothing within the window: block for what is left of the timeout
        auto left = std::chrono::duration_cast<std::chrono::microseconds>(deadline - std::chrono::steady_clock::now());
        if (left.count() <= 0) break;
        set_timeout(left);
        shortened = true;
      }
    }
    if (!polled) n = ::recv(fd_, recv_buf_.data(), recv_buf_.size(), 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != ECONNREFUSED) fail("recv");
      break;  // timed out
    }
    bool ok = static_cast<size_t>(n) >= sizeof(kMagic) && std::memcmp(recv_buf_.data(), kMagic, 4) == 0 &&
              reply_.ParseFromArray(recv_buf_.data() + sizeof(kMagic), static_cast<int>(n - sizeof(kMagic)));
    if (ok && (reply_.seq() == seq_ || reply_.final())) {
      result = TickResult::kOk;
      break;
    }
    ++discarded_;  // a late reply to an earlier seq, or not a reply at all
    auto left = std::chrono::duration_cast<std::chrono::microseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    set_timeout(left);
    shortened = true;
  }
  if (shortened) set_timeout(timeout_);
  if (result == TickResult::kTimeout) {
    ++timeouts_;
    return result;
  }
  out.seq = reply_.seq();
  out.tick = reply_.tick();
  out.qdot.assign(reply_.qdot().begin(), reply_.qdot().end());
  out.q_next.assign(reply_.q_next().begin(), reply_.q_next().end());
  out.status = reply_.status();
  out.message = reply_.message();
  out.field = reply_.field();
  out.solve_time_us = reply_.solve_time_us();
  out.final = reply_.final();
  if (out.final) closed_ = true;
  return TickResult::kOk;
}

}  // namespace qpkin
