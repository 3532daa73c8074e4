/* The runtime's main: connect to the emulator, take the run's parameters, make the run
 * directory the working directory, turn stdout into console events, then run the program's
 * main (compiled as robot_main) as the first task, quantum after quantum, until the host says
 * stop. Also the host hooks of robot_rt.h. */
#include "rt_internal.h"

#include "robot_rt.h"
#include "ucos_ii.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

extern void robot_main(void);           /* the program's main (-Dmain=robot_main) */

/* ------------------------------------------------------------------ JSON text */
void json_quote(char *out, size_t cap, const char *s)
{
    size_t n = 0;
    if (cap < 3) {
        if (cap)
            out[0] = '\0';
        return;
    }
    out[n++] = '"';
    for (; s && *s && n + 8 < cap; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') {
            out[n++] = '\\';
            out[n++] = (char)c;
        } else if (c == '\n') {
            out[n++] = '\\';
            out[n++] = 'n';
        } else if (c < 0x20 || c == 0x7F) {   /* control characters as \u00XX */
            n += (size_t)snprintf(out + n, cap - n, "\\u%04x", c);
        } else {
            out[n++] = (char)c;
        }
    }
    out[n++] = '"';
    out[n] = '\0';
}

static void send_json(const char *json) { proto_json(rt_now_ns(), json); }

/* ------------------------------------------------------------------ stdout as console events */
static char line[4096];
static size_t line_len;

static void console_flush(void)
{
    if (!line_len)
        return;
    line[line_len] = '\0';
    static char quoted[4096 * 6 + 64], json[4096 * 6 + 96];
    json_quote(quoted, sizeof quoted, line);
    snprintf(json, sizeof json, "{\"op\": \"console\", \"text\": %s}", quoted);
    send_json(json);
    line_len = 0;
}

static ssize_t console_write(void *cookie, const char *buf, size_t size)
{
    (void)cookie;
    for (size_t i = 0; i < size; i++) {
        line[line_len++] = buf[i];
        if (buf[i] == '\n' || line_len == sizeof line - 1)
            console_flush();
    }
    return (ssize_t)size;
}

static void console_open(void)
{
    cookie_io_functions_t fns = {.write = console_write};
    FILE *f = fopencookie(NULL, "w", fns);
    if (!f)
        proto_fail("fopencookie for stdout failed");
    setvbuf(f, NULL, _IONBF, 0);            /* every byte to the line buffer at its own time */
    stdout = f;
}

/* ------------------------------------------------------------------ host hooks */
const char *rt_param(const char *name) { return proto_param(name); }

void rt_behaviour(const char *name)
{
    char q[256], json[320];
    if (name)
        json_quote(q, sizeof q, name);
    else
        strcpy(q, "null");
    snprintf(json, sizeof json, "{\"op\": \"behaviour\", \"name\": %s}", q);
    send_json(json);
}

void rt_result(const char *outcome, const char *reason)
{
    char o[64], r[1024], json[1200];
    json_quote(o, sizeof o, outcome);
    json_quote(r, sizeof r, reason ? reason : "");
    snprintf(json, sizeof json, "{\"op\": \"result\", \"outcome\": %s, \"reason\": %s}", o, r);
    send_json(json);
}

void rt_event(const char *kind, const char *json_fields)
{
    char k[128];
    json_quote(k, sizeof k, kind);
    size_t cap = strlen(json_fields ? json_fields : "") + 200;
    char *json = malloc(cap);
    snprintf(json, cap, "{\"op\": \"event\", \"event\": {\"kind\": %s%s%s}}", k,
             json_fields && *json_fields ? ", " : "", json_fields ? json_fields : "");
    send_json(json);
    free(json);
}

void rt_sonar_packet(const unsigned int d[9])
{
    char json[256];
    snprintf(json, sizeof json, "{\"op\": \"packet\", \"d\": [%u, %u, %u, %u, %u, %u, %u, %u, %u]}",
             d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8]);
    send_json(json);
}

void rt_report(const char *key, const char *json_value)
{
    char k[128];
    json_quote(k, sizeof k, key);
    size_t cap = strlen(json_value) + 200;
    char *json = malloc(cap);
    snprintf(json, cap, "{\"op\": \"report\", \"key\": %s, \"value\": %s}", k, json_value);
    send_json(json);
    free(json);
}

void rt_report_task_returned(const char *name, int prio)
{
    char q[160], json[256];
    json_quote(q, sizeof q, name);
    snprintf(json, sizeof json, "{\"op\": \"task-returned\", \"task\": %s, \"prio\": %d}", q, prio);
    send_json(json);
}

void rt_exit(void)
{
    console_flush();
    send_json("{\"op\": \"exit\"}");   /* the host keeps the run going, the CPU silent */
    proto_stop();
}

/* The PC services of pc.h: the runtime owns the tick and the vectors. */
void PC_DOSSaveReturn(void) { }
void PC_DOSReturn(void) { rt_exit(); }
void PC_VectSet(unsigned char vect, void (*isr)(void)) { (void)vect; (void)isr; }
void PC_SetTickRate(unsigned freq)
{
    if (freq != OS_TICKS_PER_SEC) {
        char fields[96];
        snprintf(fields, sizeof fields, "\"wire\": \"kernel\", \"what\": \"tick-rate-kept\", \"asked_hz\": %u", freq);
        rt_event("protocol", fields);
    }
}

/* ------------------------------------------------------------------ main */
int main(int argc, char **argv)
{
    proto_open(argc, argv);
    proto_hello();
    const char *out = proto_param("out_dir");
    if (out && *out && chdir(out) != 0)
        proto_fail("cannot enter the run directory %s", out);
    const char *cycle = proto_param("rt.io_cycle_ns"), *hz = proto_param("rt.tick_hz");
    kernel_init(cycle ? strtoull(cycle, NULL, 10) : 1000, hz ? (unsigned)atoi(hz) : 200);
    console_open();
    kernel_start_main(robot_main);
    uint64_t t1;
    while (proto_next_quantum(&t1)) {
        kernel_run_until(t1);
        proto_end(kernel_now());
    }
    return 0;
}
