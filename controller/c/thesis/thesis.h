/* thesis.h - what robot.c (Appendix 4) and fuzzy.c (the chapter 5 navigator) share.
 * The listing is one file; the navigator is not in it (the thesis ran it only in simulation,
 * 5.3.6), so it lives beside it and uses the listing's helpers and globals. */
#ifndef THESIS_H
#define THESIS_H

#include "includes.h"

extern INT16U distance[20];

void Acquire_Sonar_Data(void *data);
void Clear_Motor_Flag_Registers(void);
void Reset_Motor_Counters(void);
void Set_Integral_Velocity(unsigned int motor, unsigned char velocity,
                           unsigned char acceleration, unsigned char direction);
long Read_Actual_Counts(unsigned int motor);

/* The run's parameter `name`, or `otherwise` when it is absent or empty. */
const char *Param(const char *name, const char *otherwise);

/* fuzzy.c: the navigator task (TASK_TARGET_PRIO) and its hook on every accepted sonar packet. */
int  Fuzzy_Init(void);                  /* 0 and a message on stderr: bad parameters */
void Fuzzy_Navigator(void *data);
void Fuzzy_Packet(void);

#endif
