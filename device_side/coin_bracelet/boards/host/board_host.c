/*
 * Coin-bracelet firmware, board "host": the portable core on a POSIX pseudo-terminal.
 *
 * It opens a pty, prints "PTY <path>" on stdout (the port to give the backend as its url),
 * and then serves the protocol on it; time comes from CLOCK_MONOTONIC, the "motor" is a
 * level printed on stdout. This is how CI runs the real firmware logic as a process.
 *
 * stdout, one line each (times in s of CLOCK_MONOTONIC, the clock Python's
 * time.monotonic() reads on Linux):
 *   PTY <path>
 *   EV <t> <intensity|pulse|play|append|stop|watchdog> seq=<n> level=<l> start=<t0> pulses=<s>:<d>:<l>,...
 *   PWM <t> <level>          the pin's duty level changed
 *   TX <t> <seq> <type>      a reply frame went out (after its EV lines)
 *   RXERR <t>                a bad stretch of received bytes was dropped
 *
 * Options: --watchdog-ms N (0 = off; default COIN_WATCHDOG_MS), --model S, --firmware S,
 * --serial S, --quiet (no trace). SIGUSR1 toggles a simulated MOTOR_FAULT; SIGTERM/SIGINT
 * turn the motor off and exit 0.
 */
#define _XOPEN_SOURCE 700
#define _DEFAULT_SOURCE

#include "coin_core.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#ifndef COIN_FIRMWARE_VERSION
#define COIN_FIRMWARE_VERSION "1.0.0"
#endif

static volatile sig_atomic_t g_stop = 0;
static volatile sig_atomic_t g_fault = 0;
static int g_master = -1;
static int g_trace = 1;

static void on_stop(int sig)
{
    (void)sig;
    g_stop = 1;
}

static void on_fault(int sig)
{
    (void)sig;
    g_fault = !g_fault;
}

static uint64_t mono_ms64(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000u + (uint64_t)(ts.tv_nsec / 1000000L);
}

/* a core time (32-bit ms) as seconds of CLOCK_MONOTONIC: it lies at most 2^31 ms back */
static double as_seconds(uint32_t t_ms)
{
    uint64_t now = mono_ms64();
    uint32_t back = (uint32_t)now - t_ms;
    return (double)(now - back) / 1000.0;
}

static void board_write(void *ctx, const uint8_t *data, uint16_t n)
{
    (void)ctx;
    while (n > 0) {
        ssize_t k = write(g_master, data, n);
        if (k < 0) {
            if (errno == EINTR) {
                continue;
            }
            return; /* EAGAIN: nobody reads and the pty is full; else gone: the reply is lost */
        }
        data += k;
        n = (uint16_t)(n - (uint16_t)k);
    }
}

static void board_pwm(void *ctx, uint8_t level)
{
    (void)ctx;
    (void)level; /* the level is traced by the core's PWM event */
}

static uint8_t board_fault(void *ctx)
{
    (void)ctx;
    return g_fault ? COIN_ERR_MOTOR_FAULT : 0;
}

static const char *event_name(coin_event_kind_t k)
{
    switch (k) {
    case COIN_EV_INTENSITY: return "intensity";
    case COIN_EV_PULSE: return "pulse";
    case COIN_EV_PLAY: return "play";
    case COIN_EV_APPEND: return "append";
    case COIN_EV_STOP: return "stop";
    case COIN_EV_WATCHDOG: return "watchdog";
    default: return "?";
    }
}

static void board_event(void *ctx, const coin_event_t *ev)
{
    uint8_t i;
    (void)ctx;
    if (!g_trace) {
        return;
    }
    switch (ev->kind) {
    case COIN_EV_PWM:
        printf("PWM %.3f %u\n", as_seconds(ev->t_ms), (unsigned)ev->level);
        break;
    case COIN_EV_REPLY:
        printf("TX %.3f %u %u\n", as_seconds(ev->t_ms), (unsigned)ev->seq, (unsigned)ev->level);
        break;
    case COIN_EV_RX_ERROR:
        printf("RXERR %.3f\n", as_seconds(ev->t_ms));
        break;
    default:
        printf("EV %.3f %s seq=%u level=%u start=%.3f pulses=", as_seconds(ev->t_ms), event_name(ev->kind),
               (unsigned)ev->seq, (unsigned)ev->level, as_seconds(ev->list_start_ms));
        for (i = 0; i < ev->count; i++) {
            printf("%s%u:%u:%u", i ? "," : "", (unsigned)ev->pulses[i].start_ms,
                   (unsigned)ev->pulses[i].duration_ms, (unsigned)ev->pulses[i].level);
        }
        printf("\n");
        break;
    }
    fflush(stdout);
}

static int usage(const char *argv0)
{
    fprintf(stderr, "usage: %s [--watchdog-ms N] [--model S] [--firmware S] [--serial S] [--quiet]\n", argv0);
    return 2;
}

int main(int argc, char **argv)
{
    coin_io_t io;
    coin_core_t core;
    struct termios raw;
    const char *slave_name;
    long watchdog = (long)COIN_WATCHDOG_MS;
    int slave, i;
    struct sigaction sa;

    memset(&io, 0, sizeof io);
    io.write = board_write;
    io.pwm = board_pwm;
    io.fault = board_fault;
    io.event = board_event;
    io.model = "coin-bracelet-host";
    io.firmware = COIN_FIRMWARE_VERSION;
    io.serial = "HOST-0001";
    for (i = 1; i < argc; i++) {
        char *end = 0;
        if (strcmp(argv[i], "--quiet") == 0) {
            g_trace = 0;
        } else if (i + 1 < argc && strcmp(argv[i], "--watchdog-ms") == 0) {
            errno = 0;
            watchdog = strtol(argv[++i], &end, 10);
            if (errno != 0 || end == argv[i] || *end != '\0' || watchdog < 0 || watchdog > 3600000L) {
                fprintf(stderr, "--watchdog-ms must be an integer in [0, 3600000], got %s\n", argv[i]);
                return 2;
            }
        } else if (i + 1 < argc && strcmp(argv[i], "--model") == 0) {
            io.model = argv[++i];
        } else if (i + 1 < argc && strcmp(argv[i], "--firmware") == 0) {
            io.firmware = argv[++i];
        } else if (i + 1 < argc && strcmp(argv[i], "--serial") == 0) {
            io.serial = argv[++i];
        } else {
            return usage(argv[0]);
        }
    }
    if (strlen(io.model) + strlen(io.firmware) + strlen(io.serial) + 2u > COIN_MAX_ID_TEXT) {
        fprintf(stderr, "model, firmware and serial must total at most %u bytes with their 2 separators\n",
                (unsigned)COIN_MAX_ID_TEXT);
        return 2;
    }

    g_master = posix_openpt(O_RDWR | O_NOCTTY);
    if (g_master < 0 || grantpt(g_master) != 0 || unlockpt(g_master) != 0
        || (slave_name = ptsname(g_master)) == NULL) {
        perror("coin_bracelet: cannot open a pty");
        return 1;
    }
    /* hold the slave open ourselves: with no slave open the master reports POLLHUP for ever */
    slave = open(slave_name, O_RDWR | O_NOCTTY);
    if (slave < 0 || tcgetattr(slave, &raw) != 0) {
        perror("coin_bracelet: cannot open the pty slave");
        return 1;
    }
    cfmakeraw(&raw);
    tcsetattr(slave, TCSANOW, &raw);
    fcntl(g_master, F_SETFL, fcntl(g_master, F_GETFL) | O_NONBLOCK); /* never block on a full pty */

    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_stop;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    sa.sa_handler = on_fault;
    sigaction(SIGUSR1, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    setvbuf(stdout, NULL, _IOLBF, 0);
    printf("PTY %s\n", slave_name);
    fflush(stdout);

    coin_init(&core, &io, (uint32_t)mono_ms64());
    core.watchdog_ms = (uint32_t)watchdog;
    while (!g_stop) {
        struct pollfd pfd;
        uint8_t buf[256];
        uint32_t now = (uint32_t)mono_ms64();
        uint32_t wait = coin_wait_ms(&core, now);
        int timeout = wait > 1000u ? 1000 : (int)wait;
        pfd.fd = g_master;
        pfd.events = POLLIN;
        pfd.revents = 0;
        if (poll(&pfd, 1, timeout) > 0 && (pfd.revents & POLLIN)) {
            ssize_t n = read(g_master, buf, sizeof buf);
            if (n > 0) {
                coin_feed(&core, buf, (uint16_t)n, (uint32_t)mono_ms64());
            }
        }
        coin_tick(&core, (uint32_t)mono_ms64());
    }
    coin_tick(&core, (uint32_t)mono_ms64());
    board_pwm(NULL, 0);
    if (g_trace) {
        printf("PWM %.3f 0\n", (double)mono_ms64() / 1000.0);
    }
    close(slave);
    close(g_master);
    return 0;
}
