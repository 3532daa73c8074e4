/* includes.h - the master include of Labrosse's examples, which the listing's first line names. */
#ifndef ROBOT_INCLUDES_H
#define ROBOT_INCLUDES_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <ctype.h>
#include <math.h>

#include "dos.h"
#include "ucos_ii.h"
#include "pc.h"
#include "robot_rt.h"

#endif
