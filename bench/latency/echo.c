/* The bare blocking echo of bench/parts/latency.sh: the user-space floor.
 *
 * One blocking CAN_RAW socket that receives only the trigger ID; for every frame read, one
 * fixed frame is written back on the answer ID. No decoding, no checks, no event loop: the
 * least a user-space program can do between a frame in and a frame out.
 *
 * echo IFACE IN_ID_HEX OUT_ID_HEX   (e.g. vcan0 210 100); runs until killed. */
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: echo IFACE IN_ID_HEX OUT_ID_HEX\n");
        return 64;
    }
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        perror("echo: socket");
        return 1;
    }
    struct can_filter flt = {
        .can_id = (canid_t)strtoul(argv[2], NULL, 16),
        .can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG,
    };
    if (setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, &flt, sizeof flt) < 0) {
        perror("echo: CAN_RAW_FILTER");
        return 1;
    }
    struct sockaddr_can addr = {.can_family = AF_CAN, .can_ifindex = (int)if_nametoindex(argv[1])};
    if (addr.can_ifindex == 0 || bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) {
        perror("echo: bind");
        return 1;
    }
    struct can_frame in, out;
    memset(&out, 0, sizeof out);
    out.can_id = (canid_t)strtoul(argv[3], NULL, 16);
    out.can_dlc = 6;
    for (;;) {
        if (read(s, &in, sizeof in) != sizeof in) {
            perror("echo: read");
            return 1;
        }
        if (write(s, &out, sizeof out) != sizeof out) {
            perror("echo: write");
            return 1;
        }
    }
}
