/* A remote controller in C that speaks the bridge's wire format (remote/wire.py): proof
 * that the format needs no Python.  Its law is a plain proportional one, checkable from
 * the recorded inputs:
 *     V_x = k_p psi + k_x (r_x - x),   V_y = k_p vartheta + k_x (r_y - y).
 * Usage: remote_controller PORT K_P K_X [STEPS]
 *     listens on 127.0.0.1:PORT (0: any free port); prints "serving on 127.0.0.1:P";
 *     with STEPS, exits after answering that many steps (a controller that dies). */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

enum { REQUEST_SIZE = 72, REPLY_SIZE = 24, OPEN = 0 };

/* The format is little-endian; this host must be too (x86-64, aarch64 as used). */
static int little_endian(void) {
    const uint16_t one = 1;
    unsigned char first;
    memcpy(&first, &one, 1);
    return first == 1;
}

static double real_at(const unsigned char *buffer, int offset) {
    double value;
    memcpy(&value, buffer + offset, sizeof value);
    return value;
}

int main(int argc, char **argv) {
    if (argc < 4 || !little_endian()) {
        fprintf(stderr, "usage: remote_controller PORT K_P K_X [STEPS] (little-endian host)\n");
        return 2;
    }
    const int port = atoi(argv[1]);
    const double k_p = atof(argv[2]), k_x = atof(argv[3]);
    const long steps = argc > 4 ? atol(argv[4]) : -1;
    const int sock = socket(AF_INET, SOCK_DGRAM, 0);
    struct sockaddr_in address;
    memset(&address, 0, sizeof address);
    address.sin_family = AF_INET;
    address.sin_port = htons((uint16_t)port);
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (sock < 0 || bind(sock, (struct sockaddr *)&address, sizeof address) != 0) {
        perror("remote_controller: bind");
        return 2;
    }
    socklen_t length = sizeof address;
    getsockname(sock, (struct sockaddr *)&address, &length);
    printf("serving on 127.0.0.1:%d\n", ntohs(address.sin_port));
    fflush(stdout);
    unsigned char request[REQUEST_SIZE + 1], reply[REPLY_SIZE];
    long answered = 0;
    for (;;) {
        struct sockaddr_in sender;
        socklen_t sender_length = sizeof sender;
        const ssize_t size = recvfrom(sock, request, sizeof request, 0,
                                      (struct sockaddr *)&sender, &sender_length);
        if (size != REQUEST_SIZE) {
            continue; /* not a request */
        }
        uint64_t sequence;
        memcpy(&sequence, request, sizeof sequence);
        double V_x = 0.0, V_y = 0.0;
        if (sequence != OPEN) {
            const double psi = real_at(request, 24), vartheta = real_at(request, 32);
            const double x = real_at(request, 40), y = real_at(request, 48);
            const double r_x = real_at(request, 56), r_y = real_at(request, 64);
            V_x = k_p * psi + k_x * (r_x - x);
            V_y = k_p * vartheta + k_x * (r_y - y);
        }
        memcpy(reply, &sequence, sizeof sequence);
        memcpy(reply + 8, &V_x, sizeof V_x);
        memcpy(reply + 16, &V_y, sizeof V_y);
        sendto(sock, reply, sizeof reply, 0, (struct sockaddr *)&sender, sender_length);
        if (sequence != OPEN && ++answered == steps) {
            return 0;
        }
    }
}
