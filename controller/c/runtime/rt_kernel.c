/* MicroC/OS-II 2.x in virtual time: controller/kernel.py's rules, line for line.
 *
 * Tasks are ucontext coroutines. The "host" context is kernel_run_until's loop (the Python
 * kernel's host greenlet): it runs the highest-priority ready task until the clock reaches the
 * limit; a task that gives up the CPU switches straight to the next task the loop would pick,
 * and to the host only at the limit. The clock advances 1 us (io_cycle_ns) per inportb/outportb
 * and by rt_spin/rt_burn_ns; the tick fires at every multiple of 1/tick_hz, processed when the
 * clock has reached it at an I/O point, a burn or a delay; a task it makes ready preempts a
 * lower-priority running task there. With no task ready the clock jumps to the next tick. */
#include "rt_internal.h"

#include "dos.h"
#include "robot_rt.h"
#include "ucos_ii.h"

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <ucontext.h>

#define NS_PER_S 1000000000ULL
#define MAIN_PRIO (-1)                 /* main() runs before OSStart, above every task */
#define N_SLOTS (OS_LOWEST_PRIO + 2)   /* priorities -1..63 */

typedef struct tcb {
    int prio;
    void (*task)(void *);
    void *data;
    uint32_t dly;                      /* OSTCBDly: ticks still to wait */
    int ready, done;
    ucontext_t ctx;
    void *stack;
} TCB;

static TCB *slots[N_SLOTS];            /* by priority + 1: the scan order is priority order */
static TCB *current;
static TCB *zombie;                    /* a finished task whose stack is freed by the host */
static ucontext_t host_ctx;
static uint64_t now_ns, limit_ns, next_tick_ns, io_cycle_ns = 1000, io_cycles;
static unsigned tick_hz = OS_TICKS_PER_SEC;

volatile INT32U OSTime;
INT8U OSPrioCur;

static uint64_t tick_time(uint64_t n) { return n * NS_PER_S / tick_hz; }

void kernel_init(uint64_t cycle_ns, unsigned hz)
{
    io_cycle_ns = cycle_ns;
    tick_hz = hz ? hz : OS_TICKS_PER_SEC;
    next_tick_ns = tick_time(1);
}

uint64_t kernel_now(void) { return now_ns; }
uint64_t kernel_io_cycles(void) { return io_cycles; }

static TCB *require_task(const char *what)
{
    if (!current)
        proto_fail("%s called outside a task", what);
    return current;
}

static TCB *highest_ready(void)
{
    for (int i = 0; i < N_SLOTS; i++) {
        TCB *t = slots[i];
        if (t && t->ready && !t->done)
            return t;
    }
    return NULL;
}

/* OSTimeTick for every tick boundary the clock has reached. */
static void process_ticks(void)
{
    while (now_ns >= next_tick_ns) {
        OSTime++;
        for (int i = 0; i < N_SLOTS; i++) {
            TCB *t = slots[i];
            if (t && t->dly && --t->dly == 0)
                t->ready = 1;
        }
        next_tick_ns = tick_time((uint64_t)OSTime + 1);
    }
}

static void free_zombie(void)
{
    if (zombie && zombie != current) {
        free(zombie->stack);
        free(zombie);
        zombie = NULL;
    }
}

/* Give up the CPU: the choice the host loop would make is made here (kernel.py _yield). */
static void yield(void)
{
    TCB *me = current;
    for (;;) {
        if (now_ns >= next_tick_ns)
            process_ticks();
        if (now_ns >= limit_ns)
            break;
        TCB *t = highest_ready();
        if (!t) {
            now_ns = next_tick_ns < limit_ns ? next_tick_ns : limit_ns;
            continue;
        }
        if (t != me) {
            current = t;
            OSPrioCur = (INT8U)t->prio;
            swapcontext(&me->ctx, &t->ctx);
            free_zombie();
        }
        return;
    }
    swapcontext(&me->ctx, &host_ctx);
    free_zombie();
}

/* The running task's time reached a tick or the limit: ticks, then preempt or return. */
static void time_passed(TCB *cur)
{
    int preempt = 0;
    if (now_ns >= next_tick_ns) {
        process_ticks();
        TCB *best = highest_ready();
        preempt = best && best->prio < cur->prio;
    }
    if (preempt || now_ns >= limit_ns)
        yield();
}

static void remove_task(TCB *t)
{
    t->done = 1;
    slots[t->prio + 1] = NULL;
}

static const char *task_name(void (*task)(void *), char *buf, size_t cap)
{
    Dl_info info;
    union { void (*fn)(void *); void *p; } u = {.fn = task};   /* a function's address, as text */
    if (dladdr(u.p, &info) && info.dli_sname && info.dli_saddr == u.p)
        return info.dli_sname;
    snprintf(buf, cap, "task@%p", u.p);
    return buf;
}

/* The end of a task: deleted, reported unless it is main, and the CPU to the host loop. */
static void task_exit(TCB *t, int report)
{
    remove_task(t);
    if (report && t->prio != MAIN_PRIO) {
        char buf[64];
        rt_report_task_returned(task_name(t->task, buf, sizeof buf), t->prio);
    }
    zombie = t;                        /* its stack is in use until the switch below */
    current = NULL;
    setcontext(&host_ctx);
}

static void trampoline(unsigned hi, unsigned lo)
{
    TCB *t = (TCB *)(((uintptr_t)hi << 32) | (uintptr_t)lo);
    t->task(t->data);
    task_exit(t, 1);                   /* a MicroC/OS-II task never returns: here it is deleted */
}

static INT8U create(void (*task)(void *), void *data, int prio)
{
    if (prio < MAIN_PRIO || prio > OS_LOWEST_PRIO)
        return OS_PRIO_INVALID;
    if (slots[prio + 1])
        return OS_PRIO_EXIST;
    TCB *t = calloc(1, sizeof *t);
    t->prio = prio;
    t->task = task;
    t->data = data;
    t->ready = 1;
    t->stack = malloc(RT_TASK_STACK_BYTES);
    if (!t->stack)
        proto_fail("no memory for a task stack");
    getcontext(&t->ctx);
    t->ctx.uc_stack.ss_sp = t->stack;
    t->ctx.uc_stack.ss_size = RT_TASK_STACK_BYTES;
    t->ctx.uc_link = &host_ctx;
    uintptr_t p = (uintptr_t)t;
    makecontext(&t->ctx, (void (*)(void))trampoline, 2, (unsigned)(p >> 32), (unsigned)(p & 0xFFFFFFFFu));
    slots[prio + 1] = t;
    return OS_NO_ERR;
}

static void (*main_entry)(void);
static void main_task(void *unused)
{
    (void)unused;
    main_entry();
}

void kernel_start_main(void (*entry)(void))
{
    main_entry = entry;
    create(main_task, NULL, MAIN_PRIO);
}

void kernel_run_until(uint64_t t_ns)
{
    limit_ns = t_ns;
    for (;;) {
        free_zombie();
        if (now_ns >= next_tick_ns)
            process_ticks();
        if (now_ns >= limit_ns)
            return;
        TCB *t = highest_ready();
        if (!t) {
            now_ns = next_tick_ns < limit_ns ? next_tick_ns : limit_ns;
            continue;
        }
        current = t;
        OSPrioCur = (INT8U)t->prio;
        swapcontext(&host_ctx, &t->ctx);
        current = NULL;
    }
}

/* ------------------------------------------------------------------ the services */
unsigned char inportb(unsigned port)
{
    TCB *cur = require_task("inportb");
    unsigned char value = (unsigned char)proto_read(port & 0xFFFF, now_ns);
    io_cycles++;
    now_ns += io_cycle_ns;
    if (now_ns >= next_tick_ns || now_ns >= limit_ns)
        time_passed(cur);
    return value;
}

void outportb(unsigned port, unsigned char value)
{
    TCB *cur = require_task("outportb");
    proto_write(port & 0xFFFF, value, now_ns);
    io_cycles++;
    now_ns += io_cycle_ns;
    if (now_ns >= next_tick_ns || now_ns >= limit_ns)
        time_passed(cur);
}

void rt_burn_ns(unsigned long long ns)
{
    TCB *cur = require_task("rt_burn_ns");
    now_ns += ns;
    if (now_ns >= next_tick_ns || now_ns >= limit_ns)
        time_passed(cur);
}

void rt_spin(unsigned long count)
{
    rt_burn_ns((unsigned long long)count * RT_SPIN_NS_PER_ITERATION);
}

unsigned long long rt_now_ns(void) { return now_ns; }

void OSInit(void) { }
void OSStatInit(void) { }
void OSCtxSw(void) { }
void OSTickISR(void) { }
void OSTimeTick(void) { process_ticks(); }

/* main's context ends here (OSStart never returns); the tasks it created run on. */
void OSStart(void)
{
    TCB *cur = require_task("OSStart");
    task_exit(cur, 0);
    for (;;) { }                       /* not reached: task_exit switches away for good */
}

INT8U OSTaskCreateExt(void (*task)(void *pd), void *pdata, OS_STK *ptos, INT8U prio,
                      INT16U id, OS_STK *pbos, INT32U stk_size, void *pext, INT16U opt)
{
    (void)ptos; (void)id; (void)pbos; (void)stk_size; (void)pext; (void)opt;
    INT8U err = create(task, pdata, prio);
    if (err != OS_NO_ERR) {
        char fields[96];
        snprintf(fields, sizeof fields, "\"wire\": \"kernel\", \"what\": \"%s\", \"prio\": %u",
                 err == OS_PRIO_EXIST ? "prio-exist" : "prio-invalid", (unsigned)prio);
        rt_event("protocol", fields);
        return err;
    }
    TCB *cur = current;
    if (cur && (int)prio < cur->prio)
        yield();                        /* the new task outranks its creator: it runs at once */
    return OS_NO_ERR;
}

INT8U OSTaskCreate(void (*task)(void *pd), void *pdata, OS_STK *ptos, INT8U prio)
{
    return OSTaskCreateExt(task, pdata, ptos, prio, 0, NULL, 0, NULL, 0);
}

INT8U OSTaskDel(INT8U prio)
{
    TCB *cur = require_task("OSTaskDel");
    if (prio == OS_PRIO_SELF || (int)prio == cur->prio)
        task_exit(cur, 0);
    if (prio > OS_LOWEST_PRIO)
        return OS_PRIO_INVALID;
    TCB *t = slots[prio + 1];
    if (!t)
        return OS_PRIO_ERR;
    remove_task(t);                     /* not running: it never resumes */
    free(t->stack);
    free(t);
    return OS_NO_ERR;
}

void OSTimeDly(INT16U ticks)
{
    TCB *cur = require_task("OSTimeDly");
    if (ticks == 0)
        return;                         /* OSTimeDly(0) returns at once */
    cur->dly = ticks;
    cur->ready = 0;
    yield();
}

static void delay_ticks(uint32_t ticks)
{
    TCB *cur = require_task("OSTimeDlyHMSM");
    if (ticks == 0)
        return;
    cur->dly = ticks;
    cur->ready = 0;
    yield();
}

/* OSTimeDlyHMSM's tick count as 2.x computes it, in one delay (as kernel.py's hmsm_ticks). */
INT8U OSTimeDlyHMSM(INT8U hours, INT8U minutes, INT8U seconds, INT16U milli)
{
    uint32_t tps = tick_hz;
    uint32_t ticks = ((uint32_t)hours * 3600u + (uint32_t)minutes * 60u + seconds) * tps
                     + tps * ((uint32_t)milli + 500u / tps) / 1000u;
    if (!hours && !minutes && !seconds && !milli)
        return OS_TIME_ZERO_DLY;
    delay_ticks(ticks);
    return OS_NO_ERR;
}

INT32U OSTimeGet(void) { return OSTime; }
