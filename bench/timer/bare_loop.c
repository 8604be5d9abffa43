/* bare_loop PERIOD_NS MAX_DURATION_S [PHASE_NS]: the floor of imcd's timer loop. A thread doing nothing but
 * clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) to absolute deadlines one period apart,
 * with imcd's skip rule (src/daemon/ticker.rs): a wake-up whole periods late skips those
 * deadlines and counts them as overruns; lateness is wake - deadline of the tick that runs.
 * Runs for MAX_DURATION_S or until SIGTERM/SIGINT, whichever comes first (so it can span exactly
 * the life of the loop it is the floor of). With PHASE_NS, the deadlines are the times whose
 * CLOCK_MONOTONIC value is PHASE_NS modulo PERIOD_NS (to place several floors at known phases of
 * the period); without, one period after the start, as imcd's ticker. Prints one JSON line on stdout: exact nearest-rank percentiles (rank ceil(q n), as imcd's
 * histogram uses) of every tick's lateness, and the same percentiles rounded up to the upper
 * edge of imcd's log-linear bucket (src/daemon/histogram.rs: at most 12.5 % above), so both
 * ways of comparing are visible. */
#define _GNU_SOURCE
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>
#include <signal.h>

static volatile sig_atomic_t stop_requested = 0;

static void on_stop(int sig) {
    (void)sig;
    stop_requested = 1;
}

static uint64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

static void sleep_until(uint64_t t) {
    struct timespec ts = {.tv_sec = (time_t)(t / 1000000000ull), .tv_nsec = (long)(t % 1000000000ull)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0 && !stop_requested) {
    }
}

static int cmp_u64(const void *a, const void *b) {
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

/* imcd's bucket upper edge for v (3 sub-bucket bits). */
static uint64_t bucket_edge(uint64_t v) {
    if (v < 8) return v;
    int e = 63 - __builtin_clzll(v);
    uint64_t w = 1ull << (e - 3);
    return (v & ~(w - 1)) + (w - 1);
}

static uint64_t rank_q(const uint64_t *s, size_t n, double q) {
    if (n == 0) return 0;
    size_t r = (size_t)ceil(q * (double)n);
    if (r < 1) r = 1;
    if (r > n) r = n;
    return s[r - 1];
}

int main(int argc, char **argv) {
    if (argc != 3 && argc != 4) {
        fprintf(stderr, "usage: bare_loop PERIOD_NS MAX_DURATION_S [PHASE_NS]\n");
        return 2;
    }
    char *end;
    uint64_t period = strtoull(argv[1], &end, 10);
    if (*end || period == 0) {
        fprintf(stderr, "bare_loop: bad period %s\n", argv[1]);
        return 2;
    }
    double dur = strtod(argv[2], &end);
    if (*end || !(dur > 0)) {
        fprintf(stderr, "bare_loop: bad duration %s\n", argv[2]);
        return 2;
    }
    uint64_t phase = UINT64_MAX;
    if (argc == 4) {
        phase = strtoull(argv[3], &end, 10);
        if (*end || phase >= period) {
            fprintf(stderr, "bare_loop: bad phase %s (0 <= PHASE_NS < PERIOD_NS)\n", argv[3]);
            return 2;
        }
    }
    size_t cap = (size_t)(dur * 1e9 / (double)period) + 2;
    uint64_t *lat = malloc(cap * sizeof *lat);
    if (!lat) {
        fprintf(stderr, "bare_loop: out of memory\n");
        return 1;
    }
    memset(lat, 0, cap * sizeof *lat); /* touched now, not on the first ticks */
    struct sigaction sa = {.sa_handler = on_stop};
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    uint64_t start = now_ns(), stop = start + (uint64_t)(dur * 1e9);
    uint64_t deadline = start + period, overruns = 0;
    if (phase != UINT64_MAX) deadline = start - start % period + phase + period;
    size_t n = 0;
    while (deadline <= stop && n < cap) {
        sleep_until(deadline);
        if (stop_requested) break;
        uint64_t wake = now_ns();
        uint64_t skipped = wake > deadline ? (wake - deadline) / period : 0;
        deadline += skipped * period;
        overruns += skipped;
        lat[n++] = wake > deadline ? wake - deadline : 0;
        deadline += period;
        uint64_t done = now_ns();
        if (done > deadline) {
            uint64_t s = (done - deadline) / period + 1;
            deadline += s * period;
            overruns += s;
        }
    }
    qsort(lat, n, sizeof *lat, cmp_u64);
    double q[4] = {0.5, 0.99, 0.999, 1.0};
    const char *name[4] = {"p50", "p99", "p999", "max"};
    double ran_s = (now_ns() - start) / 1e9;
    printf("{\"period_ns\": %llu, \"ran_s\": %.3f, \"n\": %zu, \"overruns\": %llu", (unsigned long long)period, ran_s, n,
           (unsigned long long)overruns);
    for (int i = 0; i < 4; i++)
        printf(", \"%s_us\": %.3f", name[i], rank_q(lat, n, q[i]) / 1000.0);
    uint64_t max = n ? lat[n - 1] : 0;
    for (int i = 0; i < 3; i++) {
        uint64_t e = bucket_edge(rank_q(lat, n, q[i]));
        printf(", \"%s_bucket_us\": %.3f", name[i], (e < max ? e : max) / 1000.0);
    }
    printf("}\n");
    free(lat);
    return 0;
}
