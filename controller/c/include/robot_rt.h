/* robot_rt.h - what the emulator's runtime adds to the Borland/MicroC-OS-II environment.
 *
 * The program's entry is main(), as in the listing (`void main(void)`). The Makefile compiles
 * a program's sources with -Dmain=robot_main, and the runtime's own main() connects to the
 * emulator, receives the run's parameters, then runs robot_main() as the first task (above
 * every application task, as controller/kernel.py runs the Python main). So write main exactly
 * as the listing does: port set-up, OSTimeDlyHMSM(0, 0, 2, 0), OSInit, OSTaskCreateExt(TaskStart
 * ...), OSStart. If main returns without OSStart, its context is deleted and the tasks it created
 * run on (as the Python rendering does).
 *
 * The run's parameters (from ControllerHost: MISSION, SEED, START, TARGET, DEST, MAP, DEFUZZ and
 * the experiment options) reach the program as strings through rt_param(), never as argv:
 *   "mission"  cruise | wander | light | edge | map | navigate | fuzzy
 *   "seed"     decimal integer
 *   "start"    "x,y,heading_deg" (metres, degrees): where the operator put the robot
 *   "target"   "x,y" (metres): where the robot is told to go
 *   "dest"     destination node number for navigate (DEST, default 2)
 *   "map"      path of the location.map to load for navigate ("" for mission map: start empty)
 *   "defuzz"   the fuzzy navigator's defuzzification policy
 *   "out_dir"  the run directory OUT ("" when the run keeps no files)
 * and any other key=value the run was started with (cfg.extra, e.g. fuzzy_rules).
 * rt_param() returns NULL for a key the run did not give.
 *
 * Files: the runtime makes OUT the program's working directory before main() runs, so the
 * listing's fopen("nodes.txt", "w") and fopen("location.map", "wb") land in the run directory.
 *
 * Console: printf/puts/putchar to stdout become the run's {"kind": "console", "text": ...}
 * events, one per line, stamped with the virtual time of the call that ended the line (stdout
 * is line-buffered into the runtime). The runtime's own diagnostics go to stderr.
 *
 * Time: only I/O costs virtual time (1 us per inportb/outportb). The listing's busy loop
 * `for (wait = 0; wait < con; wait++) ;` costs nothing in C unless the program says what it
 * cost on the 586: write it as rt_spin(con) (60 ns per iteration, controller/ports.py's
 * SPIN_NS_PER_ITERATION), so the virtual times match the Python controller's.
 */
#ifndef ROBOT_RT_H
#define ROBOT_RT_H

#ifdef __cplusplus
extern "C" {
#endif

#define RT_SPIN_NS_PER_ITERATION 60      /* controller/ports.py SPIN_NS_PER_ITERATION */
#define RT_TASK_STACK_BYTES (256 * 1024) /* each task's real stack on the host */

/* The run's parameter `name` (see above), or NULL. */
const char *rt_param(const char *name);

/* `for (wait = 0; wait < count; wait++) ;` on the 586: count * 60 ns of CPU time; a tick inside
 * it is processed and may preempt, as for kernel.burn. */
void rt_spin(unsigned long count);
/* `ns` of CPU time (any computation the program wants to account for). */
void rt_burn_ns(unsigned long long ns);
/* The controller's virtual clock, ns since the run began. */
unsigned long long rt_now_ns(void);

/* Host hooks (not in the listing; the Python program's Blackboard hooks):
 * rt_behaviour(name): the arbitrator selected `name` (a change is reported as a "behaviour"
 *   event and rides on the quantum's status to the world, which draws the trajectory with it);
 * rt_result(outcome, reason): the mission is over ("success" | "failure"); the world stops the
 *   run at the end of this quantum;
 * rt_event(kind, json_fields): an event {"t": now, "kind": kind, <fields>} where json_fields is
 *   the inside of a JSON object, e.g. "\"what\": \"no-map\"", or "" for none;
 * rt_sonar_packet(d): an accepted sonar packet, its nine distances (inches) go to sonar.csv;
 * rt_report(key, json_value): set summary.json's controller field `key` ("map",
 *   "navigation", ...) to the JSON text `json_value` (the last call for a key wins). */
void rt_behaviour(const char *name);
void rt_result(const char *outcome, const char *reason);
void rt_event(const char *kind, const char *json_fields);
void rt_sonar_packet(const unsigned int distance[9]);
void rt_report(const char *key, const char *json_value);

/* End the program now, as returning to DOS did (PC_DOSReturn): its files are flushed, the host
 * reports "program-exited" and the rest of the run goes on with the CPU silent. */
void rt_exit(void);

#ifdef __cplusplus
}
#endif

#endif
