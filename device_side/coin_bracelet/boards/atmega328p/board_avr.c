/*
 * Coin-bracelet firmware, board "atmega328p" (Arduino Uno / Nano / Pro Mini 5 V at 16 MHz),
 * avr-libc, no Arduino core.
 *
 *   UART0 (PD0 RX, PD1 TX) 8N1 at COIN_BAUD (115200): RX interrupt into a 64-byte ring,
 *     TX polled (a reply is at most 57 bytes, 5 ms at 115200).
 *   Timer0 CTC at 1 kHz: the millisecond counter.
 *   Timer2 fast PWM on OC2B = PD3 (Arduino pin D3), 62.5 kHz (inaudible): the motor
 *     driver's input. Level 255 is constantly high; level 0 disconnects the compare output
 *     and holds PD3 low (fast PWM at OCR 0 would still give a one-clock spike per period).
 *   Optional fault input (build with -DCOIN_FAULT_PIN_PD4): PD4 low = driver fault
 *     (MOTOR_FAULT), with the internal pull-up.                                [verify]
 *   Between interrupts the CPU idles (SLEEP_MODE_IDLE: timers and UART keep running).
 *   The AVR hardware watchdog (120 ms) resets the MCU if the main loop ever hangs; the
 *     reset leaves PD3 an input, so the motor is off.
 */
#include "coin_core.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/atomic.h>

#ifndef COIN_BAUD
#define COIN_BAUD 115200UL
#endif
#define BAUD COIN_BAUD
#define BAUD_TOL 3 /* 115200 from 16 MHz with U2X: +2.1 %, within what the FTDI/CH340 takes */
#include <util/setbaud.h>

#ifndef COIN_MODEL
#define COIN_MODEL "coin-bracelet-328p"
#endif
#ifndef COIN_FIRMWARE_VERSION
#define COIN_FIRMWARE_VERSION "1.0.0"
#endif
#ifndef COIN_SERIAL
#define COIN_SERIAL "CB-0001" /* per bracelet: build with -DCOIN_SERIAL='"CB-0002"' */
#endif

#define RX_RING 64u /* power of two */

static volatile uint8_t rx_ring[RX_RING];
static volatile uint8_t rx_head, rx_tail;
static volatile uint8_t rx_overruns;
static volatile uint32_t ms_counter;

ISR(USART_RX_vect)
{
    uint8_t b = UDR0;
    uint8_t next = (uint8_t)((rx_head + 1u) & (RX_RING - 1u));
    if (next == rx_tail) {
        rx_overruns++; /* dropped: the frame's CRC then fails and the host retries */
        return;
    }
    rx_ring[rx_head] = b;
    rx_head = next;
}

ISR(TIMER0_COMPA_vect)
{
    ms_counter++;
}

static uint32_t millis(void)
{
    uint32_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { t = ms_counter; }
    return t;
}

static void board_write(void *ctx, const uint8_t *data, uint16_t n)
{
    (void)ctx;
    while (n--) {
        while (!(UCSR0A & (1 << UDRE0))) {
        }
        UDR0 = *data++;
    }
}

static void board_pwm(void *ctx, uint8_t level)
{
    (void)ctx;
    if (level == 0) {
        TCCR2A &= (uint8_t)~(1 << COM2B1); /* compare output off: a plain low pin, no glitch */
        PORTD &= (uint8_t)~(1 << PD3);
        OCR2B = 0; /* not needed by the pin; keeps OCR2B = the level (simavr traces it) */
    } else {
        OCR2B = level;
        TCCR2A |= (1 << COM2B1);
    }
}

#ifdef COIN_FAULT_PIN_PD4
static uint8_t board_fault(void *ctx)
{
    (void)ctx;
    return (PIND & (1 << PD4)) ? 0 : COIN_ERR_MOTOR_FAULT;
}
#endif

static void board_init(void)
{
    /* motor pin first: output, low */
    PORTD &= (uint8_t)~(1 << PD3);
    DDRD |= (1 << PD3);
#ifdef COIN_FAULT_PIN_PD4
    DDRD &= (uint8_t)~(1 << PD4);
    PORTD |= (1 << PD4);
#endif
    /* Timer2: fast PWM (WGM21:0 = 3, TOP 0xFF), no prescaler: 16 MHz / 256 = 62.5 kHz */
    TCCR2A = (1 << WGM21) | (1 << WGM20);
    TCCR2B = (1 << CS20);
    OCR2B = 0;
    /* Timer0: CTC, /64, OCR0A 249: 16 MHz / 64 / 250 = 1 kHz */
    TCCR0A = (1 << WGM01);
    TCCR0B = (1 << CS01) | (1 << CS00);
    OCR0A = (uint8_t)(F_CPU / 64UL / 1000UL - 1UL);
    TIMSK0 = (1 << OCIE0A);
    /* UART0 8N1 */
    UBRR0H = UBRRH_VALUE;
    UBRR0L = UBRRL_VALUE;
#if USE_2X
    UCSR0A |= (1 << U2X0);
#else
    UCSR0A &= (uint8_t)~(1 << U2X0);
#endif
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
}

static coin_io_t io;
static coin_core_t core;

int main(void)
{
    MCUSR &= (uint8_t)~(1 << WDRF); /* a watchdog reset must not leave the watchdog running */
    wdt_disable();
    board_init();
    io.write = board_write;
    io.pwm = board_pwm;
#ifdef COIN_FAULT_PIN_PD4
    io.fault = board_fault;
#endif
    io.model = COIN_MODEL;
    io.firmware = COIN_FIRMWARE_VERSION;
    io.serial = COIN_SERIAL;
    sei();
    coin_init(&core, &io, millis());
    wdt_enable(WDTO_120MS);
    for (;;) {
        uint8_t chunk[16];
        uint8_t n = 0;
        wdt_reset();
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
            while (rx_tail != rx_head && n < sizeof chunk) {
                chunk[n++] = rx_ring[rx_tail];
                rx_tail = (uint8_t)((rx_tail + 1u) & (RX_RING - 1u));
            }
        }
        if (n) {
            coin_feed(&core, chunk, n, millis());
        }
        coin_tick(&core, millis());
        /* idle until the next interrupt (the 1 kHz tick or a received byte): saves the
         * battery, and lets simavr sleep instead of spinning. cli / check / sei+sleep: a byte
         * arriving in between still wakes us (sei's next instruction runs before any ISR). */
        set_sleep_mode(SLEEP_MODE_IDLE);
        cli();
        if (rx_tail == rx_head) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
