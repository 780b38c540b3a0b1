/*
 * Unit test of the portable core, on the host (no pty): byte-exact replies, scheduler
 * timing with an injected millisecond clock, watchdog, resynchronisation, NACK codes.
 *
 * Vectors not written by us: the CRC-8/SMBUS check value from the CRC catalogue
 * (Greg Cook, "Catalogue of parametrised CRC algorithms", CRC-8/SMBUS: width=8 poly=0x07
 * init=0x00 refin=false refout=false xorout=0x00 check=0xf4 residue=0x00), and the
 * same parameters' check value as published for CRC-8 ("crc-8") by the Python crcmod
 * library's predefined table. The frame vectors are those of the protocol document
 * (docs/protocols/coin-bracelet.md), which the Python codec's unit tests also pin.
 */
#include "coin_core.h"

#include <stdio.h>
#include <string.h>

static int failures = 0;
static int checks = 0;

#define CHECK(cond, ...)                                                                  \
    do {                                                                                  \
        checks++;                                                                         \
        if (!(cond)) {                                                                    \
            failures++;                                                                   \
            printf("FAIL %s:%d: ", __FILE__, __LINE__);                                   \
            printf(__VA_ARGS__);                                                          \
            printf("\n");                                                                 \
        }                                                                                 \
    } while (0)

/* -- a fake board ------------------------------------------------------------------------ */
static uint8_t out[1024];
static uint16_t out_len;
static uint8_t pwm_level;
static int pwm_changes;
static uint8_t fault_code;
static int watchdog_events;

static void fake_write(void *ctx, const uint8_t *d, uint16_t n)
{
    (void)ctx;
    memcpy(out + out_len, d, n);
    out_len = (uint16_t)(out_len + n);
}

static void fake_pwm(void *ctx, uint8_t level)
{
    (void)ctx;
    pwm_level = level;
    pwm_changes++;
}

static uint8_t fake_fault(void *ctx)
{
    (void)ctx;
    return fault_code;
}

static void fake_event(void *ctx, const coin_event_t *ev)
{
    (void)ctx;
    if (ev->kind == COIN_EV_WATCHDOG) {
        watchdog_events++;
    }
}

static coin_io_t io = {fake_write, fake_pwm, fake_fault, fake_event, 0, "coin-bracelet-test", "1.2.3", "T-42"};
static coin_core_t core;

static void reset(uint32_t now)
{
    out_len = 0;
    fault_code = 0;
    watchdog_events = 0;
    coin_init(&core, &io, now);
}

static size_t unhex(const char *s, uint8_t *dst)
{
    size_t n = 0;
    unsigned v;
    while (*s) {
        if (*s == ' ') {
            s++;
            continue;
        }
        sscanf(s, "%2x", &v);
        dst[n++] = (uint8_t)v;
        s += 2;
    }
    return n;
}

static void feed_hex(const char *hex, uint32_t now)
{
    uint8_t b[300];
    size_t n = unhex(hex, b);
    coin_feed(&core, b, (uint16_t)n, now);
}

/* the bytes written since the last call equal `hex` */
static int replied(const char *hex)
{
    uint8_t b[300];
    size_t n = unhex(hex, b);
    int ok = n == out_len && memcmp(b, out, n) == 0;
    if (!ok) {
        uint16_t i;
        printf("  wrote:");
        for (i = 0; i < out_len; i++) {
            printf(" %02x", out[i]);
        }
        printf("\n  want:  %s\n", hex);
    }
    out_len = 0;
    return ok;
}

/* a command frame with a correct CRC (built here from raw bytes) */
static void feed_frame(uint8_t seq, uint8_t type, const uint8_t *p, uint8_t n, uint32_t now)
{
    uint8_t f[300];
    f[0] = COIN_SYNC;
    f[1] = seq;
    f[2] = type;
    f[3] = n;
    memcpy(f + 4, p, n);
    f[4 + n] = coin_crc8(f + 1, 3u + n);
    coin_feed(&core, f, (uint16_t)(5u + n), now);
}

/* the NACK error code of the single reply written since the last call (-1: none/other) */
static int nack_code(uint8_t seq, uint8_t cmd)
{
    int code = -1;
    if (out_len == 7 && out[0] == COIN_SYNC && out[1] == seq && out[2] == COIN_REPLY_NACK && out[4] == cmd
        && out[6] == coin_crc8(out + 1, 5)) {
        code = out[5];
    }
    out_len = 0;
    return code;
}

static int acked(uint8_t seq, uint8_t cmd)
{
    int ok = out_len == 6 && out[1] == seq && out[2] == COIN_REPLY_ACK && out[4] == cmd;
    out_len = 0;
    return ok;
}

/* -- tests ------------------------------------------------------------------------------ */
static void test_crc8_catalogue_check_value(void)
{
    const char *check = "123456789";
    uint8_t residue_frame[10];
    CHECK(coin_crc8((const uint8_t *)check, 9) == 0xF4, "CRC-8/SMBUS check value: got 0x%02X",
          coin_crc8((const uint8_t *)check, 9));
    CHECK(coin_crc8((const uint8_t *)"", 0) == 0x00, "CRC of nothing is the init value 0");
    /* catalogue residue 0x00: the CRC over data followed by its CRC is 0 */
    memcpy(residue_frame, check, 9);
    residue_frame[9] = 0xF4;
    CHECK(coin_crc8(residue_frame, 10) == 0x00, "CRC-8/SMBUS residue");
}

static void test_document_vectors_byte_exact(void)
{
    reset(1000);
    feed_hex("a5 01 01 01 80 e1", 1000); /* SET_INTENSITY seq 1 level 128 */
    CHECK(replied("a5 01 80 01 01 0f"), "ACK of SET_INTENSITY (the document's encode_ack vector)");
    CHECK(pwm_level == 128, "level 128 on the pin, got %u", pwm_level);
    feed_hex("a5 03 04 00 e9", 1001); /* STOP seq 3 */
    CHECK(acked(3, COIN_CMD_STOP) && pwm_level == 0, "STOP acked, motor off");
    fault_code = COIN_ERR_MOTOR_FAULT;
    feed_hex("a5 02 02 03 ff fa 00 11", 1002); /* PULSE seq 2 level 255 250 ms, driver faulty */
    CHECK(replied("a5 02 81 02 02 06 0d"), "NACK MOTOR_FAULT (the document's encode_nack vector)");
    CHECK(pwm_level == 0, "a refused PULSE leaves the motor off");
}

static void test_identify(void)
{
    reset(0);
    feed_hex("a5 04 05 00 ea", 0); /* IDENTIFY seq 4 */
    {
        const char text[] = "coin-bracelet-test\0" "1.2.3\0" "T-42";
        uint8_t want[80];
        uint8_t n = (uint8_t)(4 + sizeof text - 1);
        want[0] = COIN_SYNC;
        want[1] = 4;
        want[2] = COIN_REPLY_ACK;
        want[3] = n;
        want[4] = COIN_CMD_IDENTIFY;
        want[5] = 1;
        want[6] = 64;
        want[7] = 16;
        memcpy(want + 8, text, sizeof text - 1);
        want[4 + n] = coin_crc8(want + 1, 3u + n);
        CHECK(out_len == 5u + n && memcmp(out, want, out_len) == 0, "IDENTIFY reply (%u bytes)", out_len);
        out_len = 0;
    }
}

static void test_play_vector_schedules_the_pulses(void)
{
    /* PLAY seq 5: (0, 250, 255), (500, 250, 255): the document's encode_play vector */
    const uint32_t t0 = 0xFFFFFF00u; /* 256 ms before the millisecond counter wraps */
    reset(t0);
    feed_hex("a5 05 03 0c 00 02 00 00 fa 00 ff f4 01 fa 00 ff 38", t0);
    CHECK(acked(5, COIN_CMD_PLAY), "PLAY acked");
    CHECK(pwm_level == 255, "first pulse starts at once");
    coin_tick(&core, t0 + 249);
    CHECK(pwm_level == 255, "still on at 249 ms");
    coin_tick(&core, t0 + 250);
    CHECK(pwm_level == 0, "off at 250 ms (across the counter wrap)");
    CHECK(coin_wait_ms(&core, t0 + 250) == 250, "next edge in 250 ms, got %u", coin_wait_ms(&core, t0 + 250));
    coin_tick(&core, t0 + 499);
    CHECK(pwm_level == 0, "off at 499 ms");
    coin_tick(&core, t0 + 500);
    CHECK(pwm_level == 255, "second pulse at 500 ms");
    coin_tick(&core, t0 + 750);
    CHECK(pwm_level == 0, "over at 750 ms");
    CHECK(coin_wait_ms(&core, t0 + 750) == UINT32_MAX, "nothing pending after the list");
}

static void test_append_and_queue_limits(void)
{
    uint8_t p[2 + 5 * 16];
    uint8_t i, k;
    reset(0);
    /* 4 frames of 16 pulses = 64: full; a 65th is QUEUE_FULL */
    for (k = 0; k < 4; k++) {
        p[0] = k ? COIN_FLAG_APPEND : 0;
        p[1] = 16;
        for (i = 0; i < 16; i++) {
            uint16_t start = (uint16_t)((k * 16 + i) * 20);
            p[2 + 5 * i] = (uint8_t)start;
            p[3 + 5 * i] = (uint8_t)(start >> 8);
            p[4 + 5 * i] = 10;
            p[5 + 5 * i] = 0;
            p[6 + 5 * i] = (uint8_t)(100 + i);
        }
        feed_frame((uint8_t)(10 + k), COIN_CMD_PLAY, p, sizeof p, 0);
        CHECK(acked((uint8_t)(10 + k), COIN_CMD_PLAY), "PLAY frame %u acked", k);
    }
    p[0] = COIN_FLAG_APPEND;
    p[1] = 1;
    p[2] = 0x00;
    p[3] = 0x10; /* start 4096 ms */
    p[4] = 10;
    p[5] = 0;
    p[6] = 1;
    feed_frame(20, COIN_CMD_PLAY, p, 7, 0);
    CHECK(nack_code(20, COIN_CMD_PLAY) == COIN_ERR_QUEUE_FULL, "65th pulse: QUEUE_FULL");
    coin_tick(&core, 63 * 20 + 5);
    CHECK(pwm_level == 115, "the 64th pulse plays (level 115), got %u", pwm_level);

    /* APPEND after a PULSE (not a PLAY list) or after STOP: BAD_VALUE */
    feed_hex("a5 02 02 03 ff fa 00 11", 2000);
    CHECK(acked(2, COIN_CMD_PULSE), "PULSE acked");
    feed_frame(21, COIN_CMD_PLAY, p, 7, 2000);
    CHECK(nack_code(21, COIN_CMD_PLAY) == COIN_ERR_BAD_VALUE, "APPEND to a PULSE: BAD_VALUE");
}

static void test_bad_commands_are_refused_with_the_right_code(void)
{
    uint8_t p[12] = {0, 2, 0, 0, 100, 0, 9, 50, 0, 100, 0, 9}; /* second starts at 50 < 100: overlap */
    reset(0);
    feed_frame(1, 0x42, 0, 0, 0);
    CHECK(nack_code(1, 0x42) == COIN_ERR_UNKNOWN_COMMAND, "unknown TYPE");
    feed_frame(2, COIN_CMD_SET_INTENSITY, p, 2, 0);
    CHECK(nack_code(2, COIN_CMD_SET_INTENSITY) == COIN_ERR_BAD_LENGTH, "SET_INTENSITY with 2 bytes");
    feed_frame(3, COIN_CMD_STOP, p, 1, 0);
    CHECK(nack_code(3, COIN_CMD_STOP) == COIN_ERR_BAD_LENGTH, "STOP with a payload");
    feed_frame(4, COIN_CMD_PLAY, p, 12, 0);
    CHECK(nack_code(4, COIN_CMD_PLAY) == COIN_ERR_BAD_VALUE, "overlapping pulses");
    p[0] = 0x02;
    feed_frame(5, COIN_CMD_PLAY, p, 2, 0);
    CHECK(nack_code(5, COIN_CMD_PLAY) == COIN_ERR_BAD_VALUE, "unknown flag bit");
    p[0] = 0;
    p[1] = 17;
    feed_frame(6, COIN_CMD_PLAY, p, 2, 0);
    CHECK(nack_code(6, COIN_CMD_PLAY) == COIN_ERR_BAD_VALUE, "17 pulses in one frame");
    p[1] = 2;
    feed_frame(7, COIN_CMD_PLAY, p, 11, 0);
    CHECK(nack_code(7, COIN_CMD_PLAY) == COIN_ERR_BAD_LENGTH, "count 2 with 9 pulse bytes");
    feed_frame(8, COIN_CMD_PLAY, p, 1, 0);
    CHECK(nack_code(8, COIN_CMD_PLAY) == COIN_ERR_BAD_LENGTH, "PLAY with 1 byte");
    CHECK(pwm_level == 0 && core.frames == 8, "nothing refused reached the motor");
}

static void test_resynchronises_like_the_host_decoder(void)
{
    reset(0);
    /* garbage, a false SYNC whose "frame" fails its CRC, then a good frame right behind it */
    feed_hex("00 13 37 a5 a5 01 01 01 80 e1", 0);
    CHECK(replied("a5 01 80 01 01 0f"), "the good frame behind a false SYNC is answered");
    CHECK(core.rx_errors == 1, "one bad stretch counted, got %u", core.rx_errors);
    /* a bad CRC is dropped unanswered (its SEQ cannot be trusted) */
    feed_hex("a5 03 04 00 ea", 1);
    CHECK(out_len == 0, "no reply to a bad CRC");
    feed_hex("a5 03 04 00 e9", 2);
    CHECK(acked(3, COIN_CMD_STOP), "the next good frame is understood");
    /* a frame cut short is completed by the next one's bytes, fails, and that one is found */
    feed_hex("a5 07 01 01", 3);
    feed_hex("a5 01 01 01 80 e1", 4);
    CHECK(replied("a5 01 80 01 01 0f"), "a truncated frame does not swallow the next one");
    /* the largest LEN does not overflow the receiver */
    {
        uint8_t big[255];
        memset(big, 0x11, sizeof big);
        feed_frame(9, COIN_CMD_SET_INTENSITY, big, 255, 5);
        CHECK(nack_code(9, COIN_CMD_SET_INTENSITY) == COIN_ERR_BAD_LENGTH, "LEN 255: BAD_LENGTH");
    }
}

static void test_watchdog_turns_the_motor_off_when_the_host_is_silent(void)
{
    reset(100);
    core.watchdog_ms = 1000;
    feed_hex("a5 01 01 01 80 e1", 100);
    CHECK(acked(1, COIN_CMD_SET_INTENSITY) && pwm_level == 128, "on");
    CHECK(coin_wait_ms(&core, 100) == 1000, "watchdog due in 1000 ms");
    coin_tick(&core, 1099);
    CHECK(pwm_level == 128 && watchdog_events == 0, "still on at 999 ms of silence");
    feed_hex("a5 04 05 00 ea", 1099); /* IDENTIFY feeds it without touching the motor */
    out_len = 0;
    coin_tick(&core, 2098);
    CHECK(pwm_level == 128, "fed by IDENTIFY");
    coin_tick(&core, 2099);
    CHECK(pwm_level == 0 && watchdog_events == 1, "off after 1000 ms of silence");
    coin_tick(&core, 5000);
    CHECK(watchdog_events == 1, "fires once");
    /* an idle motor does not trip it */
    feed_hex("a5 03 04 00 e9", 6000);
    out_len = 0;
    coin_tick(&core, 9000);
    CHECK(watchdog_events == 1, "no watchdog while off");
    /* a pulse list ends by itself: it plays to its end however long the host is silent */
    {
        uint8_t p[2 + 5] = {0, 1, 0xB8, 0x0B, 0xD0, 0x07, 200}; /* start 3000 ms, 2000 ms at 200 */
        feed_frame(40, COIN_CMD_PLAY, p, sizeof p, 10000);
        CHECK(acked(40, COIN_CMD_PLAY), "PLAY acked");
        coin_tick(&core, 10000 + 4500);
        CHECK(pwm_level == 200 && watchdog_events == 1, "still playing 4.5 s after the last frame");
        coin_tick(&core, 10000 + 5000);
        CHECK(pwm_level == 0 && watchdog_events == 1, "list over, no watchdog");
    }
}

static void test_fault_stops_a_running_motor(void)
{
    reset(0);
    feed_hex("a5 01 01 01 80 e1", 0);
    out_len = 0;
    fault_code = COIN_ERR_OVERHEAT;
    coin_tick(&core, 1);
    CHECK(pwm_level == 0, "a driver fault stops the motor");
    feed_hex("a5 01 01 01 80 e1", 2);
    CHECK(nack_code(1, COIN_CMD_SET_INTENSITY) == COIN_ERR_OVERHEAT, "motor commands refused while it lasts");
    feed_hex("a5 03 04 00 e9", 3);
    CHECK(acked(3, COIN_CMD_STOP), "STOP is always accepted");
}

int main(void)
{
    test_crc8_catalogue_check_value();
    test_document_vectors_byte_exact();
    test_identify();
    test_play_vector_schedules_the_pulses();
    test_append_and_queue_limits();
    test_bad_commands_are_refused_with_the_right_code();
    test_resynchronises_like_the_host_decoder();
    test_watchdog_turns_the_motor_off_when_the_host_is_silent();
    test_fault_stops_a_running_motor();
    printf("%d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
