/* cruise.c - a small controller program of one's own: the README's example.
 *
 * Not the thesis's program: the listing's COM2 set-up and Write_To_Register (Appendix 4),
 * then two tasks: Sonar (priority 11) polls COM2 every tick and prints each S...E packet's nine
 * distances; Drive (priority 12) puts both HCTL-1100s in integral velocity mode and rewrites
 * 8 counts per sample forward every 10 ms. The robot drives straight ahead; a wall stops it.
 *
 *   make controller-c C_PROGRAM=controller/c/examples/cruise.c
 *   make sim CONTROLLER=c PROGRAM=controller/c/examples/cruise.c MISSION=cruise ROOM=empty UNTIL=10
 */
#include "includes.h"

#define PORT1 0x2F8                     /* COM2 */
#define ppi_control 0x303
#define ppi_portc 0x302
#define ppi_portb 0x301
#define ppi_porta 0x300
#define LEFT 1
#define RIGHT 0
#define con 100
#define SPEED 8                         /* counts per 4.096 ms sample */
#define TASK_STK_SIZE 512

OS_STK MainStk[TASK_STK_SIZE], SonarStk[TASK_STK_SIZE], DriveStk[TASK_STK_SIZE];

/* Write_To_Register as listed; its busy loop written as rt_spin(con) (robot_rt.h). */
void Write_To_Register(int motor, unsigned char reg_address, unsigned char value)
{
    outportb(ppi_control, 0x80);
    if (motor == LEFT) {
        outportb(ppi_portc, reg_address);
        outportb(ppi_porta, 0xFD);      /* ALE low */
        rt_spin(con);
        outportb(ppi_porta, 0xFA);      /* ALE high, CS low, R/W low */
        outportb(ppi_portc, value);
        outportb(ppi_porta, 0xFE);      /* CS high */
        outportb(ppi_porta, 0xFF);      /* R/W high */
    } else {
        outportb(ppi_portb, reg_address);
        outportb(ppi_porta, 0xDF);
        rt_spin(con);
        outportb(ppi_porta, 0xAF);
        outportb(ppi_portb, value);
        outportb(ppi_porta, 0xEF);
        outportb(ppi_porta, 0xFF);
    }
}

void Sonar(void *data)
{
    char packet[32];
    int n = -1;
    (void)data;
    for (;;) {
        while (inportb(PORT1 + 5) & 0x01) {          /* LSR DR: a byte in the FIFO */
            char c = (char)inportb(PORT1);
            if (c == 'S')
                n = 0;
            else if (n >= 0 && n < 28)
                packet[n++] = c;
            if (n == 28) {
                unsigned d[9];
                packet[27] = '\0';
                if (sscanf(packet, "%3u%3u%3u%3u%3u%3u%3u%3u%3u", &d[0], &d[1], &d[2], &d[3],
                           &d[4], &d[5], &d[6], &d[7], &d[8]) == 9) {
                    rt_sonar_packet(d);
                    printf("sonar %u %u %u\n", d[0], d[1], d[2]);
                }
                n = -1;
            }
        }
        OSTimeDly(1);
    }
}

void Drive(void *data)
{
    (void)data;
    for (int motor = 0; motor <= 1; motor++) {
        Write_To_Register(motor, 0x13, 0x00);   /* actual position to zero */
        Write_To_Register(motor, 0x0F, 0xFF);   /* sample timer: 4096 us */
        Write_To_Register(motor, 0x05, 0x01);   /* Init/Idle */
        Write_To_Register(motor, 0x00, 0x0D);   /* set F5: integral velocity */
        Write_To_Register(motor, 0x27, 0x00);   /* acceleration 36/256 counts/sample^2 */
        Write_To_Register(motor, 0x26, 36);
        Write_To_Register(motor, 0x3C, SPEED);
        Write_To_Register(motor, 0x05, 0x03);   /* enter the mode F5 selects */
    }
    rt_behaviour("cruise");
    for (;;) {
        Write_To_Register(LEFT, 0x3C, SPEED);
        Write_To_Register(RIGHT, 0x3C, SPEED);
        OSTimeDlyHMSM(0, 0, 0, 10);
    }
}

void main(void)
{
    outportb(PORT1 + 1, 0);             /* COM2: 2400 baud 8N1, FIFO, 14-byte trigger */
    outportb(PORT1 + 3, 0x80);
    outportb(PORT1 + 0, 0x30);
    outportb(PORT1 + 1, 0x00);
    outportb(PORT1 + 3, 0x03);
    outportb(PORT1 + 2, 0xC7);
    outportb(PORT1 + 4, 0x0B);
    printf("cruise.c: mission %s, seed %s\n", rt_param("mission"), rt_param("seed"));
    OSInit();
    OSTaskCreateExt(Sonar, (void *)0, &SonarStk[TASK_STK_SIZE - 1], 11, 1, &SonarStk[0],
                    TASK_STK_SIZE, (void *)0, OS_TASK_OPT_STK_CHK | OS_TASK_OPT_STK_CLR);
    OSTaskCreateExt(Drive, (void *)0, &DriveStk[TASK_STK_SIZE - 1], 12, 2, &DriveStk[0],
                    TASK_STK_SIZE, (void *)0, OS_TASK_OPT_STK_CHK | OS_TASK_OPT_STK_CLR);
    OSStart();
}
