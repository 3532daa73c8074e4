/* Little task sets for tests/test_c_runtime.py: each is also written in Python on
 * controller/kernel.py there, and the two must make the same cycles at the same virtual times.
 * Which set runs is the run parameter "set". Ports are labels here, not devices. */
#include "includes.h"

#define STK 256
static OS_STK stk[8][STK];

static void create(void (*task)(void *), void *data, int prio, int n)
{
    OSTaskCreateExt(task, data, &stk[n][STK - 1], (INT8U)prio, (INT16U)n, &stk[n][0], STK,
                    (void *)0, OS_TASK_OPT_STK_CHK | OS_TASK_OPT_STK_CLR);
}

/* ---- prio: three tasks, three delays; each returns after ten rounds */
void Ticker(void *data)
{
    int id = (int)(long)data;
    for (int n = 0; n < 10; n++) {
        outportb(0x300 + id, (unsigned char)n);
        OSTimeDly((INT16U)id);
    }
}

/* ---- hmsm: the 2.x tick formula, seen as OSTime before and after each delay */
static const INT16U HMSM[][4] = {{0, 0, 0, 1}, {0, 0, 0, 2}, {0, 0, 0, 3}, {0, 0, 0, 4},
    {0, 0, 0, 5}, {0, 0, 0, 7}, {0, 0, 0, 10}, {0, 0, 0, 333}, {0, 0, 0, 500}, {0, 0, 1, 0},
    {0, 0, 0, 0}, {0, 0, 0, 999}, {0, 0, 2, 2}};
void Hmsm(void *data)
{
    (void)data;
    for (unsigned i = 0; i < sizeof HMSM / sizeof HMSM[0]; i++) {
        outportb(0x310, (unsigned char)(OSTimeGet() & 0xFF));
        OSTimeDlyHMSM((INT8U)HMSM[i][0], (INT8U)HMSM[i][1], (INT8U)HMSM[i][2], HMSM[i][3]);
        outportb(0x311, (unsigned char)(OSTimeGet() & 0xFF));
    }
}

/* ---- preempt: a 30 ms run of I/O at the lowest priority, CPU bursts, a busy-wait poll; the
 * tick inside each hands the CPU to the higher task it wakes */
void Flood(void *data)
{
    (void)data;
    for (int i = 0; i < 30000; i++)
        outportb(0x300, (unsigned char)i);
}
void Waker(void *data)
{
    (void)data;
    for (int n = 0; n < 6; n++) {
        OSTimeDly(1);
        outportb(0x301, (unsigned char)n);
    }
}
void Burner(void *data)
{
    (void)data;
    for (int k = 0; k < 4; k++) {
        rt_spin(100000);                /* 6 ms of CPU: a tick inside */
        outportb(0x302, (unsigned char)k);
        OSTimeDly(2);
    }
}
void Poller(void *data)
{
    (void)data;
    for (int k = 0; k < 5; k++) {
        while ((inportb(0x30A) & 0x05) != 0)
            ;
        outportb(0x303, (unsigned char)k);
        OSTimeDly(3);
    }
}

/* ---- create: a new task that outranks its creator runs at once; a lower one waits */
void High(void *data)
{
    (void)data;
    outportb(0x321, 1);
    OSTimeDly(1);
    outportb(0x321, 2);
}
void Low(void *data)
{
    (void)data;
    outportb(0x323, 1);
}
void Creator(void *data)
{
    (void)data;
    outportb(0x320, 1);
    create(High, 0, 10, 2);
    outportb(0x320, 2);
    create(Low, 0, 30, 3);
    outportb(0x320, 3);
    OSTimeDly(2);
    outportb(0x320, 4);
}

void main(void)
{
    const char *set = rt_param("set");
    outportb(0x330, 1);
    OSTimeDlyHMSM(0, 0, 0, 50);          /* main may delay before OSInit, as the listing's does */
    outportb(0x330, 2);
    OSInit();
    if (!strcmp(set, "prio")) {
        create(Ticker, (void *)3, 7, 3);
        create(Ticker, (void *)1, 5, 1);
        create(Ticker, (void *)2, 6, 2);
    } else if (!strcmp(set, "hmsm")) {
        create(Hmsm, 0, 10, 0);
    } else if (!strcmp(set, "preempt")) {
        create(Flood, 0, 20, 0);
        create(Waker, 0, 10, 1);
        create(Burner, 0, 15, 2);
        create(Poller, 0, 12, 3);
    } else if (!strcmp(set, "create")) {
        create(Creator, 0, 20, 1);
    } else if (!strcmp(set, "duplicate")) {
        create(Low, 0, 30, 3);
        outportb(0x331, OSTaskCreateExt(High, 0, &stk[2][STK - 1], 30, 2, &stk[2][0], STK, 0, 0));
    }
    OSStart();
}
