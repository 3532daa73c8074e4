/*
 * The sonar board's firmware: the thesis's Appendix 3 listing ("Sonar System Control Software,
 * Version 1.0, Written By Mark Leyden, 20 August 1999"), transcribed statement for statement from
 * seed/leyden-2000-thesis.txt (APPENDIX 3), for SDCC 4.2 (mcs51, small model) on the AT89C55.
 *
 * Repairs, each marked "REPAIR n" where it is made (spec/robot.md §6, spec/adc_uart_8051_polaroid.md §3.9):
 *   REPAIR 1  the printf format has nine %03d conversions for the nine values (the printed listing
 *             lost one: 27 digits between 'S' and 'E' is what the controller's framing expects).
 *   REPAIR 2  the stray '}' after the ECHO1 test is removed (OCR damage: with it, the ECHO2 and
 *             ECHO3 tests fall outside the echo-wait loop).
 *   REPAIR 3  a putchar for SDCC's printf: SDCC's library calls putchar() for every character and
 *             has no 8051 UART one; this is the polled one the listing's TI = 1 pre-set is for
 *             (wait for TI, clear it, write SBUF), with SDCC 4.2's prototype int putchar(int).
 * Nothing else is changed: the listing's layout is compacted and its comments kept.
 */

#include <at89x52.h>
#include <stdio.h>
#include <math.h>

#define Baud_300 0xA0
#define Baud_600 0xD0
#define Baud_1200 0xE8
#define Baud_2400 0xF4
#define Baud_4800 0xFA
#define Baud_9600 0xFD

/* First Sensor Group */
#define SENSOR_0 P2_0
#define SENSOR_45 P0_6
#define SENSOR_90 P0_7

/* Second Sensor Group */
#define SENSOR_135 P2_1
#define SENSOR_180 P2_2
#define SENSOR_225 P2_3

/* Third Sensor Group */
#define SENSOR_270 P2_4
#define SENSOR_315 P2_5
#define SENSOR_360 P2_6

/* Initiate signals for the ultrasonic ranging boards */
#define INIT1 P0_0
#define INIT2 P0_2
#define INIT3 P0_1
/* Echo signals from the ultrasonic ranging boards */
#define ECHO1 P1_0
#define ECHO2 P1_2
#define ECHO3 P1_1

/* Blank Inhibit signals for the ultrasonic ranging boards */
#define BINH1 P0_3
#define BINH2 P0_5
#define BINH3 P0_4

#define true 1
#define false 0
#define BOOL unsigned int

/* REPAIR 3: the character output SDCC's printf calls (not in the printed listing). */
int putchar(int c)
{
    while (!TI)
        ;
    TI = 0;
    SBUF = c;
    return c;
}

void main(void)
{
    unsigned int blanking_time;
    unsigned int delay_time;
    unsigned int echo_time;

    /* These store the echo times returned from each sensor */
    unsigned int sensor_echo1_time[3];
    unsigned int sensor_echo2_time[3];
    unsigned int sensor_echo3_time[3];

    unsigned int firing_sensor_group; /* Specifies which group is currently active */
    BOOL ECHO1_RECEIVED; /* Indicate if echoes have been received */
    BOOL ECHO2_RECEIVED;
    BOOL ECHO3_RECEIVED;

    unsigned int distance_0;
    unsigned int distance_45;
    unsigned int distance_90;
    unsigned int distance_135;
    unsigned int distance_180;
    unsigned int distance_225;
    unsigned int distance_270;
    unsigned int distance_315;
    unsigned int distance_360;

    /* Set up serial communications */
    SCON = 0x52;
    TMOD = 0x22;
    TCON = 0xC0;

    TH1 = Baud_2400;
    TR1 = 1; /* Enables timer 1 */
    TI = 1;
    /* Set up timer zero */
    TMOD &= 0xF0; /* Sets timer 0 up in mode 1 */
    TMOD |= 1; /* 16-bit timer incrementing every machine cycle */

    firing_sensor_group = 1;

    /* Activate the sensors for the first firing group */
    SENSOR_0 = 1;
    SENSOR_45 = 0;
    SENSOR_90 = 0;

    SENSOR_135 = 1;
    SENSOR_180 = 0;
    SENSOR_225 = 0;

    SENSOR_270 = 1;
    SENSOR_315 = 0;
    SENSOR_360 = 0;

    INIT1 = 0;
    INIT2 = 0;
    INIT3 = 0;
    ECHO1 = 1; /* Writing a one to these pins makes them an input */
    ECHO2 = 1;
    ECHO3 = 1;
    BINH1 = 0;
    BINH2 = 0;
    BINH3 = 0;

    TL0 = 0;
    TH0 = 0;
    TR0 = 1;
    delay_time = 0;

    /* Provides a 5 ms delay */
    while (delay_time < 4608)
    {
        delay_time = (int)TH0; /* Read in timer's counter and convert to an integer */
        delay_time <<= 8;
        delay_time |= (int)TL0;
    }

    TR0 = 0;

    while (1)
    {
        for (firing_sensor_group = 1; firing_sensor_group < 4; firing_sensor_group++)
        {
            ECHO1_RECEIVED = false;
            ECHO2_RECEIVED = false;
            ECHO3_RECEIVED = false;

            /* The following statements check which firing group is currently active, and then
            select the appropriate sensors for that particular group. This is accomplished by
            writing a logic one to the gate of each sensor's mosfet. */

            if (firing_sensor_group == 1)
            {
                SENSOR_0 = 1; SENSOR_45 = 0; SENSOR_90 = 0;
                SENSOR_135 = 1; SENSOR_180 = 0; SENSOR_225 = 0;
                SENSOR_270 = 1; SENSOR_315 = 0; SENSOR_360 = 0;
            }

            else if (firing_sensor_group == 2)
            {
                SENSOR_0 = 0; SENSOR_45 = 1; SENSOR_90 = 0;
                SENSOR_135 = 0; SENSOR_180 = 1; SENSOR_225 = 0;
                SENSOR_270 = 0; SENSOR_315 = 1; SENSOR_360 = 0;
            }

            else if (firing_sensor_group == 3)
            {
                SENSOR_0 = 0; SENSOR_45 = 0; SENSOR_90 = 1;
                SENSOR_135 = 0; SENSOR_180 = 0; SENSOR_225 = 1;
                SENSOR_270 = 0; SENSOR_315 = 0; SENSOR_360 = 1;
            }

            /* Initiate each ultrasonic ranging board */
            INIT1 = 1;
            INIT2 = 1;
            INIT3 = 1;
            TL0 = 0;
            TH0 = 0;
            TR0 = 1;
            blanking_time = 0;

            /* In order to prevent ringing of the transducers from being detected as a return signal,
            the receive input of the ultrasonic ranging board's control IC is inhibited by internal
            blanking for 2.38 ms after the initiate signal. With this blanking time, only distances
            of 1.33 ft and over can be measured. To detect objects closer than this, the internal
            blanking time must be reduced. This is achieved by taking the BINH (blank inhibit) input
            high. By taking this input high after 0.45 ms, distances of as little as 7 to 8 inches
            can be measured. */

            while (blanking_time < 830) /* Provides a 0.45 ms delay */
            {
                blanking_time = (int)TH0; /* Read in timer's counter and convert to an integer */
                blanking_time <<= 8;
                blanking_time |= (int)TL0;
            }

            BINH1 = 1;
            BINH2 = 1;
            BINH3 = 1;

            while (ECHO1_RECEIVED == false || ECHO2_RECEIVED == false ||
                    ECHO3_RECEIVED == false)
            {
                if (ECHO1 == 1 && ECHO1_RECEIVED == false)
                {
                    echo_time = (int)TH0; /* Read in timer's counter and convert to an integer */
                    echo_time <<= 8;
                    echo_time |= (int)TL0;
                    sensor_echo1_time[firing_sensor_group - 1] = echo_time;
                    ECHO1_RECEIVED = true;
                }
                /* REPAIR 2: the printed listing has a stray '}' here. */

                if (ECHO2 == 1 && ECHO2_RECEIVED == false)
                {
                    echo_time = (int)TH0;
                    echo_time <<= 8;
                    echo_time |= (int)TL0;
                    sensor_echo2_time[firing_sensor_group - 1] = echo_time;
                    ECHO2_RECEIVED = true;
                }

                if (ECHO3 == 1 && ECHO3_RECEIVED == false)
                {
                    echo_time = (int)TH0; /* Read in timer's counter and convert to an integer */
                    echo_time <<= 8;
                    echo_time |= (int)TL0;
                    sensor_echo3_time[firing_sensor_group - 1] = echo_time;
                    ECHO3_RECEIVED = true;
                }
            }

            delay_time = 0;
            while (delay_time < 46080)
            {
                delay_time = (int)TH0; /* Read in timer's counter and convert to an integer */
                delay_time <<= 8;
                delay_time |= (int)TL0;
            }

            TR0 = 0;
            TL0 = 0;
            TH0 = 0;
            TR0 = 1;
            delay_time = 0;

            while (delay_time < 46080)
            {
                delay_time = (int)TH0; /* Read in timer's counter and convert to an integer */
                delay_time <<= 8;
                delay_time |= (int)TL0;
            }

            TR0 = 0; /* Switch timer off */

            INIT1 = 0;
            INIT2 = 0;
            INIT3 = 0;
            BINH1 = 0;
            BINH2 = 0;
            BINH3 = 0;
        }

        distance_0 = (sensor_echo1_time[0] * 13.02) / 1800;
        distance_45 = (sensor_echo1_time[1] * 13.02) / 1800;
        distance_90 = (sensor_echo1_time[2] * 13.02) / 1800;
        distance_135 = (sensor_echo2_time[0] * 13.02) / 1800;
        distance_180 = (sensor_echo2_time[1] * 13.02) / 1800;
        distance_225 = (sensor_echo2_time[2] * 13.02) / 1800;
        distance_270 = (sensor_echo3_time[0] * 13.02) / 1800;
        distance_315 = (sensor_echo3_time[1] * 13.02) / 1800;
        distance_360 = (sensor_echo3_time[2] * 13.02) / 1800;

        /* REPAIR 1: nine %03d conversions (the printed listing has eight). */
        printf("S%03d%03d%03d%03d%03d%03d%03d%03d%03dE", distance_0,
                distance_45, distance_90, distance_135, distance_180, distance_225,
                distance_270, distance_315, distance_360);
    }
}
