/* The controller process protocol, program side: SOCK_SEQPACKET packets of 12-byte records.
 * Posted writes (W) wait in one buffer until a read (R), the end of the quantum (E), an event
 * (J) or the buffer's limit sends them; a read is the last record of its packet and waits for
 * its answer (A). The host sends Q (run to t1), A (a read's byte), S (stop), P (parameters). */
#include "rt_internal.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

static int link_fd = -1;
static int stopped;                     /* S received or the link failed: nothing more is sent */
static unsigned char out_buf[RT_MAX_PACKET];
static size_t out_len;
static unsigned char in_buf[RT_MAX_PACKET];

#define MAX_PARAMS 64
static char *param_key[MAX_PARAMS], *param_val[MAX_PARAMS];
static int n_params;

void proto_fail(const char *fmt, ...)
{
    va_list ap;
    stopped = 1;                        /* exit's stdio flush must not try the link again */
    fputs("robot-rt: ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(3);
}

static void put_record(unsigned char *p, char kind, unsigned value, unsigned address, uint64_t t)
{
    p[0] = (unsigned char)kind;
    p[1] = (unsigned char)value;
    p[2] = (unsigned char)(address & 0xFF);
    p[3] = (unsigned char)((address >> 8) & 0xFF);
    for (int i = 0; i < 8; i++)
        p[4 + i] = (unsigned char)((t >> (8 * i)) & 0xFF);
}

static uint64_t record_t(const unsigned char *p)
{
    uint64_t t = 0;
    for (int i = 7; i >= 0; i--)
        t = (t << 8) | p[4 + i];
    return t;
}

static void send_packet(const unsigned char *p, size_t n)
{
    if (stopped)
        return;
    while (send(link_fd, p, n, MSG_NOSIGNAL) < 0) {
        if (errno == EINTR)
            continue;
        proto_fail("the emulator hung up (%s)", strerror(errno));
    }
}

static size_t recv_packet(void)
{
    ssize_t n;
    do {
        n = recv(link_fd, in_buf, sizeof in_buf, 0);
    } while (n < 0 && errno == EINTR);
    if (n < 0)
        proto_fail("reading from the emulator: %s", strerror(errno));
    if (n == 0)
        proto_fail("the emulator hung up");
    if (n < RT_RECORD_BYTES)
        proto_fail("a %zd-byte packet from the emulator (records are 12 bytes)", n);
    return (size_t)n;
}

static void flush_writes(void)
{
    if (out_len) {
        send_packet(out_buf, out_len);
        out_len = 0;
    }
}

void proto_open(int argc, char **argv)
{
    const char *fd_text = getenv("ROBOT_FD");
    const char *path = argc > 1 ? argv[1] : getenv("ROBOT_SOCKET");
    if (fd_text && *fd_text) {
        link_fd = atoi(fd_text);
        prctl(PR_SET_PDEATHSIG, SIGTERM);         /* spawned by the controller host: end with it */
        return;
    }
    if (!path || !*path)
        proto_fail("no emulator to connect to: give the socket path (make sim CONTROLLER=external "
                   "prints it) as the first argument or in ROBOT_SOCKET");
    struct sockaddr_un sa = {.sun_family = AF_UNIX};
    if (strlen(path) >= sizeof sa.sun_path)
        proto_fail("socket path too long: %s", path);
    strcpy(sa.sun_path, path);
    link_fd = socket(AF_UNIX, SOCK_SEQPACKET, 0);
    if (link_fd < 0)
        proto_fail("socket: %s", strerror(errno));
    for (int tries = 0;; tries++) {               /* the run may still be starting: retry 10 s */
        if (connect(link_fd, (struct sockaddr *)&sa, sizeof sa) == 0)
            return;
        if (tries >= 100 || (errno != ENOENT && errno != ECONNREFUSED))
            proto_fail("connect %s: %s", path, strerror(errno));
        usleep(100000);
    }
}

void proto_stop(void)
{
    stopped = 1;                        /* the program's files are flushed by exit */
    exit(0);
}

static void add_param(char *line)
{
    char *eq = strchr(line, '=');
    if (!eq || n_params >= MAX_PARAMS)
        return;
    *eq = '\0';
    param_key[n_params] = strdup(line);
    param_val[n_params] = strdup(eq + 1);
    n_params++;
}

void proto_hello(void)
{
    unsigned char rec[RT_RECORD_BYTES];
    put_record(rec, 'H', 0, RT_PROTOCOL_VERSION, 0);
    send_packet(rec, sizeof rec);
    size_t n = recv_packet();
    if (in_buf[0] == 'S')
        proto_stop();
    if (in_buf[0] != 'P')
        proto_fail("expected the parameters (P) after hello, got kind 0x%02X", in_buf[0]);
    char *text = malloc(n - RT_RECORD_BYTES + 1);
    memcpy(text, in_buf + RT_RECORD_BYTES, n - RT_RECORD_BYTES);
    text[n - RT_RECORD_BYTES] = '\0';
    for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n"))
        add_param(line);
    free(text);
}

const char *proto_param(const char *name)
{
    for (int i = 0; i < n_params; i++)
        if (strcmp(param_key[i], name) == 0)
            return param_val[i];
    return NULL;
}

void proto_write(unsigned port, unsigned value, uint64_t t_ns)
{
    if (out_len + RT_RECORD_BYTES > (size_t)RT_MAX_WRITES * RT_RECORD_BYTES)
        flush_writes();
    put_record(out_buf + out_len, 'W', value, port, t_ns);
    out_len += RT_RECORD_BYTES;
}

unsigned proto_read(unsigned port, uint64_t t_ns)
{
    put_record(out_buf + out_len, 'R', 0, port, t_ns);    /* room is kept for it: see proto_write */
    out_len += RT_RECORD_BYTES;
    flush_writes();
    recv_packet();
    if (in_buf[0] == 'S')
        proto_stop();
    if (in_buf[0] != 'A')
        proto_fail("expected the answer (A) to a read of 0x%03X, got kind 0x%02X", port, in_buf[0]);
    return in_buf[1];
}

void proto_end(uint64_t t_ns)
{
    put_record(out_buf + out_len, 'E', 0, 0, t_ns);
    out_len += RT_RECORD_BYTES;
    flush_writes();
}

int proto_next_quantum(uint64_t *t1)
{
    recv_packet();
    if (in_buf[0] == 'S') {
        stopped = 1;
        return 0;
    }
    if (in_buf[0] != 'Q')
        proto_fail("expected a quantum (Q), got kind 0x%02X", in_buf[0]);
    *t1 = record_t(in_buf);
    return 1;
}

void proto_json(uint64_t t_ns, const char *json)
{
    flush_writes();                                /* the event follows the cycles before it */
    size_t n = strlen(json);
    if (n > RT_MAX_PACKET - RT_RECORD_BYTES)
        proto_fail("an event of %zu bytes (a packet holds at most 64 KiB)", n);
    unsigned char *p = malloc(RT_RECORD_BYTES + n);
    put_record(p, 'J', 0, 0, t_ns);
    memcpy(p + RT_RECORD_BYTES, json, n);
    send_packet(p, RT_RECORD_BYTES + n);
    free(p);
}
