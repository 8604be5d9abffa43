/* Echo variants for the frame-mode latency profile (BENCHMARKS.md, "Frame-mode latency:
 * second round"): the bare echo of echo.c with the system calls imcd's receive could use, so
 * that their cost is measured apart from imcd's own work.
 *
 * echo_variants IFACE MODE   (answers every frame on ID 0x210 with one on 0x100)
 *   MODE 0  read, write                                         (= echo.c)
 *   MODE 1  ppoll, recvmmsg(MSG_DONTWAIT) of 8 with SO_TIMESTAMPNS, write
 *   MODE 2  recvmsg (blocking) of 1 with SO_TIMESTAMPNS, write
 *   MODE 3  ppoll, read, write
 *   MODE 4  recvmmsg(MSG_WAITFORONE) of 8 with SO_TIMESTAMPNS, write
 *   MODE 5  recvmsg (blocking, SO_RCVTIMEO 1 s) of 1 with SO_TIMESTAMPNS, write
 *   MODE + 10: the same with imcd's three receive filters (0x210, 0x200, 0x110) instead of one
 * Runs until killed. */
#define _GNU_SOURCE
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#define BATCH 8

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: echo_variants IFACE MODE\n");
        return 64;
    }
    int mode = atoi(argv[2]);
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        perror("echo_variants: socket");
        return 1;
    }
    const canid_t mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    struct can_filter flt[3] = {
        {.can_id = 0x210, .can_mask = mask},
        {.can_id = 0x200, .can_mask = mask},
        {.can_id = 0x110, .can_mask = mask},
    };
    int nf = mode >= 10 ? 3 : 1;
    mode %= 10;
    int one = 1;
    struct timeval tv = {.tv_sec = 1};
    if (setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, flt, nf * sizeof flt[0]) < 0 ||
        (mode != 0 && mode != 3 && setsockopt(s, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one) < 0) ||
        (mode == 5 && setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv) < 0)) {
        perror("echo_variants: setsockopt");
        return 1;
    }
    struct sockaddr_can addr = {.can_family = AF_CAN, .can_ifindex = (int)if_nametoindex(argv[1])};
    if (addr.can_ifindex == 0 || bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) {
        perror("echo_variants: bind");
        return 1;
    }
    struct can_frame in[BATCH], out;
    memset(&out, 0, sizeof out);
    out.can_id = 0x100;
    out.can_dlc = 6;
    char ctl[BATCH][64];
    struct iovec iov[BATCH];
    struct mmsghdr mm[BATCH];
    for (int i = 0; i < BATCH; i++) {
        iov[i].iov_base = &in[i];
        iov[i].iov_len = sizeof in[i];
        memset(&mm[i], 0, sizeof mm[i]);
        mm[i].msg_hdr.msg_iov = &iov[i];
        mm[i].msg_hdr.msg_iovlen = 1;
        mm[i].msg_hdr.msg_control = ctl[i];
    }
    struct pollfd pfd = {.fd = s, .events = POLLIN};
    struct timespec to = {.tv_sec = 1};
    for (;;) {
        int n = 0;
        for (int i = 0; i < BATCH; i++)
            mm[i].msg_hdr.msg_controllen = sizeof ctl[i];
        switch (mode) {
        case 0:
            n = read(s, &in[0], sizeof in[0]) == sizeof in[0];
            break;
        case 3:
            ppoll(&pfd, 1, &to, NULL);
            n = read(s, &in[0], sizeof in[0]) == sizeof in[0];
            break;
        case 1:
            ppoll(&pfd, 1, &to, NULL);
            n = recvmmsg(s, mm, BATCH, MSG_DONTWAIT, NULL);
            break;
        case 2:
        case 5:
            n = recvmsg(s, &mm[0].msg_hdr, 0) > 0;
            break;
        case 4:
            n = recvmmsg(s, mm, BATCH, MSG_WAITFORONE, NULL);
            break;
        default:
            fprintf(stderr, "echo_variants: unknown mode %s\n", argv[2]);
            return 64;
        }
        int trigger = 0;
        for (int i = 0; i < n; i++)
            trigger |= in[i].can_id == 0x210;
        if (trigger && write(s, &out, sizeof out) != sizeof out) {
            perror("echo_variants: write");
            return 1;
        }
    }
}
