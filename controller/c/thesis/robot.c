/*
*****************************************************************************
*
*           Robot Control Software Version 1.0
*
*           Written By Mark Leyden
*
*           3 February 2000
*
*****************************************************************************
*
* Appendix 4 of the thesis (M. Leyden, University of Limerick, 2000) in C for the
* emulated robot, built with gcc against controller/c/runtime (Borland inportb/outportb,
* MicroC/OS-II 2.x, 200 Hz tick, 1 us per I/O cycle).
*
* What is printed is transcribed as printed, with the OCR repaired (line breaks inside
* statements and comments joined, `OOH`/`OFH` read as 00H/0FH; the comment opener that turns
* Obstacle_Avoidance and Follow_Light into comments in the printed file removed: the missions
* use them).
* What is lost (the pages missing from the listing) is rebuilt to do exactly what the Python
* rendering in controller/ does: the same reconstructions and the same default policies, each
* documented where it acts, with the Python function it follows named. The Python controller's
* bus cycles are the reference (tests/test_c_controller.py compares them).
*
* Borland C for 16-bit DOS has 16-bit int and 32-bit long; gcc on the host has 32-bit int and
* 64-bit long. Where the width changes what the program computes, the Borland width is kept
* with the MicroC/OS-II type names: INT16U for `unsigned int distance[]` (the sonar readings
* wrap at 16 bits as sscanf stores them), INT16S for `int node_distance_to_previous[]`, INT32U
* for `unsigned long` (node distances wrap at 32 bits). Intermediate arithmetic (diff,
* left_o...) is done in the host's int, as the Python does with its unbounded integers. Floating
* point is double, in the Python's order of operations.
*
* The chapter 5 fuzzy navigator (mission fuzzy) is not in the listing: fuzzy.c, beside it, with
* what the two share in thesis.h.
*
* Host hooks (not in the listing) are the Python Blackboard's: rt_event for its events, rt_behaviour
* for the arbitrator's selection, rt_result for the mission's end, rt_report for the summary's
* map and navigation, rt_sonar_packet for sonar.csv. They cost no virtual time, as in Python.
*****************************************************************************
*/

#include "includes.h"
#include <math.h>

#include "thesis.h"

/* Double arithmetic rounds as the Python's does, operation by operation: no a * b + c fused into
 * one rounding, whatever -march the program is built with. */
#pragma GCC optimize ("fp-contract=off")

#define TASK_STK_SIZE      512 /* Size of each task's stacks (# of WORDS) */

#define TASK_START_ID      0   /* Application tasks IDs */
#define TASK_SONAR_ID      1
#define TASK_MOTOR_ID      2
#define TASK_CRUISE_ID     3
#define TASK_ARBITRATOR_ID 4
#define TASK_LIGHT_ID      5
#define TASK_TARGET_ID     6
#define TASK_EDGE_ID       7
#define TASK_MAP_ID        8
#define TASK_LEFT_WALL_ID  9
#define TASK_CONCAVE_ID    10
#define TASK_CONVEX_ID     11
#define TASK_RIGHT_WALL_ID 12
#define TASK_NAVIGATE_ID   13
#define TASK_LOCALIZATION_ID 14
#define TASK_SEARCH_FOR_WALL_ID 15

#define TASK_START_PRIO    10 /* Application tasks priorities */
#define TASK_SONAR_PRIO    11
#define TASK_MOTOR_PRIO    12
#define TASK_CRUISE_PRIO          13
#define TASK_ARBITRATOR_PRIO     14
#define TASK_LIGHT_PRIO          15
#define TASK_TARGET_PRIO        16
#define TASK_EDGE_PRIO          17
#define TASK_MAP_PRIO           18
#define TASK_LEFT_WALL_PRIO     19
#define TASK_CONCAVE_PRIO       20
#define TASK_CONVEX_PRIO        21
#define TASK_RIGHT_WALL_PRIO    22
#define TASK_NAVIGATE_PRIO      23
#define TASK_LOCALIZATION_PRIO  24
#define TASK_SEARCH_FOR_WALL_PRIO 25

/* Address of com port 2 */
#define PORT1 0x2F8

/* Motor definitions */
#define forward 0
#define reverse 1
#define LEFT    1
#define RIGHT   0

#define true    1
#define false   0

/* Register definitions for the 8255 */
#define ppi_control  0x303
#define ppi_portc   0x302
#define ppi_portb   0x301
#define ppi_porta   0x300
#define ppi_control2 0x30B
#define ppi_portc2  0x30A
#define ppi_portb2  0x309

/* Register definitions for the ADC */
#define adc_in1      0x310
#define adc_in2      0x311

#define con          100
#define convex       0
#define concave     1
#define door         2

unsigned char cruise_left_motor_speed;
unsigned char cruise_right_motor_speed;
unsigned char cruise_left_motor_direction;
unsigned char cruise_right_motor_direction;

unsigned char avoid_left_motor_speed;
unsigned char avoid_right_motor_speed;
unsigned char avoid_left_motor_direction;
unsigned char avoid_right_motor_direction;

unsigned char light_left_motor_speed;
unsigned char light_right_motor_speed;
unsigned char light_left_motor_direction;
unsigned char light_right_motor_direction;

unsigned char follow_left_motor_speed;
unsigned char follow_right_motor_speed;
unsigned char follow_left_motor_direction;
unsigned char follow_right_motor_direction;

unsigned char concave_left_motor_speed;
unsigned char concave_right_motor_speed;
unsigned char concave_left_motor_direction;
unsigned char concave_right_motor_direction;

unsigned char convex_left_motor_speed;
unsigned char convex_right_motor_speed;
unsigned char convex_left_motor_direction;
unsigned char convex_right_motor_direction;

unsigned char search_left_motor_speed;
unsigned char search_right_motor_speed;
unsigned char search_left_motor_direction;
unsigned char search_right_motor_direction;

unsigned int obstacle_avoidance_behaviour_active;
unsigned int cruise_behaviour_active;
unsigned int light_following_behaviour_active;
unsigned int edge_following_behaviour_active;
unsigned int convex_corner_or_door_behaviour_active;
unsigned int concave_corner_behaviour_active;
unsigned int left_wall_following_behaviour_active;
unsigned int right_wall_following_behaviour_active;
unsigned int search_for_wall_behaviour_active;
unsigned int navigation_behaviour_active;

INT16U distance[20];                     /* unsigned int: 16 bits in Borland C */
unsigned int convex_corner;
unsigned int concave_corner;
unsigned int door_detected;

unsigned int concave_corner_complete;
INT32U distance_behind;                  /* unsigned long */
INT32U distance_to_start_of_convex_corner_or_door;

int num_nodes;
int count;
int stop;
int counter;
int node_type[3];
INT16S node_distance_to_previous[3];     /* int: 16 bits in Borland C */
int current_node;
int locked_onto_left_wall;
int locked_onto_right_wall;
int map_exists;

/* Helper Functions */
unsigned char Read_Register(unsigned int motor, unsigned char reg_address);
void Write_To_Register(unsigned int motor, unsigned char reg_address, unsigned char value);
void Goto_Position(unsigned int motor, INT32U distance, unsigned char direction);
void Set_Integral_Velocity(unsigned int motor, unsigned char velocity,
                           unsigned char acceleration, unsigned char direction);
void Set_Trapezoid_Profile_Move(unsigned int motor, INT32U distance, unsigned char velocity,
                                unsigned char acceleration, unsigned char direction);
INT32U Read_Actual_Position(unsigned int motor);
unsigned int _min(unsigned int x, unsigned int y);
void Clear_Motor_Flag_Registers(void);
void Reset_Motor_Counters(void);
unsigned char Lsb2Msb(unsigned char ch);
void Write_Nodes_To_File(void);

/* Task Functions */
void Acquire_Sonar_Data(void *data);
void Obstacle_Avoidance(void *data);
void Cruise(void *data);
void Arbitrator(void *data);
void Follow_Light(void *data);
void Goto_Target(void *data);
void Mapping(void *data);
void Follow_Left_Wall(void *data);
void Follow_Right_Wall(void *data);
void Detect_Concave_Corner(void *data);
void Detect_Convex_Corner_Or_Door(void *data);
void Navigate(void *data);
void Localization(void *data);
void Search_For_Wall(void *data);
void TaskStart(void *data);

OS_STK TaskStartStk[TASK_STK_SIZE];
OS_STK Acquire_Sonar_DataStk[TASK_STK_SIZE];
OS_STK MotorStk[TASK_STK_SIZE];          /* named by the commented-out create; not declared in print */
OS_STK CruiseStk[TASK_STK_SIZE];
OS_STK ArbitratorStk[TASK_STK_SIZE];
OS_STK LightStk[TASK_STK_SIZE];
OS_STK TargetStk[TASK_STK_SIZE];
OS_STK MapStk[TASK_STK_SIZE];
OS_STK LeftWallStk[TASK_STK_SIZE];
OS_STK RightWallStk[TASK_STK_SIZE];
OS_STK ConcaveStk[TASK_STK_SIZE];
OS_STK ConvexStk[TASK_STK_SIZE];
OS_STK NavigateStk[TASK_STK_SIZE];
OS_STK LocalizationStk[TASK_STK_SIZE];
OS_STK Search_For_WallStk[TASK_STK_SIZE];

struct node_structure
{
    int type;
    int next;
    INT32U distance_to_next;             /* unsigned long */
    int previous;
    INT32U distance_to_previous;
} node[100];

struct temp_node_structure
{
    int type;
    int next;
    INT32U distance_to_next;
    int previous;
    INT32U distance_to_previous;
} temp_node[100];

/* ---------------------------------------------------------------- host hooks (not in the listing)
 * The Python Blackboard's report/emit, mission_result, navigation and map_nodes(), as runtime
 * calls (controller/blackboard.py). None of them touches a port or the clock. */

static const char *mission = "map";
static const char *type_names[3] = { "convex", "concave", "door" };

/* Navigation status for summary.json: the Python's bb.navigation dict (keys in its order). */
static struct {
    int localised_at_node, reached_node, success;
    int localised_at_map_node, reached_map_node;
    int have_localised_map_node, have_reached_map_node;
} nav;

const char *Param(const char *name, const char *otherwise)
{
    const char *v = rt_param(name);
    return (v != NULL && v[0] != '\0') ? v : otherwise;
}

/* A JSON string of `len` bytes read as latin-1 (the Python's bytes.decode("latin-1") through
 * json.dumps: non-ASCII and control characters as \u00XX). */
static void json_bytes(char *out, size_t size, const char *s, size_t len)
{
    size_t o = 0, i;
    if (size < 3) return;
    out[o++] = '"';
    for (i = 0; i < len && o + 8 < size; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c == '"' || c == '\\') { out[o++] = '\\'; out[o++] = (char)c; }
        else if (c == '\n') { out[o++] = '\\'; out[o++] = 'n'; }
        else if (c == '\r') { out[o++] = '\\'; out[o++] = 'r'; }
        else if (c == '\t') { out[o++] = '\\'; out[o++] = 't'; }
        else if (c < 0x20 || c >= 0x7F) o += (size_t)snprintf(out + o, size - o, "\\u%04x", c);
        else out[o++] = (char)c;
    }
    out[o++] = '"';
    out[o] = '\0';
}

static void json_int_or_null(char *out, size_t size, int have, int v)
{
    if (have) snprintf(out, size, "%d", v);
    else snprintf(out, size, "null");
}

static void emit_landmark(const char *type, const char *stage)
{
    char f[96];
    snprintf(f, sizeof f, "\"type\": \"%s\", \"stage\": \"%s\"", type, stage);
    rt_event("landmark", f);
}

/* bb.map_nodes() for summary.json's "map": the nodes 0..num_nodes-1 as held. Called wherever
 * the listing changes node[] or num_nodes, before the next I/O, so the run's summary holds the
 * map as the Python host would read it at any moment the run can end. */
static void report_map(void)
{
    static char buf[100 * 160 + 8];
    size_t o = 0;
    int i, n = num_nodes < 0 ? 0 : (num_nodes > 100 ? 100 : num_nodes);
    buf[o++] = '[';
    for (i = 0; i < n; i++) {
        struct node_structure *p = &node[i];
        char type[16];
        if (p->type >= 0 && p->type < 3) snprintf(type, sizeof type, "\"%s\"", type_names[p->type]);
        else snprintf(type, sizeof type, "\"%d\"", p->type);
        o += (size_t)snprintf(buf + o, sizeof buf - o,
                              "%s{\"node\": %d, \"type\": %s, \"next\": %d, \"distance_to_next\": %lu, "
                              "\"previous\": %d, \"distance_to_previous\": %lu}",
                              i ? ", " : "", i, type, p->next, (unsigned long)p->distance_to_next,
                              p->previous, (unsigned long)p->distance_to_previous);
    }
    buf[o++] = ']';
    buf[o] = '\0';
    rt_report("map", buf);
}

static void report_navigation(void)
{
    char a[16], b[16], buf[256];
    size_t o;
    json_int_or_null(a, sizeof a, nav.have_localised_map_node, nav.localised_at_node);
    json_int_or_null(b, sizeof b, nav.have_reached_map_node, nav.reached_node);
    o = (size_t)snprintf(buf, sizeof buf, "{\"localised_at_node\": %s, \"reached_node\": %s, "
                         "\"success\": %s", a, b, nav.success ? "true" : "null");
    /* the keys the Python adds later follow, in the order they are first set */
    if (nav.have_localised_map_node)
        o += (size_t)snprintf(buf + o, sizeof buf - o, ", \"localised_at_map_node\": %d",
                              nav.localised_at_map_node);
    if (nav.have_reached_map_node)
        o += (size_t)snprintf(buf + o, sizeof buf - o, ", \"reached_map_node\": %d",
                              nav.reached_map_node);
    snprintf(buf + o, sizeof buf - o, "}");
    rt_report("navigation", buf);
}

static void mission_result(const char *outcome, const char *reason)
{
    rt_result(outcome, reason);
}

static const char *missions[] = { "cruise", "wander", "light", "edge", "map", "navigate", "fuzzy" };

void main (void)
{
    unsigned int m;

    /* Host: the mission (controller/program.py main refuses an unknown one before any I/O). */
    mission = Param("mission", "map");
    for (m = 0; m < sizeof missions / sizeof missions[0]; m++)
        if (strcmp(mission, missions[m]) == 0) break;
    if (m == sizeof missions / sizeof missions[0])
    {
        fprintf(stderr, "unknown mission '%s' (one of cruise, wander, light, edge, map, navigate, fuzzy)\n",
                mission);
        rt_exit();
    }

    /* Set up serial communications for com port two.
       Baud rate is set to 2400. */
    outportb(PORT1 + 1, 0);
    outportb(PORT1 + 3, 0x80);
    outportb(PORT1 + 0, 0x30);
    outportb(PORT1 + 1, 0x00);
    outportb(PORT1 + 3, 0x03);
    outportb(PORT1 + 2, 0xC7);
    outportb(PORT1 + 4, 0x0B);

    /* Initialize variables */
    counter = 0;
    num_nodes = 0;
    stop = 0;
    count = 0;
    distance_behind = 0;
    current_node = -1;
    convex_corner = false;
    concave_corner = false;
    door_detected = false;
    concave_corner_complete = false;
    locked_onto_left_wall = false;
    locked_onto_right_wall = false;
    map_exists = true;

    cruise_behaviour_active = 0;
    obstacle_avoidance_behaviour_active = 0;
    light_following_behaviour_active = 0;
    edge_following_behaviour_active = 0;
    left_wall_following_behaviour_active = 0;
    right_wall_following_behaviour_active = 0;
    concave_corner_behaviour_active = 0;
    convex_corner_or_door_behaviour_active = 0;
    search_for_wall_behaviour_active = 0;
    navigation_behaviour_active = 0;

    report_map();
    report_navigation();

    OSTimeDlyHMSM(0, 0, 2, 0);

    OSInit();                /* Initialize uC/OS-II */
    PC_DOSSaveReturn();      /* Save environment to return to DOS */
    PC_VectSet(uCOS, OSCtxSw); /* Install uC/OS-II's context switch vector */

    OSTaskCreateExt(TaskStart, (void *)0, &TaskStartStk[TASK_STK_SIZE-1], TASK_START_PRIO,
                    TASK_START_ID, &TaskStartStk[0], TASK_STK_SIZE, (void *)0,
                    OS_TASK_OPT_STK_CHK | OS_TASK_OPT_STK_CLR);
    OSStart();              /* Start multitasking */
}

/* OSTaskCreateExt as the listing writes every create: the task's own stack, its ID. */
static void Create(void (*task)(void *), OS_STK *stk, INT8U prio, INT16U id)
{
    OSTaskCreateExt(task, (void *)0, &stk[TASK_STK_SIZE-1], prio,
                    id, &stk[0], TASK_STK_SIZE, (void *)0,
                    OS_TASK_OPT_STK_CHK | OS_TASK_OPT_STK_CLR);
}

static int is_mission(const char *name)
{
    return strcmp(mission, name) == 0;
}

void TaskStart(void *data)
{
    data = data;                /* Prevent compiler warning */

    OS_ENTER_CRITICAL();
    PC_VectSet(0x08, OSTickISR); /* Install uC/OS-II's clock tick ISR */
    PC_SetTickRate(OS_TICKS_PER_SEC); /* Reprogram tick rate */
    OS_EXIT_CRITICAL();

    OSStatInit();                /* Initialize uC/OS-II's statistics */

    /* The printed TaskStart creates Acquire_Sonar_Data, Arbitrator, Follow_Left_Wall,
     * Follow_Right_Wall, Detect_Concave_Corner and (on the lost page) the rest of the map set;
     * the other missions are the task sets of controller/program.py MISSIONS, created in its
     * order (every task is below TaskStart, so the order changes nothing until TaskStart waits).
     * As printed, between the sonar's create and the Arbitrator's, the other behaviours are
     * commented out (Edge_Following is defined nowhere in the listing):
     *
     *   OSTaskCreateExt(Obstacle_Avoidance, (void *)0, &MotorStk[TASK_STK_SIZE-1], TASK_MOTOR_PRIO,
     *                   TASK_MOTOR_ID, &MotorStk[0], TASK_STK_SIZE, (void *)0,
     *                   OS_TASK_OPT_STK_CHK | OS_TASK_OPT_STK_CLR);
     *   OSTaskCreateExt(Cruise, ... TASK_CRUISE_PRIO, TASK_CRUISE_ID, &CruiseStk[0], ...);
     *   OSTaskCreateExt(Follow_Light, ... TASK_LIGHT_PRIO, TASK_LIGHT_ID, &LightStk[0], ...);
     *   OSTaskCreateExt(Goto_Target, ... TASK_TARGET_PRIO, TASK_TARGET_ID, &TargetStk[0], ...);
     *   OSTaskCreateExt(Edge_Following, (void *)0, &EdgeStk[TASK_STK_SIZE-1], TASK_EDGE_PRIO,
     *                   TASK_EDGE_ID, &LightStk[0], TASK_STK_SIZE, (void *)0, ...);
     */
    if (is_mission("navigate")) {
        const char *path = Param("map", NULL);
        FILE *f = path ? fopen(path, "rb") : NULL;
        if (f != NULL) fclose(f);
        else {
            char fields[600], p[512];
            if (path) json_bytes(p, sizeof p, path, strlen(path));
            else snprintf(p, sizeof p, "null");
            snprintf(fields, sizeof fields, "\"what\": \"no-map\", \"path\": %s", p);
            rt_event("mission", fields);
            snprintf(fields, sizeof fields, "navigate: no location.map at %s%s%s",
                     path ? "'" : "", path ? path : "None", path ? "'" : "");
            mission_result("failure", fields);
        }
    }
    if (is_mission("fuzzy")) {          /* fuzzy_navigator.py create_tasks */
        if (!Fuzzy_Init()) rt_exit();
        Create(Acquire_Sonar_Data, Acquire_Sonar_DataStk, TASK_SONAR_PRIO, TASK_SONAR_ID);
        Create(Fuzzy_Navigator, TargetStk, TASK_TARGET_PRIO, TASK_TARGET_ID);
    } else {
        Create(Acquire_Sonar_Data, Acquire_Sonar_DataStk, TASK_SONAR_PRIO, TASK_SONAR_ID);
        if (is_mission("cruise")) {
            Create(Cruise, CruiseStk, TASK_CRUISE_PRIO, TASK_CRUISE_ID);
            Create(Arbitrator, ArbitratorStk, TASK_ARBITRATOR_PRIO, TASK_ARBITRATOR_ID);
        } else if (is_mission("wander") || is_mission("light")) {
            Create(Obstacle_Avoidance, MotorStk, TASK_MOTOR_PRIO, TASK_MOTOR_ID);
            Create(Cruise, CruiseStk, TASK_CRUISE_PRIO, TASK_CRUISE_ID);
            Create(Arbitrator, ArbitratorStk, TASK_ARBITRATOR_PRIO, TASK_ARBITRATOR_ID);
            if (is_mission("light"))
                Create(Follow_Light, LightStk, TASK_LIGHT_PRIO, TASK_LIGHT_ID);
        } else {                             /* edge, map, navigate */
            Create(Arbitrator, ArbitratorStk, TASK_ARBITRATOR_PRIO, TASK_ARBITRATOR_ID);
            Create(Follow_Left_Wall, LeftWallStk, TASK_LEFT_WALL_PRIO, TASK_LEFT_WALL_ID);
            Create(Follow_Right_Wall, RightWallStk, TASK_RIGHT_WALL_PRIO, TASK_RIGHT_WALL_ID);
            Create(Detect_Concave_Corner, ConcaveStk, TASK_CONCAVE_PRIO, TASK_CONCAVE_ID);
            Create(Detect_Convex_Corner_Or_Door, ConvexStk, TASK_CONVEX_PRIO, TASK_CONVEX_ID);
            Create(Search_For_Wall, Search_For_WallStk, TASK_SEARCH_FOR_WALL_PRIO,
                   TASK_SEARCH_FOR_WALL_ID);
            if (!is_mission("edge")) {
                Create(Mapping, MapStk, TASK_MAP_PRIO, TASK_MAP_ID);
                Create(Navigate, NavigateStk, TASK_NAVIGATE_PRIO, TASK_NAVIGATE_ID);
                Create(Localization, LocalizationStk, TASK_LOCALIZATION_PRIO, TASK_LOCALIZATION_ID);
            }
        }
    }

    /* The end of TaskStart is on a missing page: rebuilt as the MicroC/OS-II examples' end, an
     * endless loop with a 1 s delay (controller/program.py TaskStart). */
    while (1)
    {
        OSTimeDlyHMSM(0, 0, 1, 0);
    }
}

/*****************************************************************************
*
*                               Sonar Acquisition Routine
*
* ... of the packet. The function constantly polls the serial port for any
* received characters. Initially, the function waits till a start character
* is received. Once this is received, the next 27 bytes are stored in an
* array. After this, the function waits till the END character is received.
* Following this, the function processes the 27 bytes received and stores
* the range readings for each of the ultrasonic sensors in a series of global
* variables. These variables can then be read by any other function.
*
*****************************************************************************/

/* Host hooks of an accepted packet (controller/sonar.py _accept): the sscanf-short event when the
 * conversions stopped early, then the packet for sonar.csv. */
static void Report_Packet(const char *sentence, int converted)
{
    unsigned int d[9];
    int i;
    if (converted < 9) {
        char body[200], fields[300];
        json_bytes(body, sizeof body, sentence, 28);
        snprintf(fields, sizeof fields, "\"wire\": \"sonar-serial\", \"what\": \"sscanf-short\", "
                 "\"converted\": %d, \"body\": %s", converted, body);
        rt_event("protocol", fields);
    }
    for (i = 0; i < 9; i++) d[i] = distance[i];
    if (is_mission("fuzzy")) Fuzzy_Packet();   /* fuzzy_navigator.py chains it before the host's */
    rt_sonar_packet(d);
}

static void Report_Rejected(const char *sentence, int ch)
{
    char body[200], fields[300];
    json_bytes(body, sizeof body, sentence, 28);
    snprintf(fields, sizeof fields, "\"reason\": \"no-end-marker\", \"byte\": %d, \"body\": %s",
             ch, body);
    rt_event("packet-rejected", fields);
}

void Acquire_Sonar_Data(void *data)
{
    int c, ch, counter, start_char;
    /* Zeroed here (the listing's is not initialised): bytes 0..27 are the packet, byte 28 stays
     * NUL so sscanf reads a C string. */
    char sentence[50] = { 0 };
    int v[9], n, i;

    data = data;

    start_char = FALSE;
    counter = 0;

    while (1)
    {
        c = inportb(PORT1 + 5);
        if (c & 1)
        {
            ch = inportb(PORT1);

            if (start_char == FALSE && ch == 'S') start_char = TRUE;
            else if (start_char == TRUE)
            {
                sentence[counter++] = ch;
                if (counter == 27) sentence[counter] = '\n';
                if (counter == 28)
                {
                    if (ch == 'E')
                    {
                        /* The printed format has eight %3d for nine addresses (robot.md §6: one
                         * was lost): nine conversions. Each converted value is stored as the
                         * 16-bit unsigned int the listing's &distance[i] points to; the
                         * unconverted ones keep their values, as sscanf leaves them. */
                        n = sscanf(sentence, "%3d%3d%3d%3d%3d%3d%3d%3d%3d",
                                   &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6], &v[7], &v[8]);
                        if (n < 0) n = 0;
                        for (i = 0; i < n; i++) distance[i] = (INT16U)v[i];
                        Report_Packet(sentence, n);
                    }
                    else Report_Rejected(sentence, ch);
                    start_char = FALSE;
                    counter = 0;
                }
            }
        }
        /* Policy "delay inside the loop" (controller/sonar.py): printed after the `while (1)`
         * loop, where this priority-11 task would never delay and every lower task would
         * starve; the comment and the text say the port is polled every 5 ms. */
        OSTimeDlyHMSM(0, 0, 0, 5);
    }
}

/*****************************************************************************
*
*                               Obstacle Avoidance Routine
*
* This function is the obstacle avoidance behaviour. Depending on which
* sensor detects an obstacle, the speed of the motors is increased and
* decreased by varying amounts. The behaviour will only become active if an
* obstacle is detected within a certain range.
*
*****************************************************************************/

void Obstacle_Avoidance(void *data)
{
    unsigned int index;
    unsigned int s[9];
    int left_o, right_o;
    int speed_l, speed_r;
    int temp;
    int triggered;
    //int w_l[6] = { 1, 2, 0, -9, -5, -2 };
    //int w_r[6] = { -2, -5, -9, 0, 2, 1 };
    int w_l[6] = { 1, 2, 0, -9, -3, -2 };
    int w_r[6] = { -2, -3, -9, 0, 2, 1 };
    int cond[6] = { 15, 18, 20, 20, 18, 15 };

    data = data;

    //outportb(ppi_control2, 0x83);
    //outportb(ppi_portc2, 0xF0);

    Write_To_Register(LEFT, 0x00, 0x00);
    Write_To_Register(LEFT, 0x02, 0x00);
    Write_To_Register(LEFT, 0x03, 0x00);
    Write_To_Register(LEFT, 0x04, 0x00);
    Write_To_Register(LEFT, 0x05, 0x00);

    Write_To_Register(RIGHT, 0x00, 0x00);
    Write_To_Register(RIGHT, 0x02, 0x00);
    Write_To_Register(RIGHT, 0x03, 0x00);
    Write_To_Register(RIGHT, 0x04, 0x00);
    Write_To_Register(RIGHT, 0x05, 0x00);

    Write_To_Register(RIGHT, 0x13, 0x00); // Sets actual position counter to zero
    Write_To_Register(RIGHT, 0x0F, 0xFF); // Sets sample timer period to 4096 uS
    Write_To_Register(RIGHT, 0x05, 0x03);
    Write_To_Register(LEFT, 0x13, 0x00); // Sets actual position counter to zero
    Write_To_Register(LEFT, 0x0F, 0xFF); // Sets sample timer period to 4096 uS
    Write_To_Register(LEFT, 0x05, 0x03);

    while (1)
    {
        s[0] = distance[6];
        s[1] = distance[7];
        s[2] = distance[8];
        s[3] = distance[0];
        s[4] = distance[1];
        s[5] = distance[2];

        left_o = 0;
        right_o = 0;
        triggered = 0;

        for (index = 0; index < 6; index++)
        {
            if (s[index] < (unsigned int)cond[index])
            {
                left_o += w_l[index];
                right_o += w_r[index];
                triggered = 1;
            }
        }

        speed_l = 8 + left_o;
        speed_r = 8 + right_o;

        if (speed_l < 0)
        {
            temp = abs(speed_l);
            avoid_left_motor_speed = (unsigned char)temp;
            avoid_left_motor_direction = reverse;
        }
        else
        {
            avoid_left_motor_speed = (unsigned char)speed_l;
            avoid_left_motor_direction = forward;
        }

        if (speed_r < 0)
        {
            temp = abs(speed_r);
            avoid_right_motor_speed = (unsigned char)temp;
            avoid_right_motor_direction = reverse;
        }
        else
        {
            /* The rest of the loop is on a missing page (controller/behaviours/
             * obstacle_avoidance.py): the mirror of the left branch; the task is active when any
             * sensor is inside its condition value (4.3.1: "The behaviour will only become active
             * if an obstacle is detected within a certain range") and waits 10 ms like the
             * other tasks. */
            avoid_right_motor_speed = (unsigned char)speed_r;
            avoid_right_motor_direction = forward;
        }

        obstacle_avoidance_behaviour_active = triggered ? 1 : 0;
        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

/*****************************************************************************
*
*                               Cruise Routine (lost page)
*
* Rebuilt as controller/behaviours/cruise.py: 4.3.2 "Its sole purpose is to move the robot
* straight ahead ... there are no inputs." Speed 8 forward on both motors: Obstacle_Avoidance
* adds its weights to a base speed of 8, so an avoidance response is a change relative to
* cruising. Always active; loops with OSTimeDlyHMSM(0, 0, 0, 10) like the other tasks.
*
*****************************************************************************/

#define CRUISE_SPEED 8

void Cruise(void *data)
{
    data = data;

    while (1)
    {
        cruise_left_motor_speed = CRUISE_SPEED;
        cruise_right_motor_speed = CRUISE_SPEED;
        cruise_left_motor_direction = forward;
        cruise_right_motor_direction = forward;
        cruise_behaviour_active = 1;
        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

/*****************************************************************************
*
*                               Arbitrator Routine (lost page)
*
* Rebuilt as controller/behaviours/arbitrator.py (its docstring argues each choice): fixed
* priority subsumption (4.3.4, 4.4.8); every 10 ms the highest layer whose *_behaviour_active
* flag is set sends its speeds and directions to both HCTL-1100s with Set_Integral_Velocity;
* with no layer active both motors get speed 0. Layers, most important first: obstacle
* avoidance (Fig. 38), concave corner, convex corner or door (Fig. 55), light following,
* left/right edge following (sharing the follow_* outputs), search for wall, cruise.
* Set-up: Clear_Motor_Flag_Registers + Reset_Motor_Counters once (the listing's idiom for
* (re)starting motion; missions without Obstacle_Avoidance need it). Acceleration 36/256 counts
* per sample^2 (3.1's 2.08 rev/s reached in 0.5 s), or the run's "acceleration" option.
*
*****************************************************************************/

#define ACCELERATION 36

static const struct layer
{
    const char *name;
    unsigned int *active;
    unsigned char *ls, *ld, *rs, *rd;
} layers[] = {
    { "obstacle_avoidance", &obstacle_avoidance_behaviour_active, &avoid_left_motor_speed,
      &avoid_left_motor_direction, &avoid_right_motor_speed, &avoid_right_motor_direction },
    { "concave_corner", &concave_corner_behaviour_active, &concave_left_motor_speed,
      &concave_left_motor_direction, &concave_right_motor_speed, &concave_right_motor_direction },
    { "convex_corner_or_door", &convex_corner_or_door_behaviour_active, &convex_left_motor_speed,
      &convex_left_motor_direction, &convex_right_motor_speed, &convex_right_motor_direction },
    { "follow_light", &light_following_behaviour_active, &light_left_motor_speed,
      &light_left_motor_direction, &light_right_motor_speed, &light_right_motor_direction },
    { "follow_left_wall", &left_wall_following_behaviour_active, &follow_left_motor_speed,
      &follow_left_motor_direction, &follow_right_motor_speed, &follow_right_motor_direction },
    { "follow_right_wall", &right_wall_following_behaviour_active, &follow_left_motor_speed,
      &follow_left_motor_direction, &follow_right_motor_speed, &follow_right_motor_direction },
    { "search_for_wall", &search_for_wall_behaviour_active, &search_left_motor_speed,
      &search_left_motor_direction, &search_right_motor_speed, &search_right_motor_direction },
    { "cruise", &cruise_behaviour_active, &cruise_left_motor_speed,
      &cruise_left_motor_direction, &cruise_right_motor_speed, &cruise_right_motor_direction },
};

void Arbitrator(void *data)
{
    unsigned char acceleration;
    unsigned char ls, ld, rs, rd;
    const char *name, *selected = NULL;
    unsigned int index;

    data = data;
    acceleration = (unsigned char)atoi(Param("acceleration", "36"));

    Clear_Motor_Flag_Registers();
    Reset_Motor_Counters();

    while (1)
    {
        /* All four values are taken before the first I/O, as controller/behaviours/arbitrator.py
         * select() does: a task that preempts during the left motor's writes cannot change what
         * the right motor gets this period. */
        name = NULL;
        ls = ld = rs = rd = 0;
        for (index = 0; index < sizeof layers / sizeof layers[0]; index++)
        {
            if (*layers[index].active)
            {
                name = layers[index].name;
                ls = *layers[index].ls;
                ld = *layers[index].ld;
                rs = *layers[index].rs;
                rd = *layers[index].rd;
                break;
            }
        }
        Set_Integral_Velocity(LEFT, ls, acceleration, ld);
        Set_Integral_Velocity(RIGHT, rs, acceleration, rd);
        if (name != selected)            /* the names are the table's: one pointer each */
        {
            selected = name;
            rt_behaviour(name);
        }
        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

/*****************************************************************************
*
*                               Light Following Routine
*
*****************************************************************************/

/* Note: at OS_TICKS_PER_SEC = 200, OSTimeDlyHMSM(0, 0, 0, 1) is 0 ticks, so each read follows
 * its start by a few microseconds and returns the previous conversion (the ADC's early-read
 * policy), as in controller/behaviours/follow_light.py. */
void Follow_Light(void *data)
{
    unsigned char chl;
    unsigned char chr;
    int diff;

    data = data;

    outportb(ppi_control2, 0x93);
    outportb(ppi_portc2, 0xF0);

    //outportb(ppi_control2, 0x91);
    //outportb(ppi_portc2, 0xF0);

    while (1)
    {
        //outportb(ppi_portb2, 0x55);
        outportb(adc_in1, 0x00);
        OSTimeDlyHMSM(0, 0, 0, 1);
        chl = inportb(adc_in1);
        chl = Lsb2Msb(chl);

        OSTimeDlyHMSM(0, 0, 0, 10);

        outportb(adc_in2, 0x00);
        OSTimeDlyHMSM(0, 0, 0, 1);
        chr = inportb(adc_in2);
        chr = Lsb2Msb(chr);

        diff = (int)chl - (int)chr;

        printf("num1 = %d num2 = %d ..\n", (int)chl, (int)chr);
        OSTimeDlyHMSM(0, 0, 0, 333);

        // If the right photocell detects a light, then turn right
        if (abs(diff) > 35 && chl < chr)
        {
            light_left_motor_speed = 10;
            light_right_motor_speed = 5;
            light_left_motor_direction = forward;
            light_right_motor_direction = reverse;

            light_following_behaviour_active = 1;
        }

        // If the left photocell detects a light, then turn left
        else if (abs(diff) > 35 && chl > chr)
        {
            light_left_motor_speed = 5;
            light_right_motor_speed = 10;
            light_left_motor_direction = reverse;
            light_right_motor_direction = forward;

            light_following_behaviour_active = 1;
        }

        /* The end of the loop is on a missing page (follow_light.py): inactive when neither
         * side is brighter by more than the threshold; the usual 10 ms wait. */
        else light_following_behaviour_active = 0;

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

/*****************************************************************************
*
*                               Goto Target Routine
*
* Not created by any mission (commented out of the printed TaskStart). Its start is on a
* missing page, rebuilt as controller/behaviours/goto_target.py: PPI #2 with port C lower as
* input (0x83, as the commented-out lines in Obstacle_Avoidance), Clear_Motor_Flag_Registers +
* Reset_Motor_Counters, the start point x1 = y1 = 0. The end `while (1) ;` is a delay loop (a
* spin without I/O would hang the emulated kernel).
*
*****************************************************************************/

void Goto_Target(void *data)
{
    int x1, y1, x2, y2;
    double angle, heading, distance, wheel;

    data = data;

    outportb(ppi_control2, 0x83);
    outportb(ppi_portc2, 0xF0);
    Clear_Motor_Flag_Registers();
    Reset_Motor_Counters();

    heading = 0.;
    x1 = 0;
    y1 = 0;
    x2 = 48;
    y2 = 48;

    if (x2 > x1 && y1 == y2) heading = 90.;
    else if (x2 < x1 && y1 == y2) heading = 270.;
    else if (x1 == x2 && y1 < y2) heading = 0.;
    else if (x1 == x2 && y1 > y2) heading = 180.;

    else
    {
        angle = atan(((double)(y2 - y1) / (double)(x2 - x1)));
        angle = angle * 57.3;
        if (x2 > x1 && y2 > y1) heading = 90. - angle;
        else if (x2 < x1 && y2 < y1) heading = 270. - angle;
        else if (x2 < x1 && y2 > y1) heading = 270. - angle;
        else if (x2 > x1 && y2 < y1) heading = 90. - angle;
    }

    if (heading < 0) heading = heading + 360;
    //if (cur_heading < heading) heading -= cur_heading;
    //else heading += cur_heading;

    if (heading < 0) heading = 0 - heading;

    distance = sqrt((double)(x2 - x1)*(double)(x2 - x1) + (double)(y2 - y1)*(double)(y2 - y1));
    distance = distance / 8.29576 * 2000;
    //wheel = (14.82439 / 360 * heading) / 8.29576 * 2000;
    if (heading >= 0 && heading <= 180)
    {
        wheel = (31.0 / 360 * heading) / 8.29576 * 2000;
        Set_Trapezoid_Profile_Move(LEFT, (INT32U)wheel, 8, 15, forward);
        Set_Trapezoid_Profile_Move(RIGHT, (INT32U)wheel, 8, 15, reverse);
    }
    else
    {
        wheel = (31.0 / 360 * (360 - heading)) / 8.29576 * 2000;
        Set_Trapezoid_Profile_Move(LEFT, (INT32U)wheel, 8, 15, reverse);
        Set_Trapezoid_Profile_Move(RIGHT, (INT32U)wheel, 8, 15, forward);
    }

    while ((inportb(ppi_portc2) & 0x05) != 0x00) ;
    Set_Trapezoid_Profile_Move(LEFT, (INT32U)distance, 8, 15, forward);
    Set_Trapezoid_Profile_Move(RIGHT, (INT32U)distance, 8, 15, forward);
    while ((inportb(ppi_portc2) & 0x05) != 0x00) ;

    while (1) OSTimeDlyHMSM(0, 0, 0, 10);      /* the listing's `while (1) ;` */
}

/*****************************************************************************
*
*                    Writing To And Reading From The HCTL-1100 (3.8.9)
*
*****************************************************************************/

static void Note_Mode_Write(unsigned int motor, unsigned char reg_address);

void Write_To_Register(unsigned int motor, unsigned char reg_address, unsigned char value)
{
    Note_Mode_Write(motor, reg_address);
    outportb(ppi_control, 0x80);

    if (motor == LEFT)
    {
        outportb(ppi_portc, reg_address);
        outportb(ppi_porta, 0xFD); // ALE low
        rt_spin(con);              // for (wait = 0; wait < con; wait++) ;
        outportb(ppi_porta, 0xFA); // ALE high, CS low, R/W low
        outportb(ppi_portc, value);
        outportb(ppi_porta, 0xFE); // CS high
        outportb(ppi_porta, 0xFF); // R/W high
    }

    else if (motor == RIGHT)
    {
        outportb(ppi_portb, reg_address);
        outportb(ppi_porta, 0xDF); // ALE low
        rt_spin(con);              // for (wait = 0; wait < con; wait++) ;
        outportb(ppi_porta, 0xAF); // ALE high, CS low, R/W low
        outportb(ppi_portb, value);
        outportb(ppi_porta, 0xEF); // CS high
        outportb(ppi_porta, 0xFF); // R/W high
    }
}

unsigned char Read_Register(unsigned int motor, unsigned char reg_address)
{
    unsigned char reg_value = 0;

    outportb(ppi_control, 0x80);

    if (motor == LEFT)
    {
        outportb(ppi_portc, reg_address);
        outportb(ppi_porta, 0xFD);    // ALE low
        rt_spin(con);                 // for (wait = 0; wait < con; wait++) ;
        outportb(ppi_porta, 0xFB);    // ALE high, CS low
        outportb(ppi_porta, 0xFF);    // CS high
        outportb(ppi_porta, 0xF7);    // OE low
        outportb(ppi_control, 0x89);
        reg_value = inportb(ppi_portc);
        outportb(ppi_porta, 0xFF);    // OE high
    }

    else if (motor == RIGHT)
    {
        outportb(ppi_portb, reg_address);
        outportb(ppi_porta, 0xDF);    // ALE low
        rt_spin(con);                 // for (wait = 0; wait < con; wait++) ;
        outportb(ppi_porta, 0xBF);    // ALE high, CS low
        outportb(ppi_porta, 0xFF);    // CS high
        outportb(ppi_porta, 0x7F);    // OE low
        outportb(ppi_control, 0x82);
        reg_value = inportb(ppi_portb);
        outportb(ppi_porta, 0xFF);    // OE high
    }

    return reg_value;
}

/*****************************************************************************
*
*                               Position Control Routine
*
* This routine sets up the HCTL-1100 to perform position control. This
* performs point to point position moves with no velocity profiling. The user
* specifies a 24-bit position command which the controller compares to the
* 24-bit actual position. The position error is calculated, the full digital
* lead compensation is applied and the motor command is output. The
* controller will remain position locked at a destination until a new
* position command is given. The function takes three parameters - the
* desired motor to use (either left or right), the distance to move and the
* direction in which to move (either forward or reverse).
*
* Registers used: 00H  Flag register (all flags should be cleared)
*                 0CH  Command Position MSB (two's complement)
*                 0DH  Command Position (two's complement)
*                 0EH  Command Position LSB (two's complement)
*
* Parameters:      motor      - LEFT or RIGHT
*                  distance   - Distance to move in encoder quadrature
*                               counts. One wheel revolution is equal to
*                               2000 counts.
*                  direction  - forward or reverse
*
*****************************************************************************/

void Goto_Position(unsigned int motor, INT32U distance, unsigned char direction)
{
    INT32U temp;

    if (direction == reverse) distance = 0xFFFFFFFF - distance;
    temp = distance >> 16;
    temp &= 0x0000FF;
    Write_To_Register(motor, 0x0C, (unsigned char)temp);
    temp = distance >> 8;
    temp &= 0x0000FF;
    Write_To_Register(motor, 0x0D, (unsigned char)temp);
    temp = distance & 0x0000FF;
    Write_To_Register(motor, 0x0E, (unsigned char)temp);
}

/*****************************************************************************
*
*                               Integral Velocity Routine
*
* This routine sets up the HCTL-1100 to perform integral velocity control.
* ... (the rest of the page and the function are lost)
*
* Rebuilt as controller/motion.py Set_Integral_Velocity (its docstring holds the evidence):
* integral velocity mode as the datasheet enters it (R05H = 03H from Init/Idle with F5 set and
* F0, F3 clear; 3.8.10.2), then R3CH updates. The first call after any program-counter (R05H)
* or flag (R00H) write by anyone else runs the entry sequence 01H (Init/Idle), set F5 (R00H =
* 0DH), acceleration, velocity, 03H; later calls only rewrite the acceleration and R3CH. The
* chip cannot be asked whether it is in the mode (R07H shows only F0 and F1), so the function
* remembers it, per motor, in a static (Write_To_Register forgets it on R05H/R00H writes).
* Acceleration as Set_Trapezoid_Profile_Move writes it: R27H = 0, R26H = acceleration. Velocity:
* R3CH, 8-bit two's complement counts per sample; reverse = negative.
*
*****************************************************************************/

#define PROGRAM_COUNTER 0x05
#define FLAGS           0x00

static int integral_mode[2];             /* [RIGHT], [LEFT]: in integral velocity mode */

static void Note_Mode_Write(unsigned int motor, unsigned char reg_address)
{
    if ((reg_address == PROGRAM_COUNTER || reg_address == FLAGS) && motor <= 1)
        integral_mode[motor] = 0;
}

void Set_Integral_Velocity(unsigned int motor, unsigned char velocity,
                           unsigned char acceleration, unsigned char direction)
{
    int entering;

    if (direction == reverse) velocity = (unsigned char)(0x100 - velocity);
    entering = !integral_mode[motor & 1];
    if (entering)
    {
        Write_To_Register(motor, PROGRAM_COUNTER, 0x01); // Init/Idle
        Write_To_Register(motor, FLAGS, 0x0D);           // set F5: integral velocity
    }
    Write_To_Register(motor, 0x27, 0x00);
    Write_To_Register(motor, 0x26, acceleration);
    Write_To_Register(motor, 0x3C, velocity);
    if (entering)
    {
        Write_To_Register(motor, PROGRAM_COUNTER, 0x03); // enter the mode F5 selects
        integral_mode[motor & 1] = 1;
    }
}

/*****************************************************************************
*
*                               Trapezoidal Profile Routine
*
* This routine sets up the HCTL-1100 to perform a trapezoidal profile move.
* This performs point to point position moves while at the same time
* profiling the velocity trajectory to a trapezoid or triangle. The function
* takes five parameters - the desired motor to use (either LEFT or RIGHT),
* the distance to move, acceleration, maximum velocity and the direction in
* which to move (either forward or reverse). The HCTL-1100 computes the
* necessary profile to conform to the command data. If maximum velocity is
* reached before the distance halfway point, the profile will be trapezoidal,
* otherwise the profile will be triangular.
*
* Registers used: 00H  Flag register (F0 set to begin move)
*                 26H  Acceleration LSB
*                 27H  Acceleration MSB
*                 28H  Maximum Velocity
*                 29H  Final Position LSB
*                 2AH  Final Position
*                 2BH  Final Position MSB
*                 13H  Position Counter
*                 0CH  Command Position MSB (two's complement)
*                 0DH  Command Position (two's complement)
*                 0EH  Command Position LSB (two's complement)
*                 0FH  Sample Timer
*
* Parameters:      motor        - LEFT or RIGHT
*                  distance     - Distance to move in encoder quadrature
*                                 counts. One wheel revolution is equal to
*                                 2000 counts.
*                  velocity     - A value between 0 and 15
*                  acceleration - A value between 0 and 20
*                  direction    - forward or reverse
*
*****************************************************************************/

void Set_Trapezoid_Profile_Move(unsigned int motor, INT32U distance, unsigned char velocity,
                                unsigned char acceleration, unsigned char direction)
{
    INT32U temp;

    Write_To_Register(motor, 0x0C, 0x00); // Sets the command position to 0
    Write_To_Register(motor, 0x0D, 0x00);
    Write_To_Register(motor, 0x0E, 0x00);

    Write_To_Register(motor, 0x13, 0x00); // Sets actual position counter to zero

    Write_To_Register(motor, 0x27, 0x00);
    Write_To_Register(motor, 0x26, acceleration);

    Write_To_Register(motor, 0x28, velocity);

    /* Kept as printed: 0xFFFF (16 bits) where Goto_Position has 0xFFFFFFFF, so on the 24-bit
     * final-position register a reverse move is a positive target and drives forwards. */
    if (direction == reverse) distance = 0xFFFF - distance;
    temp = distance >> 16;
    temp &= 0x0000FF;
    Write_To_Register(motor, 0x2B, (unsigned char)temp);
    temp = distance >> 8;
    temp &= 0x0000FF;
    Write_To_Register(motor, 0x2A, (unsigned char)temp);
    temp = distance & 0x0000FF;
    Write_To_Register(motor, 0x29, (unsigned char)temp);

    Write_To_Register(motor, 0x00, 0x08);
}

/*****************************************************************************
*
*                               Actual Position Routine (lost page)
*
* Rebuilt as controller/motion.py Read_Actual_Position: the distance travelled in inches,
* counts x 8.29576 / 2000 (Mapping and Detect_Convex_Corner_Or_Door add sonar inches to it and
* compare it with node distances in inches; Goto_Target converts inches to counts with the same
* 8.29576 in per 2000 counts). The 24-bit actual position is read R14H first (reading the LSB
* latches all three bytes), then R13H, R12H, and taken as signed. The prototype's unsigned long
* is the callers' int(...) & 0xFFFFFFFF in the Python: truncated toward zero, then modulo 2^32.
*
*****************************************************************************/

#define INCHES_PER_REV 8.29576
#define COUNTS_PER_REV 2000

long Read_Actual_Counts(unsigned int motor)
{
    long lsb, mid, msb, raw;

    lsb = Read_Register(motor, 0x14);
    mid = Read_Register(motor, 0x13);
    msb = Read_Register(motor, 0x12);
    raw = (msb << 16) | (mid << 8) | lsb;
    return (raw & 0x800000) ? raw - (1L << 24) : raw;
}

INT32U Read_Actual_Position(unsigned int motor)
{
    double inches = (double)Read_Actual_Counts(motor) * INCHES_PER_REV / COUNTS_PER_REV;
    return (INT32U)(long long)inches;
}

unsigned int _min(unsigned int x, unsigned int y)
{
    return ((x < y) ? x : y);
}

void Clear_Motor_Flag_Registers(void)
{
    Write_To_Register(LEFT, 0x00, 0x00);
    Write_To_Register(LEFT, 0x02, 0x00);
    Write_To_Register(LEFT, 0x03, 0x00);
    Write_To_Register(LEFT, 0x04, 0x00);
    Write_To_Register(LEFT, 0x05, 0x00);

    Write_To_Register(RIGHT, 0x00, 0x00);
    Write_To_Register(RIGHT, 0x02, 0x00);
    Write_To_Register(RIGHT, 0x03, 0x00);
    Write_To_Register(RIGHT, 0x04, 0x00);
    Write_To_Register(RIGHT, 0x05, 0x00);
}

void Reset_Motor_Counters(void)
{
    Write_To_Register(RIGHT, 0x13, 0x00); // Sets actual position counter to zero
    Write_To_Register(RIGHT, 0x0F, 0xFF); // Sets sample timer period to 4096 uS
    Write_To_Register(RIGHT, 0x05, 0x03);
    Write_To_Register(LEFT, 0x13, 0x00); // Sets actual position counter to zero
    Write_To_Register(LEFT, 0x0F, 0xFF); // Sets sample timer period to 4096 uS
    Write_To_Register(LEFT, 0x05, 0x03);
}

unsigned char Lsb2Msb(unsigned char ch)
{
    unsigned char num;

    num = 0;

    if ((ch & 0x01) == 0x01) num = num | 0x80;
    if ((ch & 0x02) == 0x02) num = num | 0x40;
    if ((ch & 0x04) == 0x04) num = num | 0x20;
    if ((ch & 0x08) == 0x08) num = num | 0x10;
    if ((ch & 0x10) == 0x10) num = num | 0x08;
    if ((ch & 0x20) == 0x20) num = num | 0x04;
    if ((ch & 0x40) == 0x40) num = num | 0x02;
    if ((ch & 0x80) == 0x80) num = num | 0x01;

    return num;
}

void Detect_Concave_Corner(void *data)
{
    int diff;

    data = data;
    OSTimeDlyHMSM(0, 0, 2, 0);

    while (1)
    {
        if (distance[8] < 14 && left_wall_following_behaviour_active == true)
        {
            concave_corner = true;
            concave_left_motor_speed = 2;
            concave_left_motor_direction = forward;
            concave_right_motor_speed = 2;
            concave_right_motor_direction = reverse;
            concave_corner_behaviour_active = true;
            emit_landmark("concave", "detected");

            diff = distance[7] - distance[6];
            while ((diff < 1) || distance[8] < 18 || distance[0] < 18)
            {
                diff = distance[7] - distance[6];
                OSTimeDlyHMSM(0, 0, 0, 10);
            }

            concave_left_motor_speed = 0;
            concave_left_motor_direction = forward;
            concave_right_motor_speed = 0;
            concave_right_motor_direction = forward;
            OSTimeDlyHMSM(0, 0, 1, 0);
            concave_corner_complete = true;

            Clear_Motor_Flag_Registers();
            Reset_Motor_Counters();
        }

        else if (distance[8] < 14 && right_wall_following_behaviour_active == true)
        {
            concave_corner = true;
            concave_left_motor_speed = 2;
            concave_left_motor_direction = reverse;
            concave_right_motor_speed = 2;
            concave_right_motor_direction = forward;
            concave_corner_behaviour_active = true;
            emit_landmark("concave", "detected");

            diff = distance[1] - distance[2];
            while ((diff < 1) || distance[8] < 18 || distance[0] < 18)
            {
                diff = distance[1] - distance[2];
                OSTimeDlyHMSM(0, 0, 0, 10);
            }

            concave_left_motor_speed = 0;
            concave_left_motor_direction = forward;
            concave_right_motor_speed = 0;
            concave_right_motor_direction = forward;
            OSTimeDlyHMSM(0, 0, 1, 0);
            concave_corner_complete = true;

            Clear_Motor_Flag_Registers();
            Reset_Motor_Counters();
        }

        else concave_corner_behaviour_active = false;

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

/* Policy "convex_turn" (controller/behaviours/detect_convex_corner_or_door.py, where the choice
 * is argued): "text" (default) pivots through the 90 deg 4.4.3 states, speed 4 for the time
 * the outer wheel's quarter circle round the other (31.0 / 4 x 2 in = 3737 counts) takes at 4
 * counts per 4096 us sample: 3827 ms; "listing" pivots for the printed 3.5 s (82.3 deg on the
 * listing's own geometry). */
static void Convex_Pivot(void)
{
    double counts = 31.0 / 4 * 2 / 8.29576 * 2000;
    int ms = (int)nearbyint(counts / 4 * 4.096);   /* Python round(): half to even */

    if (strcmp(Param("convex_turn", "text"), "listing") == 0) OSTimeDlyHMSM(0, 0, 3, 500);
    else OSTimeDlyHMSM(0, 0, (INT8U)(ms / 1000), (INT16U)(ms % 1000));
}

void Detect_Convex_Corner_Or_Door(void *data)
{
    data = data;
    OSTimeDlyHMSM(0, 0, 2, 0);

    while (1)
    {
        if (distance[6] > 20 && distance[7] > 25 && left_wall_following_behaviour_active == true)
        {
            distance_to_start_of_convex_corner_or_door = Read_Actual_Position(LEFT);

            if (navigation_behaviour_active == true && node[current_node + 1].type == convex)
            {
                convex_corner = true;
                emit_landmark("convex", "navigating");

                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                convex_corner_or_door_behaviour_active = true;
                OSTimeDlyHMSM(0, 0, 2, 0);
                convex_left_motor_speed = 0;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 0, 500);
                convex_left_motor_speed = 0;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 4;
                convex_right_motor_direction = forward;
                Convex_Pivot();          /* printed: OSTimeDlyHMSM(0, 0, 3, 500); */
                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                while (distance[6] >= 20) OSTimeDlyHMSM(0, 0, 0, 10);
                //OSTimeDlyHMSM(0, 0, 5, 0);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
                continue;
            }

            else if (navigation_behaviour_active == true && node[current_node + 1].type == door)
            {
                door_detected = true;
                emit_landmark("door", "navigating");

                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                convex_corner_or_door_behaviour_active = true;
                OSTimeDlyHMSM(0, 0, 9, 500);
                convex_left_motor_speed = 0;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 0, 500);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
                continue;
            }

            convex_left_motor_speed = 3;
            convex_left_motor_direction = forward;
            convex_right_motor_speed = 3;
            convex_right_motor_direction = forward;
            convex_corner_or_door_behaviour_active = true;
            OSTimeDlyHMSM(0, 0, 9, 500);
            convex_left_motor_speed = 0;
            convex_left_motor_direction = reverse;
            convex_right_motor_speed = 0;
            convex_right_motor_direction = reverse;
            OSTimeDlyHMSM(0, 0, 0, 500);

            if (distance[6] > 20)
            {
                convex_left_motor_speed = 3;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 5, 0);
                convex_left_motor_speed = 0;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 0, 500);

                convex_corner = true;
                emit_landmark("convex", "detected");

                convex_left_motor_speed = 0;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 4;
                convex_right_motor_direction = forward;
                Convex_Pivot();          /* printed: OSTimeDlyHMSM(0, 0, 3, 500); */
                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                while (distance[6] >= 20) OSTimeDlyHMSM(0, 0, 0, 10);

                //OSTimeDlyHMSM(0, 0, 5, 0);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
            }

            else
            {
                door_detected = true;
                emit_landmark("door", "detected");
                while (distance[6] < 20)
                {
                    convex_left_motor_speed = 2;
                    convex_left_motor_direction = reverse;
                    convex_right_motor_speed = 2;
                    convex_right_motor_direction = reverse;
                    OSTimeDlyHMSM(0, 0, 0, 10);
                }
                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                while (distance[6] >= 20) OSTimeDlyHMSM(0, 0, 0, 10);
                //OSTimeDlyHMSM(0, 0, 2, 0);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
            }
        }

        else if (distance[2] > 20 && distance[1] > 25 && right_wall_following_behaviour_active == true)
        {
            distance_to_start_of_convex_corner_or_door = Read_Actual_Position(LEFT);

            if (navigation_behaviour_active == true && node[current_node + 1].type == convex)
            {
                convex_corner = true;
                emit_landmark("convex", "navigating");

                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                convex_corner_or_door_behaviour_active = true;
                OSTimeDlyHMSM(0, 0, 2, 0);
                convex_left_motor_speed = 0;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 0, 500);
                convex_left_motor_speed = 4;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = forward;
                Convex_Pivot();          /* printed: OSTimeDlyHMSM(0, 0, 3, 500); */
                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                while (distance[2] >= 20) OSTimeDlyHMSM(0, 0, 0, 10);
                //OSTimeDlyHMSM(0, 0, 5, 0);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
                continue;
            }

            else if (navigation_behaviour_active == true && node[current_node + 1].type == door)
            {
                door_detected = true;
                emit_landmark("door", "navigating");

                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                convex_corner_or_door_behaviour_active = true;
                OSTimeDlyHMSM(0, 0, 9, 500);
                convex_left_motor_speed = 0;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 0, 500);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
                continue;
            }

            convex_left_motor_speed = 3;
            convex_left_motor_direction = forward;
            convex_right_motor_speed = 3;
            convex_right_motor_direction = forward;
            convex_corner_or_door_behaviour_active = true;
            OSTimeDlyHMSM(0, 0, 9, 500);
            convex_left_motor_speed = 0;
            convex_left_motor_direction = reverse;
            convex_right_motor_speed = 0;
            convex_right_motor_direction = reverse;
            OSTimeDlyHMSM(0, 0, 0, 500);

            if (distance[2] > 20)
            {
                convex_left_motor_speed = 3;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 5, 0);
                convex_left_motor_speed = 0;
                convex_left_motor_direction = reverse;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = reverse;
                OSTimeDlyHMSM(0, 0, 0, 500);

                convex_corner = true;
                emit_landmark("convex", "detected");

                convex_left_motor_speed = 4;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 0;
                convex_right_motor_direction = forward;
                Convex_Pivot();          /* printed: OSTimeDlyHMSM(0, 0, 3, 500); */
                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                while (distance[2] >= 20) OSTimeDlyHMSM(0, 0, 0, 10);
                //OSTimeDlyHMSM(0, 0, 5, 0);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
            }

            else
            {
                door_detected = true;
                emit_landmark("door", "detected");
                /* Kept as printed: `<= 20` where the left-edge branch has `< 20`. */
                while (distance[2] <= 20)
                {
                    convex_left_motor_speed = 2;
                    convex_left_motor_direction = reverse;
                    convex_right_motor_speed = 2;
                    convex_right_motor_direction = reverse;
                    OSTimeDlyHMSM(0, 0, 0, 10);
                }
                convex_left_motor_speed = 3;
                convex_left_motor_direction = forward;
                convex_right_motor_speed = 3;
                convex_right_motor_direction = forward;
                while (distance[2] >= 20) OSTimeDlyHMSM(0, 0, 0, 10);
                //OSTimeDlyHMSM(0, 0, 2, 0);

                Clear_Motor_Flag_Registers();
                Reset_Motor_Counters();
            }
        }

        else convex_corner_or_door_behaviour_active = false;

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

void Follow_Left_Wall(void *data)
{
    int left_o, right_o;
    int temp;

    data = data;
    OSTimeDlyHMSM(0, 0, 2, 0);

    while (1)
    {
        if (locked_onto_left_wall == true)
        {
            if (stop == 1)
            {
                follow_left_motor_speed = 0;
                follow_left_motor_direction = forward;
                follow_right_motor_speed = 0;
                follow_right_motor_direction = forward;
                left_wall_following_behaviour_active = true;
            }

            else
            {
                left_o = 3;
                right_o = 3;

                if (distance[6] < 12) { left_o += 1; right_o -= 1; }
                if (distance[6] > 11 && distance[6] < 17) { left_o -= 1; right_o += 1; }
                if (distance[6] > 11 && distance[7] < 18) { left_o += 1; right_o -= 1; }
                if (distance[6] < 12 && distance[7] > 17) { left_o -= 1; right_o += 1; }

                if (distance[6] > 16 && distance[7] > 22) { left_o = 3; right_o = 3; }
                if (distance[6] > 11 && distance[6] < 17 && distance[7] > 30) { left_o = 3; right_o = 3; }

                temp = abs(left_o);
                follow_left_motor_speed = (unsigned char)temp;
                temp = abs(right_o);
                follow_right_motor_speed = (unsigned char)temp;

                if (left_o >= 0) follow_left_motor_direction = forward;
                else follow_left_motor_direction = reverse;
                if (right_o >= 0) follow_right_motor_direction = forward;
                else follow_right_motor_direction = reverse;

                left_wall_following_behaviour_active = true;
            }
        }

        else left_wall_following_behaviour_active = false;

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

void Follow_Right_Wall(void *data)
{
    int left_o, right_o;
    int temp;

    data = data;
    OSTimeDlyHMSM(0, 0, 2, 0);

    while (1)
    {
        if (locked_onto_right_wall == true)
        {
            if (stop == 1)
            {
                follow_left_motor_speed = 0;
                follow_left_motor_direction = forward;
                follow_right_motor_speed = 0;
                follow_right_motor_direction = forward;
                right_wall_following_behaviour_active = true;
            }
            else
            {
                left_o = 3;
                right_o = 3;

                if (distance[2] < 12) { left_o -= 1; right_o += 1; }
                if (distance[2] > 11 && distance[2] < 17) { left_o += 1; right_o -= 1; }
                if (distance[2] > 11 && distance[1] < 18) { left_o -= 1; right_o += 1; }
                if (distance[2] < 12 && distance[1] > 17) { left_o += 1; right_o -= 1; }

                if (distance[2] > 16 && distance[1] > 22) { left_o = 3; right_o = 3; }
                /* Kept as printed: distance[7], the LEFT diagonal, where the mirror of
                 * Follow_Left_Wall would test distance[1]. */
                if (distance[2] > 11 && distance[2] < 17 && distance[7] > 30) { left_o = 3; right_o = 3; }

                temp = abs(left_o);
                follow_left_motor_speed = (unsigned char)temp;
                temp = abs(right_o);
                follow_right_motor_speed = (unsigned char)temp;

                if (left_o >= 0) follow_left_motor_direction = forward;
                else follow_left_motor_direction = reverse;
                if (right_o >= 0) follow_right_motor_direction = forward;
                else follow_right_motor_direction = reverse;

                right_wall_following_behaviour_active = true;
            }
        }

        else right_wall_following_behaviour_active = false;

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

/* The listing's ±25 % test, `(float)local >= (float)stored*0.75 && ... <= (float)stored*1.25`,
 * in double as the Python's within() computes it. */
static int Within(INT16S local, INT32U stored)
{
    return (double)stored * 0.75 <= (double)local && (double)local <= (double)stored * 1.25;
}

/*****************************************************************************
*
*                               Mapping Routine
*
*****************************************************************************/

static void Report_Node(int n, INT32U distance_travelled)
{
    char f[128];
    snprintf(f, sizeof f, "\"node\": %d, \"type\": \"%s\", \"distance_to_previous\": %lu", n,
             type_names[node[n].type], (unsigned long)distance_travelled);
    rt_event("node", f);
}

void Mapping(void *data)
{
    INT32U distance_travelled;
    int index;
    char reason[64];
    data = data;

    while (1)
    {
        if (map_exists == true)
        {
            OSTimeDlyHMSM(0, 0, 0, 10);
            continue;
        }

        if (concave_corner_complete == true)
        {
            distance_behind = distance[4];
            concave_corner_complete = false;
        }

        if (convex_corner == true || concave_corner == true || door_detected == true)
        {
            distance_travelled = Read_Actual_Position(LEFT);
            /*if (door_detected == true) distance_travelled = distance_travelled + distance_behind + 8 - 32;
            if (concave_corner == true) distance_travelled = distance_travelled + (distance[8] + distance_behind + 15);
            if (convex_corner == true) distance_travelled = distance_travelled + distance_behind + 8;*/
            if (concave_corner == true) distance_travelled = distance_travelled + (distance[8] + distance_behind + 15);
            if (convex_corner == true || door_detected == true) distance_travelled = distance_to_start_of_convex_corner_or_door + distance_behind + 8;

            if (convex_corner == true) node[num_nodes].type = convex;
            else if (concave_corner == true) node[num_nodes].type = concave;
            else if (door_detected == true) node[num_nodes].type = door;
            else node[num_nodes].type = door;   /* Python landmark_type(): door when no flag is left */
            if (num_nodes != 0)
            {
                if (node[num_nodes - 1].type == door) distance_travelled = distance_travelled + 32 - distance_behind - 8;
                if (node[num_nodes - 1].type == convex) distance_travelled = distance_travelled - distance_behind - 8;
                node[num_nodes - 1].next = num_nodes;
                node[num_nodes - 1].distance_to_next = distance_travelled;
                node[num_nodes].previous = num_nodes - 1;
                node[num_nodes].distance_to_previous = distance_travelled;
            }

            node_type[count] = node[num_nodes].type;
            node_distance_to_previous[count++] = (INT16S)distance_travelled;
            Report_Node(num_nodes, distance_travelled);

            //if (num_nodes > 4) { Write_Nodes_To_File(); stop = 1; return; }

            if (num_nodes >= 4 && count == 2)
            {
                for (index = 0; index < num_nodes - 4; index++)
                {
                    if (node_type[0] == node[index].type &&
                        node_type[1] == node[index + 1].type &&
                        Within(node_distance_to_previous[0], node[index].distance_to_previous) &&
                        Within(node_distance_to_previous[1], node[index + 1].distance_to_previous))
                    {
                        node[0].previous = num_nodes - 3;
                        node[0].distance_to_previous = node[num_nodes - 2].distance_to_previous;
                        node[num_nodes - 3].next = 0;
                        num_nodes -= 2;
                        report_map();
                        //if (nodes_written == 0)
                        Write_Nodes_To_File();
                        //nodes_written = 1;
                        stop = 1;
                        snprintf(reason, sizeof reason, "map closed with %d nodes", num_nodes);
                        mission_result("success", reason);
                        return;
                    }
                }
            }
            if (count == 2)
            {
                node_type[0] = node_type[1];
                node_distance_to_previous[0] = node_distance_to_previous[1];
                count = 1;
            }

            num_nodes++;
            convex_corner = false;
            concave_corner = false;
            door_detected = false;
            report_map();

            Clear_Motor_Flag_Registers();
            Reset_Motor_Counters();
        }

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

/* The %ld of a Borland int and unsigned long (controller/mapfile.py _int16/_long32). */
static int As_Int16(int v) { return (INT16S)(INT16U)v; }
static long As_Long32(INT32U v) { return (long)(INT32S)v; }

static void Put_Int16(FILE *f, int v)
{
    fputc(v & 0xFF, f);
    fputc((v >> 8) & 0xFF, f);
}

static void Put_Long32(FILE *f, INT32U v)
{
    fputc((int)(v & 0xFF), f);
    fputc((int)((v >> 8) & 0xFF), f);
    fputc((int)((v >> 16) & 0xFF), f);
    fputc((int)((v >> 24) & 0xFF), f);
}

void Write_Nodes_To_File(void)
{
    FILE *fptr;
    int index;
    char *types[3] = { "Convex", "Concave", "Door" };
    char unknown[16];

    /* Host: a run without a directory keeps no files (controller/mapfile.py). The runtime made
     * the run directory the working directory, so the listing's names land there. */
    if (Param("out_dir", NULL) == NULL)
    {
        rt_event("map-written", "\"paths\": []");
        return;
    }

    fptr = fopen("nodes.txt", "w");
    if (fptr == NULL) { perror("nodes.txt"); rt_exit(); return; }

    for (index = 0; index < num_nodes; index++)
    {
        const char *name = types[0];
        if (node[index].type >= 0 && node[index].type < 3) name = types[node[index].type];
        else { snprintf(unknown, sizeof unknown, "?%d", node[index].type); name = unknown; }
        fprintf(fptr, "%s NN=%d NND=%ld PN=%d PND=%ld\n", name, As_Int16(node[index].next),
                As_Long32(node[index].distance_to_next),
                As_Int16(node[index].previous),
                As_Long32(node[index].distance_to_previous));
    }

    fclose(fptr);

    /* fwrite(&num_nodes, sizeof(int), 1, fptr) and fwrite(&node[index], sizeof(node[index]), ...)
     * as Borland C lays them out for 16-bit DOS: int 2 bytes, unsigned long 4, little-endian,
     * byte-packed (14 bytes a node), written field by field. */
    fptr = fopen("location.map", "wb");
    if (fptr == NULL) { perror("location.map"); rt_exit(); return; }
    Put_Int16(fptr, num_nodes);

    for (index = 0; index < num_nodes; index++)
    {
        Put_Int16(fptr, node[index].type);
        Put_Int16(fptr, node[index].next);
        Put_Long32(fptr, node[index].distance_to_next);
        Put_Int16(fptr, node[index].previous);
        Put_Long32(fptr, node[index].distance_to_previous);
    }

    fclose(fptr);
    rt_event("map-written", "\"paths\": [\"nodes.txt\", \"location.map\"]");
}

/* fread of location.map (the listing's Navigate), with the checks controller/mapfile.py
 * parse_location_map makes (the run refuses a bad MAP before it starts, so this is the
 * backstop): 2 + 14 n bytes, 1..99 nodes, types 0..2, links inside the map. */
static int Get_Int16(const unsigned char *p) { return (INT16S)(INT16U)(p[0] | (p[1] << 8)); }
static INT32U Get_Long32(const unsigned char *p)
{
    return (INT32U)p[0] | ((INT32U)p[1] << 8) | ((INT32U)p[2] << 16) | ((INT32U)p[3] << 24);
}

static int Read_Map(FILE *fptr, const char *path)
{
    static unsigned char buf[2 + 14 * 99 + 1];
    size_t len = fread(buf, 1, sizeof buf, fptr);
    int n, index;

    n = len >= 2 ? Get_Int16(buf) : 0;
    if (n < 1 || n > 99 || len != (size_t)(2 + 14 * n))
    {
        fprintf(stderr, "%s: not a location.map (%lu bytes, node count %d)\n", path,
                (unsigned long)len, n);
        return 0;
    }
    for (index = 0; index < n; index++)
    {
        const unsigned char *p = buf + 2 + 14 * index;
        node[index].type = Get_Int16(p);
        node[index].next = Get_Int16(p + 2);
        node[index].distance_to_next = Get_Long32(p + 4);
        node[index].previous = Get_Int16(p + 8);
        node[index].distance_to_previous = Get_Long32(p + 10);
        if (node[index].type < 0 || node[index].type > 2 || node[index].next < 0 ||
            node[index].next >= n || node[index].previous < 0 || node[index].previous >= n)
        {
            fprintf(stderr, "%s: node %d is not a node of a closed map\n", path, index);
            return 0;
        }
    }
    num_nodes = n;
    return 1;
}

/* Host: node `held` of the map as held, numbered as in location.map (after a right-wall lock
 * Search_For_Wall has mirrored it): controller/behaviours/navigate.py map_file_node. */
static int Map_File_Node(int held)
{
    return (locked_onto_right_wall && map_exists) ? num_nodes - 1 - held : held;
}

static void Arrived(int destination_node)
{
    char f[160], reason[96];
    int held = current_node, filed = Map_File_Node(current_node);

    nav.reached_node = held;
    nav.reached_map_node = filed;
    nav.have_reached_map_node = 1;
    nav.success = 1;
    report_navigation();
    snprintf(f, sizeof f, "\"node\": %d, \"map_node\": %d, \"destination\": %d", held, filed,
             destination_node);
    rt_event("arrived", f);
    if (filed == held) snprintf(reason, sizeof reason, "stopped at node %d", held);
    else snprintf(reason, sizeof reason, "stopped at node %d (location.map node %d: map mirrored)",
                  held, filed);
    mission_result("success", reason);
}

/* Navigate's destination is DEST (default 2, as printed), a 0-based index into location.map.
 * Decided (navigate.py): the printed braces leave OSTimeDlyHMSM(0, 0, 0, 10) inside
 * `if (navigation ...)`, which would spin without delay until localised and starve priorities
 * 24-25; here it is the loop's delay, as in every other task.
 * Policy "navigate_flip": "once" (default) mirrors the destination a single time when the robot
 * has locked onto a right wall (Search_For_Wall mirrored the map); "listing" re-mirrors it on
 * every pass, exactly as printed. Why "once": navigate.py. */
void Navigate(void *data)
{
    FILE *fptr;
    int destination_node, flip_every_pass, flipped;
    const char *path;
    char f[640], p[520];
    data = data;

    destination_node = atoi(Param("dest", "2"));
    flip_every_pass = strcmp(Param("navigate_flip", "once"), "listing") == 0;
    flipped = 0;

    /* The map mission starts from no map, whatever MAP says (controller/program.py main). */
    path = is_mission("map") ? NULL : Param("map", NULL);
    if (path != NULL && (fptr = fopen(path, "rb")) != NULL)
    {
        if (!Read_Map(fptr, path)) { fclose(fptr); rt_exit(); return; }
        fclose(fptr);
        map_exists = true;
        report_map();
        json_bytes(p, sizeof p, path, strlen(path));
        snprintf(f, sizeof f, "\"path\": %s, \"nodes\": %d", p, num_nodes);
        rt_event("map-loaded", f);
    }
    else map_exists = false;

    while (1)
    {
        if (locked_onto_right_wall == true && (flip_every_pass || !flipped))
        {
            destination_node = num_nodes - 1 - destination_node;
            flipped = 1;
        }

        if (navigation_behaviour_active == true)
        {
            if (convex_corner == true || concave_corner == true || door_detected == true)
            {
                current_node++;
                if (current_node == num_nodes) current_node = 0;
                convex_corner = false;
                concave_corner = false;
                door_detected = false;
                snprintf(f, sizeof f, "\"node\": %d, \"map_node\": %d", current_node,
                         Map_File_Node(current_node));
                rt_event("at-node", f);
            }

            if (current_node == destination_node)
            {
                stop = 1;
                Arrived(destination_node);
                return;
            }
        }

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

void Localization(void *data)
{
    INT32U distance_travelled;
    int num, index, matched;
    int first, second;
    char f[200], at[16];
    data = data;
    num = 0;

    while (1)
    {
        if ((convex_corner == true || concave_corner == true || door_detected == true) && current_node == -1 && map_exists == true)
        {
            num++;
            if (num == 1)
            {
                convex_corner = false;
                concave_corner = false;
                door_detected = false;
                continue;
            }
            distance_travelled = Read_Actual_Position(LEFT);
            /*if (door_detected == true) distance_travelled = distance_travelled + distance_behind + 8 - 32;
            if (concave_corner == true) distance_travelled = distance_travelled + (distance[8] + distance_behind + 15);
            if (convex_corner == true) distance_travelled = distance_travelled + distance_behind + 8;*/
            if (concave_corner == true) distance_travelled = distance_travelled + (distance[8] + distance_behind + 15);
            if (convex_corner == true || door_detected == true) distance_travelled = distance_to_start_of_convex_corner_or_door + distance_behind + 8;

            if (convex_corner == true) node_type[count] = convex;
            else if (concave_corner == true) node_type[count] = concave;
            else node_type[count] = door;   /* printed: else if (door_detected == true); Python: door */

            if (count != 0)
            {
                if (node_type[count - 1] == door) distance_travelled = distance_travelled + 32 - distance_behind - 8;
            }

            node_distance_to_previous[count++] = (INT16S)distance_travelled;

            if (count == 2)
            {
                matched = -1;
                for (index = 0; index < num_nodes; index++)
                {
                    first = index;
                    second = index + 1; if (second == num_nodes) second = 0; // wrap around to start
                    if (node_type[0] == node[first].type &&
                        node_type[1] == node[second].type &&
                        Within(node_distance_to_previous[0], node[first].distance_to_previous) &&
                        Within(node_distance_to_previous[1], node[second].distance_to_previous))
                    {
                        matched = index;
                        break;
                    }
                }
                json_int_or_null(at, sizeof at, matched >= 0, matched);
                snprintf(f, sizeof f, "\"types\": [%d, %d], \"distances\": [%d, %d], \"index\": %s",
                         node_type[0], node_type[1], node_distance_to_previous[0],
                         node_distance_to_previous[1], at);
                rt_event("local-map", f);
                if (matched >= 0)
                {
                    current_node = matched + 1;
                    if (current_node == num_nodes) current_node = 0;
                    navigation_behaviour_active = true;
                    nav.localised_at_node = current_node;
                    nav.localised_at_map_node = Map_File_Node(current_node);
                    nav.have_localised_map_node = 1;
                    report_navigation();
                    snprintf(f, sizeof f, "\"node\": %d, \"map_node\": %d", current_node,
                             Map_File_Node(current_node));
                    rt_event("localised", f);
                }
            }

            if (count == 2)
            {
                node_type[0] = node_type[1];
                node_distance_to_previous[0] = node_distance_to_previous[1];
                count = 1;
            }

            convex_corner = false;
            concave_corner = false;
            door_detected = false;
        }

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

void Search_For_Wall(void *data)
{
    int diff;
    int index, dex;

    data = data;
    OSTimeDlyHMSM(0, 0, 2, 0);

    while (1)
    {
        if (locked_onto_left_wall == false && locked_onto_right_wall == false)
        {
            search_left_motor_speed = 3;
            search_left_motor_direction = forward;
            search_right_motor_speed = 3;
            search_right_motor_direction = forward;

            search_for_wall_behaviour_active = true;

            while (distance[8] > 15 && distance[6] > 15 && distance[7] > 15 &&
                   distance[0] > 15 && distance[2] > 15 && distance[1] > 15) OSTimeDlyHMSM(0, 0, 0, 10);

            if ((distance[8] < 15 || distance[6] < 15 || distance[7] < 15) && (distance[7] < distance[1]))
            {
                search_left_motor_speed = 2;
                search_left_motor_direction = forward;
                search_right_motor_speed = 2;
                search_right_motor_direction = reverse;

                diff = distance[7] - distance[6];
                while ((diff < 1) || distance[8] < 18 || distance[0] < 18)
                {
                    diff = distance[7] - distance[6];
                    OSTimeDlyHMSM(0, 0, 0, 10);
                }

                search_left_motor_speed = 0;
                search_left_motor_direction = forward;
                search_right_motor_speed = 0;
                search_right_motor_direction = forward;
                OSTimeDlyHMSM(0, 0, 1, 0);
                locked_onto_left_wall = true;
                rt_event("edge-lock", "\"side\": \"left\"");
            }

            else if ((distance[0] < 15 || distance[2] < 15 || distance[1] < 15) && (distance[1] < distance[7]))
            {
                search_left_motor_speed = 2;
                search_left_motor_direction = reverse;
                search_right_motor_speed = 2;
                search_right_motor_direction = forward;

                diff = distance[1] - distance[2];
                while ((diff < 1) || distance[8] < 18 || distance[0] < 18)
                {
                    diff = distance[1] - distance[2];
                    OSTimeDlyHMSM(0, 0, 0, 10);
                }

                search_left_motor_speed = 0;
                search_left_motor_direction = forward;
                search_right_motor_speed = 0;
                search_right_motor_direction = forward;
                OSTimeDlyHMSM(0, 0, 1, 0);
                locked_onto_right_wall = true;
                rt_event("edge-lock", "\"side\": \"right\"");
                if (map_exists == true)
                {
                    for (index = 0; index < num_nodes; index++)
                    {
                        temp_node[index].type = node[num_nodes - 1 - index].type;
                        //dex = num_nodes - 2 - index; if (dex == -1) dex = num_nodes - 1;
                        temp_node[index].next = node[index].next;
                        dex = num_nodes - 2 - index; if (dex == -1) dex = num_nodes - 1;
                        temp_node[index].distance_to_next = node[dex].distance_to_next;
                        temp_node[index].previous = node[index].previous;
                        dex = num_nodes - index; if (dex == num_nodes) dex = 0;
                        temp_node[index].distance_to_previous = node[dex].distance_to_previous;
                    }

                    for (index = 0; index < num_nodes; index++)
                    {
                        if (temp_node[index].type != door && temp_node[temp_node[index].next].type == door)
                            temp_node[index].distance_to_next -= 32;
                        if (temp_node[index].type == door && temp_node[temp_node[index].next].type != door)
                            temp_node[index].distance_to_next += 32;

                        if (temp_node[index].type == door && temp_node[temp_node[index].previous].type != door)
                            temp_node[index].distance_to_previous -= 32;
                        if (temp_node[index].type != door && temp_node[temp_node[index].previous].type == door)
                            temp_node[index].distance_to_previous += 32;
                    }

                    for (index = 0; index < num_nodes; index++)
                    {
                        node[index].type = temp_node[index].type;
                        node[index].next = temp_node[index].next;
                        node[index].distance_to_next = temp_node[index].distance_to_next;
                        node[index].previous = temp_node[index].previous;
                        node[index].distance_to_previous = temp_node[index].distance_to_previous;
                    }
                    report_map();
                }
            }
        }
        else search_for_wall_behaviour_active = false;

        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}
