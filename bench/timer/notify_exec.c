/* notify_exec REPORT SOCK IFACE CAN_ID -- CMD [ARGS...]: starts CMD (imcd) with NOTIFY_SOCKET
 * set to a unix datagram socket bound here at SOCK, and a CAN_RAW socket on IFACE filtered to
 * CAN_ID (hex) opened before the exec. Writes to REPORT, one "key value" line each, as they
 * happen: "pid N", "ready_ms T" (exec to READY=1), "first_cmd_ms T" (exec to the first frame
 * with CAN_ID on IFACE), "exit N". Times are CLOCK_MONOTONIC from just before fork. Forwards
 * SIGTERM/SIGINT to CMD and exits with its status. */
#define _GNU_SOURCE
#include <errno.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static volatile sig_atomic_t child = 0;

static void forward(int sig) {
    if (child > 0) kill(child, sig);
}

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

static void die(const char *what) {
    fprintf(stderr, "notify_exec: %s: %s\n", what, strerror(errno));
    exit(1);
}

int main(int argc, char **argv) {
    if (argc < 7 || strcmp(argv[5], "--") != 0) {
        fprintf(stderr, "usage: notify_exec REPORT SOCK IFACE CAN_ID -- CMD [ARGS...]\n");
        return 2;
    }
    FILE *rep = fopen(argv[1], "w");
    if (!rep) die(argv[1]);
    setvbuf(rep, NULL, _IOLBF, 0);

    int ns = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (ns < 0) die("socket(AF_UNIX)");
    struct sockaddr_un ua = {.sun_family = AF_UNIX};
    if (strlen(argv[2]) >= sizeof ua.sun_path) {
        fprintf(stderr, "notify_exec: socket path too long\n");
        return 2;
    }
    strcpy(ua.sun_path, argv[2]);
    unlink(argv[2]);
    if (bind(ns, (struct sockaddr *)&ua, sizeof ua) < 0) die("bind(notify socket)");

    int cs = socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
    if (cs < 0) die("socket(PF_CAN)");
    struct can_filter f = {.can_id = (canid_t)strtoul(argv[4], NULL, 16), .can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG};
    if (setsockopt(cs, SOL_CAN_RAW, CAN_RAW_FILTER, &f, sizeof f) < 0) die("CAN_RAW_FILTER");
    struct sockaddr_can ca = {.can_family = AF_CAN, .can_ifindex = (int)if_nametoindex(argv[3])};
    if (ca.can_ifindex == 0) die(argv[3]);
    if (bind(cs, (struct sockaddr *)&ca, sizeof ca) < 0) die("bind(CAN)");

    setenv("NOTIFY_SOCKET", argv[2], 1);
    struct sigaction sa = {.sa_handler = forward};
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    double t0 = now_ms();
    pid_t pid = fork();
    if (pid < 0) die("fork");
    if (pid == 0) {
        execvp(argv[6], argv + 6);
        fprintf(stderr, "notify_exec: exec %s: %s\n", argv[6], strerror(errno));
        _exit(127);
    }
    child = pid;
    fprintf(rep, "pid %d\n", (int)pid);
    int ready = 0, cmd = 0, status = 0;
    for (;;) {
        struct pollfd p[2] = {{.fd = ns, .events = POLLIN}, {.fd = cmd ? -1 : cs, .events = POLLIN}};
        int r = poll(p, 2, 100);
        if (r < 0 && errno != EINTR) die("poll");
        if (r > 0 && (p[0].revents & POLLIN)) {
            char buf[4096];
            ssize_t n = recv(ns, buf, sizeof buf - 1, 0);
            double t = now_ms();
            if (n > 0) {
                buf[n] = 0;
                if (!ready && (strncmp(buf, "READY=1", 7) == 0 || strstr(buf, "\nREADY=1"))) {
                    ready = 1;
                    fprintf(rep, "ready_ms %.3f\n", t - t0);
                }
            }
        }
        if (r > 0 && !cmd && (p[1].revents & POLLIN)) {
            struct can_frame fr;
            if (read(cs, &fr, sizeof fr) > 0) {
                cmd = 1;
                fprintf(rep, "first_cmd_ms %.3f\n", now_ms() - t0);
                close(cs);
            }
        }
        pid_t w = waitpid(pid, &status, WNOHANG);
        if (w == pid) break;
    }
    int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    fprintf(rep, "exit %d\n", code);
    unlink(argv[2]);
    return code;
}
