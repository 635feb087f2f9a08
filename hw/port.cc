#include "marangoni/hw/port.h"

#include <fcntl.h>
#include <sys/file.h>
#include <poll.h>
#include <pty.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <thread>

namespace marangoni::hw {
namespace internal {
bool set_custom_baud(int fd, int baud);  // termios2 BOTHER (port_baud.cc)
}
namespace {

speed_t standard_speed(int baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 500000: return B500000;
    case 1000000: return B1000000;
    default: return 0;
  }
}

class FdPort final : public Port {
 public:
  FdPort(int fd, std::string name) : fd_(fd), name_(std::move(name)) {}
  ~FdPort() override {
    if (fd_ >= 0) ::close(fd_);
  }
  bool write(std::string_view bytes, std::string* error) override {
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
      if (n > 0) {
        done += std::size_t(n);
        continue;
      }
      if (n < 0 && (errno == EINTR)) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        pollfd p{fd_, POLLOUT, 0};
        if (::poll(&p, 1, 100) <= 0) return fail("write timed out", error);
        continue;
      }
      return fail(std::string("write failed: ") + std::strerror(errno), error);
    }
    return true;
  }
  bool read(std::string* out, Millis timeout, std::string* error) override {
    if (lost_) return fail("the port is lost", error);
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, int(timeout.count()));
    if (r < 0) return errno == EINTR ? true : fail(std::string("poll: ") + std::strerror(errno), error);
    if (r == 0) return true;
    if (p.revents & (POLLHUP | POLLERR | POLLNVAL) && !(p.revents & POLLIN))
      return fail("the device hung up", error);
    char buffer[4096];
    const ssize_t n = ::read(fd_, buffer, sizeof buffer);
    if (n > 0) {
      out->append(buffer, std::size_t(n));
      return true;
    }
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) return true;
    return fail(n == 0 ? "end of file: the device went away" : std::string("read: ") + std::strerror(errno),
                error);
  }
  void discard_input() override {
    if (::isatty(fd_)) ::tcflush(fd_, TCIFLUSH);
    std::string sink, ignored;
    while (!lost_ && read(&sink, Millis(0), &ignored) && !sink.empty()) sink.clear();
  }
  bool lost() const override { return lost_; }
  const std::string& name() const override { return name_; }

 private:
  bool fail(const std::string& what, std::string* error) {
    lost_ = true;
    if (error) *error = name_ + ": " + what;
    return false;
  }
  int fd_;
  std::string name_;
  std::atomic<bool> lost_{false};
};

}  // namespace

std::unique_ptr<Port> port_from_fd(int fd, const std::string& name) {
  const int flags = ::fcntl(fd, F_GETFL);
  ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
  return std::make_unique<FdPort>(fd, name);
}

std::unique_ptr<Port> open_serial(const std::string& path, const SerialOptions& options,
                                  std::string* error) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    *error = path + ": cannot open: " + std::strerror(errno);
    return nullptr;
  }
  // One program per controller: a second sender's bytes (a '!' is a jog
  // cancel GRBL does not report) would go unseen. flock() as other senders
  // (pyserial's exclusive mode) do, and TIOCEXCL against plain opens.
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    *error = path + ": in use by another program (locked)";
    ::close(fd);
    return nullptr;
  }
  termios t{};
  if (::tcgetattr(fd, &t) != 0) {
    *error = path + ": not a serial device: " + std::strerror(errno);
    ::close(fd);
    return nullptr;
  }
  ::cfmakeraw(&t);  // 8 data bits, no parity, raw bytes, no echo
  t.c_cflag &= ~tcflag_t(CSTOPB | CRTSCTS);
  t.c_cflag |= CLOCAL | CREAD;
  t.c_iflag &= ~tcflag_t(IXON | IXOFF | IXANY);
  t.c_cc[VMIN] = 0;
  t.c_cc[VTIME] = 0;
  const speed_t speed = standard_speed(options.baud);
  if (speed != 0) {
    ::cfsetispeed(&t, speed);
    ::cfsetospeed(&t, speed);
  }
  if (::tcsetattr(fd, TCSANOW, &t) != 0) {
    *error = path + ": cannot configure the port: " + std::strerror(errno);
    ::close(fd);
    return nullptr;
  }
  if (speed == 0 && !internal::set_custom_baud(fd, options.baud)) {
    *error = path + ": the device does not take " + std::to_string(options.baud) + " baud";
    ::close(fd);
    return nullptr;
  }
  if (options.reset_on_open && ::isatty(fd)) {
    int bits = TIOCM_DTR;
    ::ioctl(fd, TIOCMBIC, &bits);  // DTR low, then high: the board's reset line
    std::this_thread::sleep_for(Millis(20));
    ::ioctl(fd, TIOCMBIS, &bits);
    ::tcflush(fd, TCIOFLUSH);
  }
  ::ioctl(fd, TIOCEXCL);  // further open()s get EBUSY (root excepted)
  return std::make_unique<FdPort>(fd, path);
}

bool open_pseudo_terminal(PseudoTerminal* pty, std::string* error) {
  int master = -1, slave = -1;
  char name[256] = {0};
  termios raw{};
  ::cfmakeraw(&raw);
  if (::openpty(&master, &slave, name, &raw, nullptr) != 0) {
    *error = std::string("openpty: ") + std::strerror(errno);
    return false;
  }
  ::close(slave);  // the driver opens the device side by its path
  const int flags = ::fcntl(master, F_GETFL);
  ::fcntl(master, F_SETFL, flags | O_NONBLOCK);
  pty->master = master;
  pty->device = name;
  return true;
}

}  // namespace marangoni::hw
