/* ucos_ii.h - the MicroC/OS-II 2.x services the thesis program calls (Labrosse, ucos_ii.h).
 *
 * Implemented by controller/c/runtime/ with the same rules as controller/kernel.py:
 *   - lower priority number = higher priority; the highest-priority ready task runs;
 *   - the 200 Hz tick (OS_TICKS_PER_SEC) fires at every 5 ms multiple of virtual time and is
 *     processed at I/O points (inportb/outportb, rt_spin/rt_burn_ns) and in delays; a task it
 *     makes ready preempts a lower-priority running task there;
 *   - main() runs as the first task, above every application task (it may call OSTimeDly*
 *     before OSInit, as the listing's main does); OSTaskCreateExt switches at once to a new
 *     task that outranks its creator; OSStart() ends main's context and never returns;
 *   - a task that returns is deleted (reported as a "task-returned" kernel event).
 * The stack arguments of OSTaskCreateExt are accepted and checked for sense but the runtime
 * gives each task its own stack (RT_TASK_STACK_BYTES in robot_rt.h): a 16-bit word stack of
 * TASK_STK_SIZE = 512 is too small for a 64-bit host's frames.
 * Not modelled (as in kernel.py): semaphores, mailboxes, queues, OSTaskSuspend, OSSchedLock,
 * stack checking, OSStatInit's measurement.
 */
#ifndef ROBOT_UCOS_II_H
#define ROBOT_UCOS_II_H

#ifdef __cplusplus
extern "C" {
#endif

typedef unsigned char  BOOLEAN;
typedef unsigned char  INT8U;
typedef signed   char  INT8S;
typedef unsigned short INT16U;
typedef signed   short INT16S;
typedef unsigned int   INT32U;
typedef signed   int   INT32S;
typedef float          FP32;
typedef double         FP64;
typedef INT16U         OS_STK;          /* 16-bit stack entries on the 586 in real mode */
typedef INT32U         OS_CPU_SR;

#define OS_VERSION            200       /* the 2.x services, as in the thesis's kernel */
#define OS_TICKS_PER_SEC      200       /* the listing's tick rate (thesis 4.2) */
#define OS_LOWEST_PRIO        63
#define OS_IDLE_PRIO          OS_LOWEST_PRIO
#define OS_STAT_PRIO          (OS_LOWEST_PRIO - 1)
#define OS_MAX_TASKS          62
#define OS_PRIO_SELF          0xFF

#define OS_TASK_OPT_STK_CHK   0x0001    /* accepted; stack checking is not modelled */
#define OS_TASK_OPT_STK_CLR   0x0002
#define OS_TASK_OPT_SAVE_FP   0x0004

/* error codes (ucos_ii.h 2.x) */
#define OS_NO_ERR             0
#define OS_PRIO_EXIST         40
#define OS_PRIO_ERR           41
#define OS_PRIO_INVALID       42
#define OS_NO_MORE_TCB        70
#define OS_TIME_INVALID_MINUTES   81
#define OS_TIME_INVALID_SECONDS   82
#define OS_TIME_INVALID_MILLI     83
#define OS_TIME_ZERO_DLY          84

#ifndef TRUE
#define TRUE  1
#define FALSE 0
#endif

/* Interrupts cannot arrive between two of the program's own statements in this model (a tick
 * is taken only at I/O and delays), so a critical section needs no masking. */
#define OS_ENTER_CRITICAL()   do { } while (0)
#define OS_EXIT_CRITICAL()    do { } while (0)

void   OSInit(void);
void   OSStart(void);
void   OSStatInit(void);
INT8U  OSTaskCreate(void (*task)(void *pd), void *pdata, OS_STK *ptos, INT8U prio);
INT8U  OSTaskCreateExt(void (*task)(void *pd), void *pdata, OS_STK *ptos, INT8U prio,
                       INT16U id, OS_STK *pbos, INT32U stk_size, void *pext, INT16U opt);
INT8U  OSTaskDel(INT8U prio);           /* OS_PRIO_SELF or the caller's own priority only */
void   OSTimeDly(INT16U ticks);
INT8U  OSTimeDlyHMSM(INT8U hours, INT8U minutes, INT8U seconds, INT16U milli);
INT32U OSTimeGet(void);
void   OSTimeTick(void);                /* the tick ISR's work; the runtime calls it */

/* The context-switch and tick entry points the listing installs with PC_VectSet. */
void   OSCtxSw(void);
void   OSTickISR(void);

extern volatile INT32U OSTime;          /* ticks since start, as OSTimeGet() */
extern INT8U OSPrioCur;                 /* priority of the running task */

#ifdef __cplusplus
}
#endif

#endif
