/*
 * Run the ATmega328P image of the coin-bracelet firmware in simavr, its UART0 on a pty.
 *
 *   coin_simavr build/avr/coin_bracelet.elf
 *
 * prints "PTY <path>" on stdout once the pty exists; give that path to the backend as its
 * url. The simulated CPU idles between interrupts (the firmware sleeps), and simavr then
 * sleeps in real time, so the firmware's millisecond clock follows the wall clock roughly.
 * SIGTERM/SIGINT end it.
 */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "uart_pty.h"

static volatile sig_atomic_t g_stop = 0;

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
