/* The runtime's parts, seen by each other: the protocol link (rt_proto.c), the kernel
 * (rt_kernel.c) and the runtime's main with the host hooks (rt_main.c). */
#ifndef RT_INTERNAL_H
#define RT_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#define RT_PROTOCOL_VERSION 1
#define RT_RECORD_BYTES 12              /* <B kind><B value><H address><q t_ns> little-endian */
#define RT_MAX_PACKET 65536             /* the bus protocol's limit, kept here too */
#define RT_MAX_WRITES 4096              /* posted writes per packet before it is sent */

/* rt_proto.c: the controller process protocol (README "Bring your own controller") */
void proto_open(int argc, char **argv);        /* ROBOT_FD, or the socket path argv[1] / ROBOT_SOCKET */
void proto_hello(void);                        /* H, then the P packet into the parameter table */
const char *proto_param(const char *name);
void proto_write(unsigned port, unsigned value, uint64_t t_ns);
unsigned proto_read(unsigned port, uint64_t t_ns);
void proto_end(uint64_t t_ns);                 /* E: this quantum is done */
int proto_next_quantum(uint64_t *t1);          /* 1 and t1 on Q, 0 on S (stop) */
void proto_json(uint64_t t_ns, const char *json);
void proto_stop(void) __attribute__((noreturn));    /* S: the run is over; exit(0) */
void proto_fail(const char *fmt, ...) __attribute__((noreturn, format(printf, 1, 2)));

/* rt_kernel.c: MicroC/OS-II in virtual time, controller/kernel.py's rules */
void kernel_init(uint64_t io_cycle_ns, unsigned tick_hz);
void kernel_start_main(void (*entry)(void));
void kernel_run_until(uint64_t t_ns);
uint64_t kernel_now(void);
uint64_t kernel_io_cycles(void);

/* rt_main.c: JSON helpers for the host hooks */
void json_quote(char *out, size_t cap, const char *s);   /* s as a JSON string literal */
void rt_report_task_returned(const char *name, int prio);

#endif
