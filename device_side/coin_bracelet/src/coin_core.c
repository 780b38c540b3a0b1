/*
 * Coin-motor bracelet firmware: the portable core. See coin_core.h and
 * docs/protocols/coin-bracelet.md for the protocol; comments here say only how.
 */
#include "coin_core.h"

#include <string.h>

/* CRC-8, polynomial x^8+x^2+x+1 (0x07), init 0x00, no reflection, no final XOR
 * ("CRC-8/SMBUS" in the CRC catalogue; check value crc8("123456789") = 0xF4).
 * Bitwise on purpose: 256 bytes of table would cost an eighth of the ATmega328P's RAM
 * (or flash reads through pgm_read_byte), and 8 shifts per byte at 16 MHz are < 1 us. */
uint8_t coin_crc8_update(uint8_t crc, uint8_t byte)
{
    uint8_t i;
    crc ^= byte;
    for (i = 0; i < 8; i++) {
        crc = (uint8_t)((crc & 0x80u) ? ((unsigned)crc << 1) ^ 0x07u : (unsigned)crc << 1);
    }
    return crc;
}

uint8_t coin_crc8(const uint8_t *data, size_t n)
{
    uint8_t crc = 0;
    size_t i;
    for (i = 0; i < n; i++) {
        crc = coin_crc8_update(crc, data[i]);
    }
    return crc;
}

enum { MODE_OFF = 0, MODE_CONTINUOUS = 1, MODE_LIST = 2 };

static void emit(coin_core_t *c, coin_event_kind_t kind, uint32_t now, uint8_t seq, uint8_t level,
                 const coin_pulse_t *pulses, uint8_t count)
{
    coin_event_t ev;
    if (c->io->event == 0) {
        return;
    }
    ev.kind = kind;
    ev.t_ms = now;
    ev.seq = seq;
    ev.level = level;
    ev.list_start_ms = c->list_start;
    ev.pulses = pulses;
    ev.count = count;
    c->io->event(c->io->ctx, &ev);
}

static void set_out(coin_core_t *c, uint8_t level, uint32_t now)
{
    if (level != c->out) {
        c->out = level;
        c->io->pwm(c->io->ctx, level);
        emit(c, COIN_EV_PWM, now, 0, level, 0, 0);
    }
}

/* -- replies ----------------------------------------------------------------------------- */
static void send_frame(coin_core_t *c, uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t n,
                       uint32_t now)
{
    /* largest reply: IDENTIFY's ACK, 1 + 3 + 48 payload bytes */
    uint8_t f[4u + 1u + 3u + COIN_MAX_ID_TEXT + 1u];
    f[0] = COIN_SYNC;
    f[1] = seq;
    f[2] = type;
    f[3] = n;
    if (n) {
        memcpy(&f[4], payload, n);
    }
    f[4u + n] = coin_crc8(&f[1], 3u + n);
    c->io->write(c->io->ctx, f, (uint16_t)(5u + n));
    emit(c, COIN_EV_REPLY, now, seq, type, 0, 0);
}

static void ack(coin_core_t *c, uint8_t seq, uint8_t cmd, uint32_t now)
{
    send_frame(c, seq, COIN_REPLY_ACK, &cmd, 1, now);
}

static void nack(coin_core_t *c, uint8_t seq, uint8_t cmd, uint8_t err, uint32_t now)
{
    uint8_t p[2];
    p[0] = cmd;
    p[1] = err;
    send_frame(c, seq, COIN_REPLY_NACK, p, 2, now);
}

static uint8_t append_text(uint8_t *dst, uint8_t at, uint8_t room, const char *s)
{
    while (s != 0 && *s != '\0' && at < room) {
        dst[at++] = (uint8_t)*s++;
    }
    return at;
}

static void identify(coin_core_t *c, uint8_t seq, uint32_t now)
{
    uint8_t p[1u + 3u + COIN_MAX_ID_TEXT];
    const uint8_t room = (uint8_t)sizeof p;
    uint8_t n = 0;
    p[n++] = COIN_CMD_IDENTIFY;
    p[n++] = COIN_PROTOCOL_VERSION;
    p[n++] = COIN_QUEUE_CAPACITY;
    p[n++] = COIN_MAX_PULSES_PER_FRAME;
    /* strings longer than the protocol allows are cut, never overflowing: 48 bytes in all */
    n = append_text(p, n, (uint8_t)(room - 2u), c->io->model);
    p[n++] = 0;
    n = append_text(p, n, (uint8_t)(room - 1u), c->io->firmware);
    p[n++] = 0;
    n = append_text(p, n, room, c->io->serial);
    send_frame(c, seq, COIN_REPLY_ACK, p, n, now);
}

/* -- motor -------------------------------------------------------------------------------- */
static uint8_t list_level(coin_core_t *c, uint32_t now)
{
    uint32_t elapsed = now - c->list_start; /* unsigned: right across the 2^32 wrap */
    while (c->list_pos < c->list_count
           && elapsed >= (uint32_t)c->list[c->list_pos].start_ms + c->list[c->list_pos].duration_ms) {
        c->list_pos++;
    }
    if (c->list_pos < c->list_count && elapsed >= c->list[c->list_pos].start_ms) {
        return c->list[c->list_pos].level;
    }
    return 0;
}

/* What the watchdog guards: a continuous vibration, which would last for ever. A pulse list
 * ends by itself (at most 65535 + 65535 ms after its start), so a host silent while its
 * pattern plays is no fault. */
static int motor_unbounded(const coin_core_t *c)
{
    return c->mode == MODE_CONTINUOUS && c->level > 0;
}

static void motor_off(coin_core_t *c, uint32_t now)
{
    c->mode = MODE_OFF;
    c->level = 0;
    c->list_count = 0;
    c->list_pos = 0;
    c->appendable = 0;
    set_out(c, 0, now);
}

void coin_tick(coin_core_t *c, uint32_t now)
{
    uint8_t f = c->io->fault ? c->io->fault(c->io->ctx) : 0;
    if (f != 0 && c->mode != MODE_OFF) {
        motor_off(c, now); /* a driver fault stops the motor; the host learns it on its next command */
        emit(c, COIN_EV_STOP, now, 0, f, 0, 0);
    }
    if (c->watchdog_ms != 0 && motor_unbounded(c) && now - c->last_rx >= c->watchdog_ms) {
        motor_off(c, now);
        emit(c, COIN_EV_WATCHDOG, now, 0, 0, 0, 0);
    }
    if (c->mode == MODE_CONTINUOUS) {
        set_out(c, c->level, now);
    } else if (c->mode == MODE_LIST) {
        set_out(c, list_level(c, now), now);
    } else {
        set_out(c, 0, now);
    }
}

uint32_t coin_wait_ms(const coin_core_t *c, uint32_t now)
{
    uint32_t wait = UINT32_MAX;
    if (c->mode == MODE_LIST && c->list_pos < c->list_count) {
        const coin_pulse_t *p = &c->list[c->list_pos];
        uint32_t elapsed = now - c->list_start;
        uint32_t edge = elapsed < p->start_ms ? p->start_ms : (uint32_t)p->start_ms + p->duration_ms;
        wait = edge > elapsed ? edge - elapsed : 0;
    }
    if (c->watchdog_ms != 0 && motor_unbounded(c)) {
        uint32_t since = now - c->last_rx;
        uint32_t left = since >= c->watchdog_ms ? 0 : c->watchdog_ms - since;
        if (left < wait) {
            wait = left;
        }
    }
    return wait;
}

/* -- commands ------------------------------------------------------------------------------- */
static uint16_t rd16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

static void get_pulse(const uint8_t *p, coin_pulse_t *out)
{
    out->start_ms = rd16(p);
    out->duration_ms = rd16(p + 2);
    out->level = p[4];
}

/* end of a pulse as a 32-bit number (start + duration can exceed 65535) */
static uint32_t pulse_end(const coin_pulse_t *p)
{
    return (uint32_t)p->start_ms + p->duration_ms;
}

static void play(coin_core_t *c, uint8_t seq, const uint8_t *p, uint8_t n, uint32_t now)
{
    uint8_t flags, count, i, f;
    coin_pulse_t a, b;
    if (n < 2u) {
        nack(c, seq, COIN_CMD_PLAY, COIN_ERR_BAD_LENGTH, now);
        return;
    }
    flags = p[0];
    count = p[1];
    if (flags & (uint8_t)~COIN_FLAG_APPEND) {
        nack(c, seq, COIN_CMD_PLAY, COIN_ERR_BAD_VALUE, now);
        return;
    }
    if (count > COIN_MAX_PULSES_PER_FRAME) {
        nack(c, seq, COIN_CMD_PLAY, COIN_ERR_BAD_VALUE, now);
        return;
    }
    if (n != 2u + 5u * count) {
        nack(c, seq, COIN_CMD_PLAY, COIN_ERR_BAD_LENGTH, now);
        return;
    }
    /* pulses of one list sorted by start and not overlapping (touching is fine) */
    for (i = 1; i < count; i++) {
        get_pulse(p + 2u + 5u * (i - 1u), &a);
        get_pulse(p + 2u + 5u * i, &b);
        if (b.start_ms < pulse_end(&a)) {
            nack(c, seq, COIN_CMD_PLAY, COIN_ERR_BAD_VALUE, now);
            return;
        }
    }
    if (flags & COIN_FLAG_APPEND) {
        if (c->mode != MODE_LIST || !c->appendable) { /* nothing started by PLAY to append to */
            nack(c, seq, COIN_CMD_PLAY, COIN_ERR_BAD_VALUE, now);
            return;
        }
        if ((uint16_t)c->list_count + count > COIN_QUEUE_CAPACITY) {
            nack(c, seq, COIN_CMD_PLAY, COIN_ERR_QUEUE_FULL, now);
            return;
        }
        if (count > 0) {
            get_pulse(p + 2u, &b);
            if (b.start_ms < pulse_end(&c->list[c->list_count - 1u])) {
                nack(c, seq, COIN_CMD_PLAY, COIN_ERR_BAD_VALUE, now); /* out of order across frames */
                return;
            }
        }
    } else if (count == 0) { /* PLAY with no pulses = STOP */
        motor_off(c, now);
        emit(c, COIN_EV_STOP, now, seq, 0, 0, 0);
        ack(c, seq, COIN_CMD_PLAY, now);
        return;
    }
    f = c->io->fault ? c->io->fault(c->io->ctx) : 0;
    if (f != 0 && count > 0) {
        nack(c, seq, COIN_CMD_PLAY, f, now);
        return;
    }
    if (!(flags & COIN_FLAG_APPEND)) {
        c->mode = MODE_LIST;
        c->list_count = 0;
        c->list_pos = 0;
        c->list_start = now;
        c->appendable = 1;
    }
    for (i = 0; i < count; i++) {
        get_pulse(p + 2u + 5u * i, &c->list[c->list_count + i]);
    }
    emit(c, (flags & COIN_FLAG_APPEND) ? COIN_EV_APPEND : COIN_EV_PLAY, now, seq, 0,
         &c->list[c->list_count], count);
    c->list_count = (uint8_t)(c->list_count + count);
    coin_tick(c, now);
    ack(c, seq, COIN_CMD_PLAY, now);
}

static void handle(coin_core_t *c, uint8_t seq, uint8_t type, const uint8_t *p, uint8_t n, uint32_t now)
{
    uint8_t f;
    c->frames++;
    c->last_rx = now; /* any good frame shows the host is alive: the watchdog is fed */
    switch (type) {
    case COIN_CMD_SET_INTENSITY:
        if (n != 1u) {
            break;
        }
        f = (p[0] > 0 && c->io->fault) ? c->io->fault(c->io->ctx) : 0;
        if (f != 0) {
            nack(c, seq, type, f, now);
            return;
        }
        c->mode = MODE_CONTINUOUS;
        c->level = p[0];
        c->list_count = 0;
        c->list_pos = 0;
        c->appendable = 0;
        emit(c, COIN_EV_INTENSITY, now, seq, p[0], 0, 0);
        coin_tick(c, now);
        ack(c, seq, type, now);
        return;
    case COIN_CMD_PULSE:
        if (n != 3u) {
            break;
        }
        f = c->io->fault ? c->io->fault(c->io->ctx) : 0;
        if (f != 0) {
            nack(c, seq, type, f, now);
            return;
        }
        c->mode = MODE_LIST;
        c->list_start = now;
        c->list_pos = 0;
        c->list[0].start_ms = 0;
        c->list[0].level = p[0];
        c->list[0].duration_ms = rd16(p + 1);
        c->list_count = 1;
        c->appendable = 0; /* PLAY/APPEND extends only a list started by PLAY */
        emit(c, COIN_EV_PULSE, now, seq, p[0], c->list, 1);
        coin_tick(c, now);
        ack(c, seq, type, now);
        return;
    case COIN_CMD_PLAY:
        play(c, seq, p, n, now);
        return;
    case COIN_CMD_STOP:
        if (n != 0u) {
            break;
        }
        motor_off(c, now);
        emit(c, COIN_EV_STOP, now, seq, 0, 0, 0);
        ack(c, seq, type, now);
        return;
    case COIN_CMD_IDENTIFY:
        if (n != 0u) {
            break;
        }
        identify(c, seq, now);
        return;
    default:
        nack(c, seq, type, COIN_ERR_UNKNOWN_COMMAND, now);
        return;
    }
    nack(c, seq, type, COIN_ERR_BAD_LENGTH, now);
}

/* -- receiver ------------------------------------------------------------------------------ */
static void drop(coin_core_t *c, uint16_t n)
{
    memmove(c->rx, c->rx + n, (size_t)(c->rx_len - n));
    c->rx_len = (uint16_t)(c->rx_len - n);
}

static void bad_stretch(coin_core_t *c, uint32_t now)
{
    if (!c->rx_skipping) {
        c->rx_errors++;
        c->rx_skipping = 1;
        emit(c, COIN_EV_RX_ERROR, now, 0, 0, 0, 0);
    }
}

/* Same rules as the host's FrameDecoder: skip to a SYNC; a CRC mismatch drops only that SYNC
 * byte and rescans, so a good frame behind a false SYNC is still found. A bad CRC is not
 * answered: its SEQ cannot be trusted, and the host times out and retries. */
static void scan(coin_core_t *c, uint32_t now)
{
    for (;;) {
        uint16_t i = 0;
        uint8_t n;
        while (i < c->rx_len && c->rx[i] != COIN_SYNC) {
            i++;
        }
        if (i > 0) {
            drop(c, i);
            bad_stretch(c, now);
        }
        if (c->rx_len < 4u) {
            return;
        }
        n = c->rx[3];
        if (c->rx_len < 5u + n) {
            return;
        }
        if (coin_crc8(&c->rx[1], 3u + n) != c->rx[4u + n]) {
            drop(c, 1);
            bad_stretch(c, now);
            continue;
        }
        c->rx_skipping = 0;
        handle(c, c->rx[1], c->rx[2], &c->rx[4], n, now);
        drop(c, (uint16_t)(5u + n));
    }
}

void coin_feed(coin_core_t *c, const uint8_t *data, uint16_t n, uint32_t now)
{
    uint16_t k;
    for (k = 0; k < n; k++) {
        /* cannot overflow: scan() leaves fewer than 5 + LEN <= 260 bytes buffered */
        c->rx[c->rx_len++] = data[k];
        scan(c, now);
    }
}

void coin_init(coin_core_t *c, const coin_io_t *io, uint32_t now)
{
    memset(c, 0, sizeof *c);
    c->io = io;
    c->watchdog_ms = COIN_WATCHDOG_MS;
    c->last_rx = now;
    c->out = 1; /* force the first set_out(0) through to the pin */
    set_out(c, 0, now);
}
