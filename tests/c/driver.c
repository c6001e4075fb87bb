/* Test driver for the generated oolglove_protocol.h (built by tests/test_protocol_c.py).
 *
 * It includes two generated headers: oolglove_protocol.h (firmware_protocol.cgen) and
 * driver_generated.h (written by the test from the spec and golden.json), which supplies
 *   size_t flatten_fields(const oolglove_message_t *m, long long *out);
 *   int fill_fields(oolglove_message_t *m, const long long *v, size_t n);   0 = ok
 *   GOLDEN[], N_GOLDEN, NEGATIVE[], N_NEGATIVE
 *
 * Modes (argv[1]); input is one item per line on stdin, output one line per result:
 *   golden   self-check against the embedded golden vectors; prints "PASS <n>" or FAIL lines
 *   decode   line = frame hex          -> "OK <type> <seq> <v>..." or "ERR <status>"
 *   encode   line = "<type> <seq> <v>..." -> frame hex, or "ERR"
 *   stream   line = chunk hex; every byte goes through the accumulator, one line per frame
 *   cobs_encode / cobs_decode   line = bytes hex -> result hex, or "ERR"; crc   -> 8 hex digits
 */
#include "oolglove_protocol.h"
#include "driver_generated.h"

#include <stdio.h>
#include <stdlib.h>

#define LINE_MAX_CHARS 65536
#define MAX_VALUES 64

static char line[LINE_MAX_CHARS];
static uint8_t bytes[LINE_MAX_CHARS / 2];
static uint8_t coded[LINE_MAX_CHARS];

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* parse the hex in line into bytes; returns the byte count or -1 */
static long parse_hex(const char *s)
{
    long n = 0;
    while (*s && *s != '\n' && *s != '\r') {
        int hi = hexval(s[0]);
        int lo = hi < 0 ? -1 : hexval(s[1]);
        if (lo < 0) return -1;
        bytes[n++] = (uint8_t)(hi * 16 + lo);
        s += 2;
    }
    return n;
}

static void print_message(const oolglove_message_t *m)
{
    long long values[MAX_VALUES];
    size_t n = flatten_fields(m, values), i;
    printf("OK %u %u", (unsigned)m->msg_type, (unsigned)m->seq);
    for (i = 0; i < n; i++) printf(" %lld", values[i]);
    printf("\n");
}

static void print_result(oolglove_status_t st, const oolglove_message_t *m)
{
    if (st == OOLGLOVE_OK) print_message(m);
    else printf("ERR %s\n", oolglove_status_name(st));
}

static int failures = 0;
#define CHECK(cond, name, what)                                             \
    do {                                                                    \
        if (!(cond)) {                                                      \
            printf("FAIL %s: %s\n", (name), (what));                        \
            failures++;                                                     \
        }                                                                   \
    } while (0)

static int run_golden(void)
{
    size_t i, k;
    int checks = 0;
    uint8_t out[OOLGLOVE_MAX_WIRE_BYTES];
    oolglove_accumulator_t acc;
    CHECK(oolglove_crc32c((const uint8_t *)"123456789", 9) == 0xE3069283uL, "crc", "check value");
    checks++;
    for (i = 0; i < N_GOLDEN; i++) {
        const golden_t *g = &GOLDEN[i];
        oolglove_message_t m, d;
        long long values[MAX_VALUES];
        size_t n;
        memset(&m, 0, sizeof m);
        m.msg_type = g->msg_type;
        m.seq = g->seq;
        CHECK(fill_fields(&m, g->values, g->n_values) == 0, g->name, "fill");
        /* encode: the per-type function through the generic dispatcher */
        n = oolglove_encode_message(&m, out, sizeof out);
        CHECK(n == g->frame_len && memcmp(out, g->frame, n) == 0, g->name, "encode bytes");
        CHECK(oolglove_encode_message(&m, out, g->frame_len - 1u) == 0, g->name,
              "encode into a too-small buffer must fail");
        CHECK(oolglove_encode_message(&m, out, g->frame_len) == g->frame_len, g->name,
              "encode into an exact buffer");
        CHECK(oolglove_payload_size(g->msg_type) >= 0, g->name, "payload size");
        /* decode, with and without the delimiter */
        memset(&d, 0xA5, sizeof d);
        CHECK(oolglove_decode_frame(g->frame, g->frame_len, &d) == OOLGLOVE_OK, g->name, "decode");
        CHECK(d.msg_type == g->msg_type && d.seq == g->seq, g->name, "decoded header");
        n = flatten_fields(&d, values);
        CHECK(n == g->n_values, g->name, "decoded value count");
        for (k = 0; k < n && k < g->n_values; k++) {
            CHECK(values[k] == g->values[k], g->name, "decoded value");
        }
        CHECK(oolglove_decode_frame(g->frame, g->frame_len - 1u, &d) == OOLGLOVE_OK, g->name,
              "decode without delimiter");
        /* accumulator, byte by byte */
        oolglove_accumulator_init(&acc);
        for (k = 0; k < g->frame_len; k++) {
            oolglove_status_t st = oolglove_accumulator_push(&acc, g->frame[k], &d);
            CHECK(st == (k + 1u == g->frame_len ? OOLGLOVE_OK : OOLGLOVE_PENDING), g->name,
                  "accumulator status");
        }
        CHECK(d.msg_type == g->msg_type && d.seq == g->seq, g->name, "accumulated header");
        checks++;
    }
    for (i = 0; i < N_NEGATIVE; i++) {
        const negative_t *v = &NEGATIVE[i];
        oolglove_message_t d;
        oolglove_status_t st = oolglove_decode_frame(v->frame, v->frame_len, &d), last;
        CHECK(st == v->expected, v->name, oolglove_status_name(st));
        oolglove_accumulator_init(&acc);
        last = OOLGLOVE_PENDING;
        for (k = 0; k < v->frame_len; k++) {
            oolglove_status_t s = oolglove_accumulator_push(&acc, v->frame[k], &d);
            if (s != OOLGLOVE_PENDING) last = s;
        }
        CHECK(last == v->expected, v->name, "accumulator error");
        checks++;
    }
    /* an undefined enum value cannot be encoded */
    {
        oolglove_imu_sample_t s;
        memset(&s, 0, sizeof s);
        s.side = 2;
        CHECK(oolglove_imu_sample_encode(&s, 0, out, sizeof out) == 0, "enum", "bad side encodes");
        s.side = OOLGLOVE_SIDE_RIGHT;
        CHECK(oolglove_imu_sample_encode(&s, 0, out, sizeof out) == OOLGLOVE_IMU_SAMPLE_WIRE_BYTES,
              "enum", "good side");
        checks++;
    }
    if (failures) return 1;
    printf("PASS %d\n", checks);
    return 0;
}

int main(int argc, char **argv)
{
    const char *mode = argc > 1 ? argv[1] : "golden";
    oolglove_message_t m;
    oolglove_accumulator_t acc;
    uint8_t out[OOLGLOVE_MAX_WIRE_BYTES];
    if (strcmp(mode, "golden") == 0) return run_golden();
    oolglove_accumulator_init(&acc);
    while (fgets(line, sizeof line, stdin)) {
        if (strcmp(mode, "decode") == 0) {
            long n = parse_hex(line);
            if (n < 0) return 2;
            print_result(oolglove_decode_frame(bytes, (size_t)n, &m), &m);
        } else if (strcmp(mode, "stream") == 0) {
            long n = parse_hex(line), i;
            if (n < 0) return 2;
            for (i = 0; i < n; i++) {
                oolglove_status_t st = oolglove_accumulator_push(&acc, bytes[i], &m);
                if (st != OOLGLOVE_PENDING) print_result(st, &m);
            }
        } else if (strcmp(mode, "cobs_encode") == 0 || strcmp(mode, "cobs_decode") == 0) {
            long n = parse_hex(line);
            size_t len = 0, i;
            bool ok;
            if (n < 0) return 2;
            if (mode[5] == 'e') {
                len = oolglove_cobs_encode(bytes, (size_t)n, coded, sizeof coded);
                ok = len > 0u;
            } else {
                ok = oolglove_cobs_decode(bytes, (size_t)n, coded, sizeof coded, &len);
            }
            if (!ok) {
                printf("ERR\n");
                continue;
            }
            for (i = 0; i < len; i++) printf("%02x", coded[i]);
            printf("\n");
        } else if (strcmp(mode, "crc") == 0) {
            long n = parse_hex(line);
            if (n < 0) return 2;
            printf("%08lx\n", (unsigned long)oolglove_crc32c(bytes, (size_t)n));
        } else if (strcmp(mode, "encode") == 0) {
            long long v[MAX_VALUES + 2];
            size_t n = 0, i, len;
            char *p = line, *end;
            while (n < MAX_VALUES + 2) {
                long long x = strtoll(p, &end, 10);
                if (end == p) break;
                v[n++] = x;
                p = end;
            }
            memset(&m, 0, sizeof m);
            if (n < 2) {
                printf("ERR\n");
                continue;
            }
            m.msg_type = (uint8_t)v[0];
            m.seq = (uint16_t)v[1];
            if (fill_fields(&m, v + 2, n - 2) != 0) {
                printf("ERR\n");
                continue;
            }
            len = oolglove_encode_message(&m, out, sizeof out);
            if (len == 0) {
                printf("ERR\n");
                continue;
            }
            for (i = 0; i < len; i++) printf("%02x", out[i]);
            printf("\n");
        } else {
            fprintf(stderr, "unknown mode %s\n", mode);
            return 2;
        }
    }
    return 0;
}
