/* wake_log.so: an LD_PRELOAD shim for the timer profile (not part of scripts/bench). Every
 * clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) of the process is recorded as (thread, the
 * deadline asked for, CLOCK_MONOTONIC read right after the call returned) in a preallocated
 * buffer, written at exit to $WAKE_LOG.PID as "tid comm deadline_ns wake_ns" lines. That is what
 * imcd's ticker (src/daemon/ticker.rs) and bench/timer/bare_loop.c measure as lateness (wake -
 * deadline), per tick, for both, and for the emulator's loop, without changing any of them.
 *   gcc -O2 -shared -fPIC -o wake_log.so bench/timer/wake_log.c -ldl
 *   WAKE_LOG=/tmp/w LD_PRELOAD=$PWD/wake_log.so imcd ... */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>
#include <sys/syscall.h>

#define CAP (1u << 17)
#define MAX_THREADS 64

struct rec {
    uint32_t slot;
    uint64_t deadline, wake;
};

static struct rec *recs;
static volatile uint32_t n_recs;
static char names[MAX_THREADS][16];
static int tids[MAX_THREADS];
static volatile uint32_t n_threads;
static __thread int my_slot = -1;
static int (*real_cns)(clockid_t, int, const struct timespec *, struct timespec *);

static int buf_state; /* 0 none, 1 being mapped, 2 mapped, 3 failed */

__attribute__((constructor)) static void init(void) { real_cns = dlsym(RTLD_NEXT, "clock_nanosleep"); }

/* Mapped (and populated: no page faults on later ticks) at the first absolute sleep, so the many
 * short-lived processes of a script (sleep, awk) that never make one cost nothing. */
static struct rec *buffer(void) {
    int st = __atomic_load_n(&buf_state, __ATOMIC_ACQUIRE);
    if (st == 2) return recs;
    if (st == 0 && __atomic_compare_exchange_n(&buf_state, &st, 1, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE)) {
        void *p = mmap(NULL, CAP * sizeof *recs, PROT_READ | PROT_WRITE,
                       MAP_PRIVATE | MAP_ANONYMOUS | MAP_POPULATE, -1, 0);
        recs = p == MAP_FAILED ? NULL : p;
        __atomic_store_n(&buf_state, recs ? 2 : 3, __ATOMIC_RELEASE);
        return recs;
    }
    return NULL; /* another thread is mapping it (or it failed): this wake-up is not recorded */
}

int clock_nanosleep(clockid_t clk, int flags, const struct timespec *req, struct timespec *rem) {
    int rc = real_cns(clk, flags, req, rem);
    if (clk == CLOCK_MONOTONIC && (flags & TIMER_ABSTIME)) {
        struct timespec now;
        clock_gettime(CLOCK_MONOTONIC, &now);
        if (!buffer()) return rc;
        if (my_slot < 0) {
            uint32_t s = __atomic_fetch_add(&n_threads, 1, __ATOMIC_RELAXED);
            if (s >= MAX_THREADS) return rc;
            prctl(PR_GET_NAME, names[s]);
            tids[s] = (int)syscall(SYS_gettid);
            my_slot = (int)s;
        }
        uint32_t i = __atomic_fetch_add(&n_recs, 1, __ATOMIC_RELAXED);
        if (i < CAP) {
            recs[i].slot = (uint32_t)my_slot;
            recs[i].deadline = (uint64_t)req->tv_sec * 1000000000ull + (uint64_t)req->tv_nsec;
            recs[i].wake = (uint64_t)now.tv_sec * 1000000000ull + (uint64_t)now.tv_nsec;
        }
    }
    return rc;
}

__attribute__((destructor)) static void dump(void) {
    const char *base = getenv("WAKE_LOG");
    if (!base || !recs || n_recs == 0) return;
    char path[4096];
    snprintf(path, sizeof path, "%s.%d", base, (int)getpid());
    FILE *f = fopen(path, "w");
    if (!f) return;
    uint32_t n = n_recs < CAP ? n_recs : CAP;
    for (uint32_t i = 0; i < n; i++) {
        uint32_t s = recs[i].slot;
        if (s < MAX_THREADS)
            fprintf(f, "%d %s %llu %llu\n", tids[s], names[s], (unsigned long long)recs[i].deadline,
                    (unsigned long long)recs[i].wake);
    }
    fclose(f);
}
