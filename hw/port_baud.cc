// termios2 with BOTHER for rates without a Bnnn constant (250000 baud, the
// EvoBot's Marlin). Kept apart: <asm/termbits.h> conflicts with <termios.h>.
#include <asm/termbits.h>
#include <sys/ioctl.h>

namespace marangoni::hw::internal {

bool set_custom_baud(int fd, int baud) {
  struct termios2 t {};
  if (ioctl(fd, TCGETS2, &t) != 0) return false;
  t.c_cflag &= ~static_cast<tcflag_t>(CBAUD);
  t.c_cflag |= BOTHER;
  t.c_ispeed = static_cast<speed_t>(baud);
  t.c_ospeed = static_cast<speed_t>(baud);
  return ioctl(fd, TCSETS2, &t) == 0;
}

}  // namespace marangoni::hw::internal
