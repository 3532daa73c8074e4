/* pc.h - the PC services of Labrosse's examples (pc.c) that the listing calls.
 *
 * On the emulated machine the runtime owns the tick and the vectors, so these do nothing but
 * accept their arguments: PC_VectSet(uCOS, OSCtxSw), PC_VectSet(0x08, OSTickISR),
 * PC_SetTickRate(OS_TICKS_PER_SEC) and PC_DOSSaveReturn() are the listing's set-up lines.
 * PC_SetTickRate with a rate other than OS_TICKS_PER_SEC is reported as an event (the tick of
 * the model stays at 200 Hz, as in controller/kernel.py).
 */
#ifndef ROBOT_PC_H
#define ROBOT_PC_H

#ifdef __cplusplus
extern "C" {
#endif

#define uCOS 0x80                        /* the software interrupt of the context switch */

void PC_DOSSaveReturn(void);
void PC_DOSReturn(void);                 /* ends the program (rt_exit) */
void PC_VectSet(unsigned char vect, void (*isr)(void));
void PC_SetTickRate(unsigned freq);

#ifdef __cplusplus
}
#endif

#endif
