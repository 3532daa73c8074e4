/* dos.h - the Borland C port I/O the thesis program used, for the emulated CMi586.
 *
 * Every call is one I/O cycle on the emulated machine and costs 1 us of virtual time
 * (wire/platform: isa.cycle_ns), exactly as controller/ports.py's inportb/outportb. Ports
 * 0x2F8-0x2FF reach the CPU module's COM2 16550; every other port is an ISA bus cycle
 * (0x300-0x30B the two 8255 PPIs, 0x310-0x311 the light board's ADC).
 *
 * A tick that falls inside the cycle is processed at once, and a higher-priority task made
 * ready by it runs before the call returns (the tick interrupt preempts), as in
 * controller/kernel.py. outportb is posted (batched to the bus); inportb waits for the value.
 */
#ifndef ROBOT_DOS_H
#define ROBOT_DOS_H

#ifdef __cplusplus
extern "C" {
#endif

unsigned char inportb(unsigned port);
void outportb(unsigned port, unsigned char value);

#ifdef __cplusplus
}
#endif

#endif
