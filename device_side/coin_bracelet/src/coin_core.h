/*
 * Coin-motor bracelet firmware: the portable core (C99, no malloc, no hardware access).
 *
 * It implements the bracelet side of the semgpbd coin-bracelet protocol, version 1
 * (docs/protocols/coin-bracelet.md; the reference is the docstring of
 * plugins/semgpbd_vibro/coin_protocol.py): frame parser with resynchronisation, CRC-8,
 * ACK/NACK, the pulse-list scheduler, IDENTIFY, and a watchdog that turns a continuous
 * vibration off when the host has been silent for `watchdog_ms` (a pulse list ends by itself).
 *
 * A board supplies three things through coin_io_t: write bytes to the UART, set the PWM
 * level of the motor pin, and (optionally) report a hardware fault and trace events. Time
 * is passed in by the board as a free-running millisecond counter (wraps at 2^32).
 *
 * Use:   coin_init(&core, &io, now);   then, from the main loop,
 *        coin_feed(&core, bytes, n, now) for every received byte chunk, and
 *        coin_tick(&core, now) at least once per millisecond (or when coin_wait_ms says).
 */
#ifndef COIN_CORE_H
#define COIN_CORE_H

#include <stdint.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define COIN_SYNC 0xA5u
#define COIN_PROTOCOL_VERSION 1u
#define COIN_QUEUE_CAPACITY 64u
#define COIN_MAX_PULSES_PER_FRAME 16u
#define COIN_MAX_ID_TEXT 48u

/* commands (host -> bracelet) */
#define COIN_CMD_SET_INTENSITY 0x01u
#define COIN_CMD_PULSE 0x02u
#define COIN_CMD_PLAY 0x03u
#define COIN_CMD_STOP 0x04u
#define COIN_CMD_IDENTIFY 0x05u
/* replies (bracelet -> host) */
#define COIN_REPLY_ACK 0x80u
#define COIN_REPLY_NACK 0x81u
#define COIN_FLAG_APPEND 0x01u

/* NACK error codes */
#define COIN_ERR_BAD_CHECKSUM 0x01u /* defined by the protocol, never sent (see .c) */
#define COIN_ERR_UNKNOWN_COMMAND 0x02u
#define COIN_ERR_BAD_LENGTH 0x03u
#define COIN_ERR_BAD_VALUE 0x04u
#define COIN_ERR_QUEUE_FULL 0x05u
#define COIN_ERR_MOTOR_FAULT 0x06u
#define COIN_ERR_LOW_BATTERY 0x07u
#define COIN_ERR_OVERHEAT 0x08u

/* default host-silence watchdog (ms); a board may set core.watchdog_ms (0 = off) */
#ifndef COIN_WATCHDOG_MS
#define COIN_WATCHDOG_MS 5000u
#endif

/* the whole largest frame: SYNC SEQ TYPE LEN, 255 payload bytes, CRC */
#define COIN_RX_BUF (4u + 255u + 1u)

/* what happened, for a board's trace (host build: printed for the test harness) */
typedef enum {
    COIN_EV_INTENSITY = 1, /* continuous level */
    COIN_EV_PULSE,         /* new list of one pulse from PULSE */
    COIN_EV_PLAY,          /* new pulse list */
    COIN_EV_APPEND,        /* pulses appended to the running list */
    COIN_EV_STOP,          /* motor off, list cleared (STOP, or PLAY with count 0) */
    COIN_EV_WATCHDOG,      /* host silent for watchdog_ms during SET_INTENSITY > 0: motor off */
    COIN_EV_PWM,           /* the PWM level on the pin changed (level) */
    COIN_EV_REPLY,         /* a reply frame was written (seq, level = reply type) */
    COIN_EV_RX_ERROR       /* a received stretch was dropped (bad CRC, garbage) */
} coin_event_kind_t;

typedef struct {
    uint16_t start_ms;    /* relative to the start of the list */
    uint16_t duration_ms;
    uint8_t level;        /* 0..255 */
} coin_pulse_t;

typedef struct {
    coin_event_kind_t kind;
    uint32_t t_ms;            /* board milliseconds */
    uint8_t seq;
    uint8_t level;
    uint32_t list_start_ms;   /* PLAY/APPEND/PULSE: when the list started */
    const coin_pulse_t *pulses; /* PLAY/APPEND/PULSE: the pulses this command added */
    uint8_t count;
} coin_event_t;

typedef struct {
    /* write n bytes to the host (blocking is fine: at most 58 bytes per reply) */
    void (*write)(void *ctx, const uint8_t *data, uint16_t n);
    /* set the motor PWM level (0 = off .. 255 = full) */
    void (*pwm)(void *ctx, uint8_t level);
    /* optional: 0, or a NACK code (MOTOR_FAULT, LOW_BATTERY, OVERHEAT) that refuses motor
     * commands (SET_INTENSITY > 0, PULSE, PLAY with pulses) while it lasts */
    uint8_t (*fault)(void *ctx);
    /* optional: trace */
    void (*event)(void *ctx, const coin_event_t *ev);
    void *ctx;
    /* IDENTIFY strings (ASCII without NUL, at most 48 bytes with the two separators) */
    const char *model;
    const char *firmware;
    const char *serial;
} coin_io_t;

typedef struct {
    const coin_io_t *io;
    /* receiver: a linear buffer scanned like the host's decoder (drop one SYNC, rescan) */
    uint8_t rx[COIN_RX_BUF];
    uint16_t rx_len;
    uint8_t rx_skipping; /* inside a bad stretch already counted */
    /* motor */
    uint8_t mode;        /* 0 off, 1 continuous, 2 pulse list */
    uint8_t level;       /* continuous level */
    uint8_t out;         /* level currently on the pin */
    coin_pulse_t list[COIN_QUEUE_CAPACITY];
    uint8_t list_count;
    uint8_t list_pos;    /* first pulse not yet over */
    uint32_t list_start;
    uint8_t appendable;  /* the list was started by PLAY (APPEND may extend it) */
    /* watchdog */
    uint32_t watchdog_ms;
    uint32_t last_rx;    /* time of the last good frame */
    /* counters */
    uint16_t rx_errors;
    uint16_t frames;
} coin_core_t;

uint8_t coin_crc8(const uint8_t *data, size_t n);
uint8_t coin_crc8_update(uint8_t crc, uint8_t byte);

void coin_init(coin_core_t *core, const coin_io_t *io, uint32_t now_ms);
/* hand over received bytes; frames are answered and executed at once */
void coin_feed(coin_core_t *core, const uint8_t *data, uint16_t n, uint32_t now_ms);
/* run the scheduler and the watchdog; sets the PWM level */
void coin_tick(coin_core_t *core, uint32_t now_ms);
/* ms until the output or the watchdog may next change (UINT32_MAX: nothing pending); a
 * board with a fault input ticks often enough for it on its own (it is not counted here) */
uint32_t coin_wait_ms(const coin_core_t *core, uint32_t now_ms);

#ifdef __cplusplus
}
#endif
#endif
