/*
 * Run the ATmega328P image of the coin-bracelet firmware in simavr, its UART0 on a pty.
 *
 *   coin_simavr build/avr/coin_bracelet.elf
 *
 * prints "PTY <path>" on stdout once the pty exists; give that path to the backend as its
 * url. The simulated CPU idles between interrupts (the firmware sleeps); while it sleeps the
 * runner waits until the wall clock has caught up with the simulated one (never more), so the
 * firmware's millisecond clock follows real time without piling up oversleep on a loaded host.
 * Each write of the motor's compare register (Timer2 OCR2B: the firmware writes it for every
 * level change, 0 included) is printed as "PWM <t> <level>", t in s of *simulated* time
 * (CPU cycles / clock frequency), so the pin's timing is exact whatever the host's load.
 * SIGTERM/SIGINT end it.
 */
#define _POSIX_C_SOURCE 200809L
#include <signal.h>
#include <stdio.h>
#include <time.h>
#include <stdlib.h>
#include <string.h>

#include "avr_timer.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_io.h"
#include "uart_pty.h"

static volatile sig_atomic_t g_stop = 0;
static avr_t *g_avr;
static double g_wall0;

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* simavr's sleep hook: the CPU sleeps `how_long` cycles; wait only as long as the simulated
 * clock would then be ahead of the wall clock */
static void sleep_realtime(avr_t *avr, avr_cycle_count_t how_long)
{
    double sim = (double)(avr->cycle + how_long) / (double)avr->frequency;
    double ahead = sim - (wall_now() - g_wall0);
    if (ahead > 0.0002) {
        struct timespec ts;
        ts.tv_sec = (time_t)ahead;
        ts.tv_nsec = (long)((ahead - (double)ts.tv_sec) * 1e9);
        nanosleep(&ts, NULL);
    }
}
static int g_level = -1;

static void on_pwm(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if ((int)value != g_level) {
        g_level = (int)value;
        printf("PWM %.6f %u\n", (double)g_avr->cycle / (double)g_avr->frequency, (unsigned)value);
        fflush(stdout);
    }
}

static void on_stop(int sig)
{
    (void)sig;
    g_stop = 1;
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    avr_t *avr;
    static uart_pty_t pty;
    int state = cpu_Running;

    if (argc != 2) {
        fprintf(stderr, "usage: %s coin_bracelet.elf\n", argv[0]);
        return 2;
    }
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "coin_simavr: cannot read %s\n", argv[1]);
        return 1;
    }
    if (fw.mmcu[0] == '\0') {
        strcpy(fw.mmcu, "atmega328p");
    }
    if (fw.frequency == 0) {
        fw.frequency = 16000000u;
    }
    avr = avr_make_mcu_by_name(fw.mmcu);
    if (avr == NULL) {
        fprintf(stderr, "coin_simavr: simavr has no MCU %s\n", fw.mmcu);
        return 1;
    }
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    g_avr = avr;
    avr->sleep = sleep_realtime;
    g_wall0 = wall_now() - (double)avr->cycle / (double)avr->frequency;
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TIMER_GETIRQ('2'), TIMER_IRQ_OUT_PWM1), on_pwm, NULL);
    uart_pty_init(avr, &pty);
    uart_pty_connect(&pty, '0');
    signal(SIGTERM, on_stop);
    signal(SIGINT, on_stop);
    printf("PTY %s\n", pty.pty.slavename);
    fflush(stdout);
    while (!g_stop && state != cpu_Done && state != cpu_Crashed) {
        state = avr_run(avr);
    }
    /* no uart_pty_stop(): it interrupts its thread with SIGINT (our handler here) and then
     * joins it, which can wait for ever; the pty closes with the process anyway */
    if (state == cpu_Crashed) {
        fprintf(stderr, "coin_simavr: the firmware crashed\n");
        return 1;
    }
    return 0;
}
