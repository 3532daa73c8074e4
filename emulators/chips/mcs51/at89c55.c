/* The AT89C55 core in C: the instruction loop of core.py/isa.py, the lazy timers of timers.py and
 * the mode-1 transmitter of uart.py, statement for statement, run for a whole span of cycles.
 *
 * The Python core (core.py) is the reference: compiled.py wraps this file behind the same
 * interface and tests/test_at89c55_compiled.py runs both on the firmware image and on generated
 * programs and compares registers, RAM, SFRs, pins, cycles and UART frames. Keep the two in step:
 * a change to the semantics there is a change here.
 *
 * The state is one struct the Python side reads and writes through cffi (the text between the
 * CDEF markers is also compiled.py's cdef). Ports, TXD frames and events do not call back into
 * Python: they are queued in the struct and mcs51_run() returns (OUTPUT, EVENT) at the end of the
 * instruction that made them; the wrapper hands them on as the Python core would.
 *
 * Polling loops: a pure poll (polling.py's rule: an iteration that leaves the state as it found it
 * and reads no timer count) is worked out to the end of its window, without a copy of the state:
 * the iteration is watched as it runs and compared at the head. With no bound at all it is IDLE.
 * Loops that read a timer (polling.py's bisection, which assumes the exit monotone in time) are
 * stepped: in C that costs little, and it needs no assumption.
 */
#include <stdint.h>
#include <string.h>

/* CDEF-BEGIN */
typedef struct {
    uint8_t code[65539];          /* flash image; 0xFF where never programmed; +3 past the end */
    uint8_t programmed[65539];    /* 1 where the image has a byte (fetching elsewhere: a fault) */
    uint8_t cyc[256];             /* machine cycles by opcode (isa.CYCLES, filled by the wrapper) */
    uint8_t ram[256];
    uint8_t sfr[256];
    uint8_t external[4];          /* port pins as outside drivers leave them (1 = released) */
    int32_t pc;
    int32_t rb;                   /* register bank base: PSW RS1:RS0 * 8 */
    int64_t cycles;
    uint8_t tl[2];
    uint8_t th[2];
    int32_t gate_pins[2];
    int32_t config;               /* timers: modes and run bits, -1 after TMOD/TCON/a gate pin changed */
    int64_t synced;               /* timers: registers current as of this cycle */
    int64_t t1_overflows;
    int64_t ti_at;                /* uart: cycle the frame in flight sets TI */
    int64_t busy_until;
    int64_t frames;
    int64_t irq_at;               /* next instruction boundary at which to look for interrupts */
    int32_t levels[4];
    int32_t nlevels;
    int32_t attn;                 /* the instruction did something the run loop must look at */
    int32_t sent;                 /* ... it started a frame (core.py's _sent) */
    int32_t halted;               /* 0 running, 1 unprogrammed-memory, 2 undefined-opcode */
    int32_t halt_pc;
    int32_t stale_outputs;        /* the wrapper's output list was not empty when run began */
    int32_t n_out;
    int64_t out_cycle[8];
    int32_t out_port[8];
    int32_t out_value[8];
    int32_t n_tx;
    int64_t tx_start[4];
    int32_t tx_byte[4];
    int64_t tx_bit[4];
    int32_t n_ev;
    int32_t ev_code[8];
    int32_t ev_pc[8];
    int64_t ev_cycle[8];
    int32_t ev_a[8];
    int32_t ev_b[8];
    int32_t movx_reported;
    int32_t reads;                /* 1 timer 0, 2 timer 1, 4 TCON, 8 SCON read (idle detection) */
    int64_t marks;                /* outside effects so far (idle detection) */
    int32_t head;                 /* idle detection: the backward jump's target, its period */
    int64_t head_cycle;
    int64_t length;
    int32_t repeats;
    int32_t watching;
    int64_t watch_marks;
    int64_t skipped_cycles;       /* cycles of pure polls worked out instead of stepped */
    int64_t skips;
    uint8_t snap_ram[256];
    uint8_t snap_sfr[256];
    uint8_t fails[65539];         /* by loop head: failed checks (255: reads a timer, never pure) */
} mcs51_t;

void mcs51_reset(mcs51_t *s);
int mcs51_run(mcs51_t *s, int64_t limit);
int mcs51_step(mcs51_t *s);
void mcs51_set_pin(mcs51_t *s, int port, int bit, int level);
void mcs51_sync(mcs51_t *s);
int mcs51_rd(mcs51_t *s, int a);
/* CDEF-END */

#define NEVER ((int64_t)1 << 62)
#define CHUNK ((int64_t)1 << 22)      /* a run returns at least this often (Ctrl-C works) */
enum { R_LIMIT, R_OUTPUT, R_IDLE, R_FAULT, R_EVENT, R_CHUNK };
enum { EV_SFR_READ = 1, EV_SFR_WRITE, EV_MOVX_READ, EV_MOVX_WRITE, EV_SERIAL_MODE, EV_NO_BAUD,
       EV_SBUF_BUSY };

#define P0 0x80
#define SP 0x81
#define DPL 0x82
#define DPH 0x83
#define PCON 0x87
#define TCON 0x88
#define TMOD 0x89
#define TL0 0x8A
#define TL1 0x8B
#define TH0 0x8C
#define TH1 0x8D
#define SCON 0x98
#define SBUF 0x99
#define P2 0xA0
#define IE 0xA8
#define IP 0xB8
#define PSW 0xD0
#define ACC 0xE0
#define B 0xF0
#define CY 0x80
#define AC 0x40
#define OV 0x04
#define TR0 0x10
#define TF0 0x20
#define TR1 0x40
#define TF1 0x80
#define IT0 0x01
#define IE0F 0x02
#define IT1 0x04
#define IE1F 0x08
#define TI 0x02
#define RI 0x01

static int parity(int v) { return __builtin_parity(v & 0xFF); }

/* The SFRs the AT89C55 has (sfr.py's Sfr) and those read/written without side effects. */
static int implemented(int a) {
    switch (a) {
    case 0x80: case 0x81: case 0x82: case 0x83: case 0x87: case 0x88: case 0x89: case 0x8A:
    case 0x8B: case 0x8C: case 0x8D: case 0x90: case 0x98: case 0x99: case 0xA0: case 0xA8:
    case 0xB0: case 0xB8: case 0xC8: case 0xC9: case 0xCA: case 0xCB: case 0xCC: case 0xCD:
    case 0xD0: case 0xE0: case 0xF0: return 1;
    default: return 0;
    }
}

static inline int plain(int a) {      /* SP DPL DPH, T2CON..TH2, ACC, B: one bit each */
    static const uint8_t PLAIN[32] = {[0x10] = 0x0E, [0x19] = 0x3F, [0x1C] = 0x01, [0x1E] = 0x01};
    return (PLAIN[a >> 3] >> (a & 7)) & 1;
}

static void event(mcs51_t *s, int code, int a, int b) {
    s->marks++;
    if (s->n_ev >= 8) return;
    int i = s->n_ev++;
    s->ev_code[i] = code; s->ev_pc[i] = s->pc; s->ev_cycle[i] = s->cycles;
    s->ev_a[i] = a; s->ev_b[i] = b;
}

/* ---- timers (timers.py) ------------------------------------------------------------------- */
static int mode(mcs51_t *s, int x) { return (s->sfr[TMOD] >> (4 * x)) & 3; }

static int counts_cycles(mcs51_t *s, int x) {
    int tmod = s->sfr[TMOD] >> (4 * x), tcon = s->sfr[TCON];
    if (tmod & 0x04) return 0;
    if (x == 1 && mode(s, 0) == 3) return mode(s, 1) != 3;
    if (x == 1 && mode(s, 1) == 3) return 0;
    int run = tcon & (x == 0 ? TR0 : TR1);
    return run && (!(tmod & 0x08) || s->gate_pins[x]);
}

static int64_t advance8(mcs51_t *s, int x, int64_t n, int flag, int reload) {
    int64_t tl = s->tl[x] + n, ov;
    if (tl <= 0xFF) { s->tl[x] = (uint8_t)tl; return 0; }
    int64_t rem = tl - 0x100;
    if (reload) {
        int64_t period = 0x100 - s->th[x];
        ov = 1 + rem / period; s->tl[x] = (uint8_t)(s->th[x] + rem % period);
    } else {
        ov = 1 + (rem >> 8); s->tl[x] = (uint8_t)(rem & 0xFF);
    }
    if (flag == TF0 || !(x == 1 && mode(s, 0) == 3)) s->sfr[TCON] |= flag;
    return ov;
}

static int64_t add_counts(mcs51_t *s, int x, int64_t n) {
    int64_t ov;
    if (mode(s, x) == 0) {
        int64_t count = (s->th[x] << 5) | (s->tl[x] & 0x1F), total = count + n;
        ov = total >> 13; count = total & 0x1FFF;
        s->th[x] = (uint8_t)(count >> 5); s->tl[x] = (uint8_t)((s->tl[x] & 0xE0) | (count & 0x1F));
    } else {
        int64_t total = ((s->th[x] << 8) | s->tl[x]) + n;
        ov = total >> 16;
        s->th[x] = (uint8_t)((total >> 8) & 0xFF); s->tl[x] = (uint8_t)(total & 0xFF);
    }
    if (ov && !(x == 1 && mode(s, 0) == 3)) s->sfr[TCON] |= x == 0 ? TF0 : TF1;
    return ov;
}

static void advance(mcs51_t *s, int x, int64_t n) {
    int64_t ov = mode(s, x) == 2 ? advance8(s, x, n, x == 0 ? TF0 : TF1, 1) : add_counts(s, x, n);
    if (x == 1) s->t1_overflows += ov;
}

/* timers.py's _configure: which counters run and how, cached until TMOD, TCON or a gate pin is
 * written (timers_changed) */
static int configure(mcs51_t *s) {
    s->config = mode(s, 0) | mode(s, 1) << 2 | counts_cycles(s, 0) << 4 | counts_cycles(s, 1) << 5;
    return s->config;
}

static void timers_changed(mcs51_t *s) { s->config = -1; }

static void timers_sync(mcs51_t *s, int64_t cycle) {
    int64_t n = cycle - s->synced;
    if (n <= 0) return;
    s->synced = cycle;
    int cfg = s->config >= 0 ? s->config : configure(s);
    int mode0 = cfg & 3, mode1 = (cfg >> 2) & 3, run0 = (cfg >> 4) & 1, run1 = (cfg >> 5) & 1;
    if (mode0 == 3) {
        if (run0) advance8(s, 0, n, TF0, 0);
        if (s->sfr[TCON] & TR1) {
            int64_t total = s->th[0] + n;
            s->th[0] = (uint8_t)(total & 0xFF);
            if (total > 0xFF) s->sfr[TCON] |= TF1;
        }
    } else if (run0) {
        if (mode0 == 1) {
            int64_t total = ((s->th[0] << 8) | s->tl[0]) + n;
            if (total > 0xFFFF) s->sfr[TCON] |= TF0;
            s->th[0] = (uint8_t)((total >> 8) & 0xFF); s->tl[0] = (uint8_t)(total & 0xFF);
        } else {
            advance(s, 0, n);
        }
    }
    if (run1) {
        if (mode1 == 2 && mode0 != 3) {
            int64_t tl = s->tl[1] + n;
            if (tl <= 0xFF) {
                s->tl[1] = (uint8_t)tl;
            } else {
                int64_t rem = tl - 0x100, period = 0x100 - s->th[1];
                s->t1_overflows += 1 + rem / period;
                s->tl[1] = (uint8_t)(s->th[1] + rem % period);
                s->sfr[TCON] |= TF1;
            }
        } else {
            advance(s, 1, n);
        }
    }
}

static void count_edge(mcs51_t *s, int x) {
    int tmod = s->sfr[TMOD] >> (4 * x), tcon = s->sfr[TCON];
    int64_t ov;
    if (!(tmod & 0x04) || !(tcon & (x == 0 ? TR0 : TR1))) return;
    if ((tmod & 0x08) && !s->gate_pins[x]) return;
    if (mode(s, x) == 2 || (x == 0 && mode(s, 0) == 3))
        ov = advance8(s, x, 1, x == 0 ? TF0 : TF1, mode(s, x) == 2);
    else if (mode(s, x) == 3)
        return;
    else
        ov = add_counts(s, x, 1);
    if (x == 1) s->t1_overflows += ov;
}

/* (cycles from `synced` to the next overflow, cycles between later ones); 0: not counting */
static int overflow_period(mcs51_t *s, int x, int64_t *first, int64_t *period) {
    int m = mode(s, x);
    if (x == 0 && m == 3) {
        if (!counts_cycles(s, 0)) return 0;
        *first = 0x100 - s->tl[0]; *period = 0x100; return 1;
    }
    if (!counts_cycles(s, x)) return 0;
    if (m == 2) { *first = 0x100 - s->tl[x]; *period = 0x100 - s->th[x]; return 1; }
    if (m == 0) {
        *first = 8192 - ((s->th[x] << 5) | (s->tl[x] & 0x1F)); *period = 8192; return 1;
    }
    *first = 65536 - ((s->th[x] << 8) | s->tl[x]); *period = 65536; return 1;
}

static int64_t next_overflow(mcs51_t *s, int x) {     /* NEVER: none */
    int64_t first, period;
    if (x == 1 && mode(s, 0) == 3) {
        if (!(s->sfr[TCON] & TR1)) return NEVER;
        return s->synced + 0x100 - s->th[0];
    }
    if (!overflow_period(s, x, &first, &period)) return NEVER;
    return s->synced + first;
}

/* ---- serial port (uart.py) ---------------------------------------------------------------- */
static void uart_sync(mcs51_t *s, int64_t cycle) {
    if (cycle >= s->ti_at) { s->sfr[SCON] |= TI; s->ti_at = NEVER; }
}

/* Returns 1 if a frame was started (queued in tx). */
static int write_sbuf(mcs51_t *s, int64_t cycle, int byte) {
    int scon = s->sfr[SCON];
    int64_t first, period;
    if ((scon & 0xC0) != 0x40) { event(s, EV_SERIAL_MODE, scon, byte); return 0; }
    timers_sync(s, cycle);
    int per_bit = (s->sfr[PCON] & 0x80) ? 16 : 32;
    if (!overflow_period(s, 1, &first, &period)) { event(s, EV_NO_BAUD, byte, 0); return 0; }
    if (cycle < s->busy_until - period * per_bit) event(s, EV_SBUF_BUSY, byte, 0);
    int64_t done = s->t1_overflows;
    int64_t k = (done / per_bit + 1) * per_bit - done;
    int64_t rollover = s->synced + first + (k - 1) * period;
    int64_t bit = period * per_bit, start = rollover + 1;
    s->ti_at = start + 9 * bit;
    s->busy_until = start + 10 * bit;
    s->frames++;
    if (s->n_tx < 4) {
        int i = s->n_tx++;
        s->tx_start[i] = start; s->tx_byte[i] = byte; s->tx_bit[i] = bit;
    }
    return 1;
}

static void sync_all(mcs51_t *s) { timers_sync(s, s->cycles); uart_sync(s, s->cycles); }

void mcs51_sync(mcs51_t *s) { sync_all(s); }

/* ---- interrupts (core.py) ----------------------------------------------------------------- */
static void irq_changed(mcs51_t *s, int hold) {
    s->irq_at = hold ? s->cycles + 1 : 0;
    s->attn = 1;
    s->marks++;
}

static const int INT_ENABLE[5] = {0x01, 0x02, 0x04, 0x08, 0x10};
static const int INT_VECTOR[5] = {0x03, 0x0B, 0x13, 0x1B, 0x23};

static int int_flag(mcs51_t *s, int i) {
    switch (i) {
    case 0: return s->sfr[TCON] & IE0F;
    case 1: return s->sfr[TCON] & TF0;
    case 2: return s->sfr[TCON] & IE1F;
    case 3: return s->sfr[TCON] & TF1;
    default: return s->sfr[SCON] & (RI | TI);
    }
}

static void vector(mcs51_t *s, int i, int level) {
    uint8_t *sfr = s->sfr, *ram = s->ram;
    if (i == 1) sfr[TCON] &= ~TF0;
    else if (i == 3) sfr[TCON] &= ~TF1;
    else if ((i == 0 && (sfr[TCON] & IT0)) || (i == 2 && (sfr[TCON] & IT1)))
        sfr[TCON] &= i == 0 ? ~IE0F : ~IE1F;
    int sp = sfr[SP];
    ram[(sp + 1) & 0xFF] = s->pc & 0xFF;
    ram[(sp + 2) & 0xFF] = (s->pc >> 8) & 0xFF;
    sfr[SP] = (sp + 2) & 0xFF;
    s->pc = INT_VECTOR[i];
    s->cycles += 2;
    if (s->nlevels < 4) s->levels[s->nlevels++] = level;
    s->irq_at = level == 1 ? NEVER : 0;
}

static int64_t next_flag_time(mcs51_t *s, int current) {
    int ie = s->sfr[IE];
    int64_t best = NEVER;
    for (int i = 0; i < 5; i++) {
        int en = INT_ENABLE[i];
        if (!(ie & en) || ((s->sfr[IP] & en) ? 1 : 0) <= current) continue;
        if (i == 1 || i == 3) {
            int64_t t = next_overflow(s, i == 1 ? 0 : 1);
            if (t < NEVER && t + 1 < best) best = t + 1;
        } else if (i == 4 && s->ti_at < NEVER && s->ti_at + 1 < best) {
            best = s->ti_at + 1;
        }
    }
    return best;
}

static void interrupts(mcs51_t *s) {
    uint8_t *sfr = s->sfr;
    if (!(sfr[IE] & 0x80)) { s->irq_at = NEVER; return; }
    sync_all(s);
    int current = s->nlevels ? s->levels[s->nlevels - 1] : -1;
    for (int level = 1; level >= 0; level--) {
        if (level <= current) break;
        for (int i = 0; i < 5; i++) {
            int en = INT_ENABLE[i];
            if (!(sfr[IE] & en) || ((sfr[IP] & en) != 0) != (level != 0)) continue;
            if (int_flag(s, i)) { vector(s, i, level); return; }
        }
    }
    s->irq_at = next_flag_time(s, current);
}

/* ---- SFR access (core.py's rd/rdl/wr and bit accessors) ---------------------------------- */
static int rd_special(mcs51_t *s, int a) {
    uint8_t *sfr = s->sfr;
    switch (a) {
    case PSW: {
        int v = (sfr[PSW] & 0xFE) | parity(sfr[ACC]);
        sfr[PSW] = (uint8_t)v;
        return v;
    }
    case TL0: case TH0: case TL1: case TH1: {
        int x = (a == TL0 || a == TH0) ? 0 : 1;
        s->reads |= x == 0 ? 1 : 2;
        timers_sync(s, s->cycles);
        return (a == TL0 || a == TL1) ? s->tl[x] : s->th[x];
    }
    case TCON:
        s->reads |= 4;
        timers_sync(s, s->cycles);
        return sfr[TCON];
    case SCON:
        s->reads |= 8;
        uart_sync(s, s->cycles);
        return sfr[SCON];
    }
    if (!implemented(a)) { event(s, EV_SFR_READ, a, 0); return 0xFF; }
    return sfr[a];
}

static inline int rd(mcs51_t *s, int a) {
    if (plain(a)) return s->sfr[a];
    if ((a & 0xCF) == 0x80) return s->sfr[a] & s->external[(a - P0) >> 4];
    return rd_special(s, a);
}

int mcs51_rd(mcs51_t *s, int a) { return rd(s, a); }

static int rdl(mcs51_t *s, int a) {
    if ((a & 0xCF) == 0x80) return s->sfr[a];
    return rd(s, a);
}

static void wr(mcs51_t *s, int a, int v) {
    uint8_t *sfr = s->sfr;
    if (plain(a)) { sfr[a] = (uint8_t)v; return; }
    if ((a & 0xCF) == 0x80) {
        if (sfr[a] != v) {
            sfr[a] = (uint8_t)v;
            s->marks++;
            if (s->n_out < 8) {
                int i = s->n_out++;
                s->out_cycle[i] = s->cycles; s->out_port[i] = (a - P0) >> 4; s->out_value[i] = v;
            }
            s->attn = 1;
        }
        return;
    }
    switch (a) {
    case PSW:
        sfr[PSW] = (uint8_t)v;
        s->rb = v & 0x18;
        return;
    case TCON: case TMOD: case TL0: case TL1: case TH0: case TH1: case SCON: case PCON: case IE: case IP:
        timers_sync(s, s->cycles);
        uart_sync(s, s->cycles);
        if (a == TL0) s->tl[0] = (uint8_t)v;
        else if (a == TL1) s->tl[1] = (uint8_t)v;
        else if (a == TH0) s->th[0] = (uint8_t)v;
        else if (a == TH1) s->th[1] = (uint8_t)v;
        else sfr[a] = (uint8_t)v;
        if (a == TCON || a == TMOD) timers_changed(s);
        irq_changed(s, a == IE || a == IP);
        return;
    case SBUF:
        s->marks++;
        sfr[SBUF] = (uint8_t)v;
        if (write_sbuf(s, s->cycles, v)) s->sent = 1;
        irq_changed(s, 0);
        return;
    }
    if (!implemented(a)) event(s, EV_SFR_WRITE, a, v);
    sfr[a] = (uint8_t)v;
}

static inline int drd(mcs51_t *s, int a) { return a < 0x80 ? s->ram[a] : rd(s, a); }
static inline int drdl(mcs51_t *s, int a) { return a < 0x80 ? s->ram[a] : rdl(s, a); }
static inline void dwr(mcs51_t *s, int a, int v) { if (a < 0x80) s->ram[a] = (uint8_t)v; else wr(s, a, v); }

static int rbit(mcs51_t *s, int b) {
    if (b < 0x80) return (s->ram[0x20 + (b >> 3)] >> (b & 7)) & 1;
    return (rd(s, b & 0xF8) >> (b & 7)) & 1;
}

static int rbitl(mcs51_t *s, int b) {
    if (b < 0x80) return (s->ram[0x20 + (b >> 3)] >> (b & 7)) & 1;
    return (rdl(s, b & 0xF8) >> (b & 7)) & 1;
}

static void wbit(mcs51_t *s, int b, int v) {
    int mask = 1 << (b & 7);
    if (b < 0x80) {
        int a = 0x20 + (b >> 3);
        s->ram[a] = (uint8_t)(v ? (s->ram[a] | mask) : (s->ram[a] & ~mask));
        return;
    }
    int a = b & 0xF8, old = rdl(s, a);
    wr(s, a, v ? (old | mask) : (old & ~mask & 0xFF));
}

static int movx_read(mcs51_t *s, int addr) {
    if (!s->movx_reported) { s->movx_reported = 1; event(s, EV_MOVX_READ, addr, 0xFF); }
    return 0xFF;
}

static void movx_write(mcs51_t *s, int addr, int v) {
    s->marks++;
    if (!s->movx_reported) { s->movx_reported = 1; event(s, EV_MOVX_WRITE, addr, v); }
}

/* ---- flags -------------------------------------------------------------------------------- */
static void add(mcs51_t *s, int a, int b, int c) {
    int r = a + b + c, psw = s->sfr[PSW] & 0x3B;
    if (r > 0xFF) psw |= CY;
    if ((a & 0xF) + (b & 0xF) + c > 0xF) psw |= AC;
    if (~(a ^ b) & (a ^ r) & 0x80) psw |= OV;
    s->sfr[PSW] = (uint8_t)psw;
    s->sfr[ACC] = (uint8_t)(r & 0xFF);
}

static void subb(mcs51_t *s, int a, int b) {
    int c = (s->sfr[PSW] & CY) ? 1 : 0;
    int r = a - b - c, psw = s->sfr[PSW] & 0x3B;
    if (r < 0) psw |= CY;
    if ((a & 0xF) - (b & 0xF) - c < 0) psw |= AC;
    if ((a ^ b) & (a ^ r) & 0x80) psw |= OV;
    s->sfr[PSW] = (uint8_t)psw;
    s->sfr[ACC] = (uint8_t)(r & 0xFF);
}

static inline int rel(int pc_next, int offset) {
    return (pc_next + (offset > 127 ? offset - 256 : offset)) & 0xFFFF;
}

static void push_pc(mcs51_t *s, int ret) {
    int sp = s->sfr[SP];
    s->ram[(sp + 1) & 0xFF] = ret & 0xFF;
    s->ram[(sp + 2) & 0xFF] = (ret >> 8) & 0xFF;
    s->sfr[SP] = (sp + 2) & 0xFF;
}

static int fault(mcs51_t *s, int what, int pc) {
    s->halted = what; s->halt_pc = pc; s->attn = 1;
    return pc;
}

/* ---- one instruction: isa.py's handler for `op` at `pc`; returns the next pc -------------- */
static inline __attribute__((always_inline)) int execute(mcs51_t *s, int pc, int op) {
    uint8_t *ram = s->ram, *sfr = s->sfr, *code = s->code;
    int low = op & 0x0F, n = op & 7, x, v, a, t;
    /* the operand of a row instruction: @R0/@R1 (low 6-7), R0-R7 (low 8-F) */
#define OPADDR (low >= 8 ? s->rb + (low - 8) : ram[s->rb + (low - 6)])
    if (low >= 6) {
        switch (op >> 4) {
        case 0x0: a = OPADDR; ram[a] = (ram[a] + 1) & 0xFF; return pc + 1;           /* INC */
        case 0x1: a = OPADDR; ram[a] = (ram[a] - 1) & 0xFF; return pc + 1;           /* DEC */
        case 0x2: add(s, sfr[ACC], ram[OPADDR], 0); return pc + 1;                    /* ADD */
        case 0x3: add(s, sfr[ACC], ram[OPADDR], (sfr[PSW] & CY) ? 1 : 0); return pc + 1;
        case 0x4: sfr[ACC] |= ram[OPADDR]; return pc + 1;                             /* ORL */
        case 0x5: sfr[ACC] &= ram[OPADDR]; return pc + 1;                             /* ANL */
        case 0x6: sfr[ACC] ^= ram[OPADDR]; return pc + 1;                             /* XRL */
        case 0x7: ram[OPADDR] = code[pc + 1]; return pc + 2;                          /* MOV X,# */
        case 0x8: dwr(s, code[pc + 1], ram[OPADDR]); return pc + 2;                   /* MOV d,X */
        case 0x9: subb(s, sfr[ACC], ram[OPADDR]); return pc + 1;                      /* SUBB */
        case 0xA: v = drd(s, code[pc + 1]); ram[OPADDR] = (uint8_t)v; return pc + 2;  /* MOV X,d */
        case 0xB: {                                                                   /* CJNE X,# */
            x = ram[OPADDR]; int y = code[pc + 1], psw = sfr[PSW];
            sfr[PSW] = (uint8_t)(x < y ? (psw | CY) : (psw & 0x7F));
            return x != y ? rel(pc + 3, code[pc + 2]) : pc + 3;
        }
        case 0xC: a = OPADDR; v = ram[a]; ram[a] = sfr[ACC]; sfr[ACC] = (uint8_t)v; return pc + 1;
        case 0xD:
            if (low >= 8) {                                                           /* DJNZ Rn */
                a = s->rb + n; v = (ram[a] - 1) & 0xFF; ram[a] = (uint8_t)v;
                return v ? rel(pc + 2, code[pc + 1]) : pc + 2;
            } else {                                                                  /* XCHD */
                int p = ram[s->rb + (low - 6)], av = sfr[ACC], m = ram[p];
                sfr[ACC] = (uint8_t)((av & 0xF0) | (m & 0x0F));
                ram[p] = (uint8_t)((m & 0xF0) | (av & 0x0F));
                return pc + 1;
            }
        case 0xE: sfr[ACC] = ram[OPADDR]; return pc + 1;                              /* MOV A,X */
        case 0xF: ram[OPADDR] = sfr[ACC]; return pc + 1;                              /* MOV X,A */
        }
    }
#undef OPADDR
    if (low == 1) {
        int base = (op >> 5) << 8;
        if (op & 0x10) { int ret = pc + 2; push_pc(s, ret); return (ret & 0xF800) | base | code[pc + 1]; }
        return ((pc + 2) & 0xF800) | base | code[pc + 1];
    }
    switch (op) {
    case 0x00: return pc + 1;
    case 0x02: return (code[pc + 1] << 8) | code[pc + 2];
    case 0x12: push_pc(s, pc + 3); return (code[pc + 1] << 8) | code[pc + 2];
    case 0x22: case 0x32: {
        int sp = sfr[SP];
        sfr[SP] = (sp - 2) & 0xFF;
        if (op == 0x32) {
            if (s->nlevels) s->nlevels--;
            irq_changed(s, 1);
        }
        return (ram[sp] << 8) | ram[(sp - 1) & 0xFF];
    }
    case 0x03: v = sfr[ACC]; sfr[ACC] = (uint8_t)((v >> 1) | ((v & 1) << 7)); return pc + 1;
    case 0x23: v = sfr[ACC]; sfr[ACC] = (uint8_t)(((v << 1) & 0xFF) | (v >> 7)); return pc + 1;
    case 0x13: v = sfr[ACC]; t = sfr[PSW];
        sfr[ACC] = (uint8_t)((v >> 1) | (t & CY)); sfr[PSW] = (uint8_t)((t & 0x7F) | ((v & 1) << 7));
        return pc + 1;
    case 0x33: v = sfr[ACC]; t = sfr[PSW];
        sfr[ACC] = (uint8_t)(((v << 1) & 0xFF) | (t >> 7)); sfr[PSW] = (uint8_t)((t & 0x7F) | (v & 0x80));
        return pc + 1;
    case 0x04: sfr[ACC] = (sfr[ACC] + 1) & 0xFF; return pc + 1;
    case 0x14: sfr[ACC] = (sfr[ACC] - 1) & 0xFF; return pc + 1;
    case 0x05: a = code[pc + 1]; dwr(s, a, (drdl(s, a) + 1) & 0xFF); return pc + 2;
    case 0x15: a = code[pc + 1]; dwr(s, a, (drdl(s, a) - 1) & 0xFF); return pc + 2;
    case 0x24: add(s, sfr[ACC], code[pc + 1], 0); return pc + 2;
    case 0x25: x = sfr[ACC]; v = drd(s, code[pc + 1]); add(s, x, v, 0); return pc + 2;
    case 0x34: add(s, sfr[ACC], code[pc + 1], (sfr[PSW] & CY) ? 1 : 0); return pc + 2;
    case 0x35: x = sfr[ACC]; v = drd(s, code[pc + 1]); add(s, x, v, (sfr[PSW] & CY) ? 1 : 0); return pc + 2;
    case 0x94: subb(s, sfr[ACC], code[pc + 1]); return pc + 2;
    case 0x95: x = sfr[ACC]; v = drd(s, code[pc + 1]); subb(s, x, v); return pc + 2;
    case 0xA4: {
        int r = sfr[ACC] * sfr[B];
        sfr[ACC] = (uint8_t)(r & 0xFF); sfr[B] = (uint8_t)(r >> 8);
        sfr[PSW] = (uint8_t)((sfr[PSW] & 0x7B) | (r > 0xFF ? OV : 0));
        return pc + 1;
    }
    case 0x84: {
        int av = sfr[ACC], bv = sfr[B];
        if (bv == 0) {
            sfr[PSW] = (uint8_t)((sfr[PSW] & 0x7B) | OV);
        } else {
            sfr[ACC] = (uint8_t)(av / bv); sfr[B] = (uint8_t)(av % bv);
            sfr[PSW] &= 0x7B;
        }
        return pc + 1;
    }
    case 0xD4: {
        int av = sfr[ACC], psw = sfr[PSW];
        if ((av & 0x0F) > 9 || (psw & AC)) { av += 6; if (av > 0xFF) psw |= CY; av &= 0xFF; }
        if ((av >> 4) > 9 || (psw & CY)) { av += 0x60; if (av > 0xFF) psw |= CY; av &= 0xFF; }
        sfr[ACC] = (uint8_t)av; sfr[PSW] = (uint8_t)psw;
        return pc + 1;
    }
    /* ORL / ANL / XRL: direct,A  direct,#data  A,#data  A,direct */
    case 0x42: a = code[pc + 1]; v = drdl(s, a); dwr(s, a, v | sfr[ACC]); return pc + 2;
    case 0x52: a = code[pc + 1]; v = drdl(s, a); dwr(s, a, v & sfr[ACC]); return pc + 2;
    case 0x62: a = code[pc + 1]; v = drdl(s, a); dwr(s, a, v ^ sfr[ACC]); return pc + 2;
    case 0x43: a = code[pc + 1]; dwr(s, a, drdl(s, a) | code[pc + 2]); return pc + 3;
    case 0x53: a = code[pc + 1]; dwr(s, a, drdl(s, a) & code[pc + 2]); return pc + 3;
    case 0x63: a = code[pc + 1]; dwr(s, a, drdl(s, a) ^ code[pc + 2]); return pc + 3;
    case 0x44: sfr[ACC] |= code[pc + 1]; return pc + 2;
    case 0x54: sfr[ACC] &= code[pc + 1]; return pc + 2;
    case 0x64: sfr[ACC] ^= code[pc + 1]; return pc + 2;
    case 0x45: x = sfr[ACC]; v = drd(s, code[pc + 1]); sfr[ACC] = (uint8_t)(x | v); return pc + 2;
    case 0x55: x = sfr[ACC]; v = drd(s, code[pc + 1]); sfr[ACC] = (uint8_t)(x & v); return pc + 2;
    case 0x65: x = sfr[ACC]; v = drd(s, code[pc + 1]); sfr[ACC] = (uint8_t)(x ^ v); return pc + 2;
    case 0xE4: sfr[ACC] = 0; return pc + 1;
    case 0xF4: sfr[ACC] ^= 0xFF; return pc + 1;
    case 0xC4: v = sfr[ACC]; sfr[ACC] = (uint8_t)(((v << 4) & 0xF0) | (v >> 4)); return pc + 1;
    /* data transfer */
    case 0x74: sfr[ACC] = code[pc + 1]; return pc + 2;
    case 0xE5: v = drd(s, code[pc + 1]); sfr[ACC] = (uint8_t)v; return pc + 2;
    case 0xF5: dwr(s, code[pc + 1], sfr[ACC]); return pc + 2;
    case 0x75: dwr(s, code[pc + 1], code[pc + 2]); return pc + 3;
    case 0x85: v = drd(s, code[pc + 1]); dwr(s, code[pc + 2], v); return pc + 3;
    case 0xE2: case 0xE3:
        v = movx_read(s, (sfr[P2] << 8) | ram[s->rb + (op & 1)]); sfr[ACC] = (uint8_t)v; return pc + 1;
    case 0xF2: case 0xF3:
        movx_write(s, (sfr[P2] << 8) | ram[s->rb + (op & 1)], sfr[ACC]); return pc + 1;
    case 0x90: sfr[DPH] = code[pc + 1]; sfr[DPL] = code[pc + 2]; return pc + 3;
    case 0xA3: {
        int d = ((sfr[DPH] << 8) | sfr[DPL]) + 1;
        sfr[DPH] = (d >> 8) & 0xFF; sfr[DPL] = d & 0xFF;
        return pc + 1;
    }
    case 0x93: sfr[ACC] = code[(((sfr[DPH] << 8) | sfr[DPL]) + sfr[ACC]) & 0xFFFF]; return pc + 1;
    case 0x83: sfr[ACC] = code[(pc + 1 + sfr[ACC]) & 0xFFFF]; return pc + 1;
    case 0xE0: v = movx_read(s, (sfr[DPH] << 8) | sfr[DPL]); sfr[ACC] = (uint8_t)v; return pc + 1;
    case 0xF0: movx_write(s, (sfr[DPH] << 8) | sfr[DPL], sfr[ACC]); return pc + 1;
    case 0xC0: {
        int sp = (sfr[SP] + 1) & 0xFF;
        v = drd(s, code[pc + 1]);
        ram[sp] = (uint8_t)v; sfr[SP] = (uint8_t)sp;
        return pc + 2;
    }
    case 0xD0: {
        int sp = sfr[SP];
        v = ram[sp]; sfr[SP] = (sp - 1) & 0xFF;
        dwr(s, code[pc + 1], v);
        return pc + 2;
    }
    case 0xC5: a = code[pc + 1]; v = drd(s, a); dwr(s, a, sfr[ACC]); sfr[ACC] = (uint8_t)v; return pc + 2;
    /* boolean */
    case 0xC3: sfr[PSW] &= 0x7F; return pc + 1;
    case 0xD3: sfr[PSW] |= CY; return pc + 1;
    case 0xB3: sfr[PSW] ^= CY; return pc + 1;
    case 0xC2: wbit(s, code[pc + 1], 0); return pc + 2;
    case 0xD2: wbit(s, code[pc + 1], 1); return pc + 2;
    case 0xB2: a = code[pc + 1]; wbit(s, a, rbitl(s, a) ^ 1); return pc + 2;
    case 0xA2: t = sfr[PSW] & 0x7F; v = rbit(s, code[pc + 1]); sfr[PSW] = (uint8_t)(t | (v << 7)); return pc + 2;
    case 0x92: wbit(s, code[pc + 1], sfr[PSW] >> 7); return pc + 2;
    case 0x82: if (!rbit(s, code[pc + 1])) sfr[PSW] &= 0x7F; return pc + 2;
    case 0xB0: if (rbit(s, code[pc + 1])) sfr[PSW] &= 0x7F; return pc + 2;
    case 0x72: if (rbit(s, code[pc + 1])) sfr[PSW] |= CY; return pc + 2;
    case 0xA0: if (!rbit(s, code[pc + 1])) sfr[PSW] |= CY; return pc + 2;
    /* branches */
    case 0x80: return rel(pc + 2, code[pc + 1]);
    case 0x73: return (((sfr[DPH] << 8) | sfr[DPL]) + sfr[ACC]) & 0xFFFF;
    case 0x40: return (sfr[PSW] & CY) ? rel(pc + 2, code[pc + 1]) : pc + 2;
    case 0x50: return (sfr[PSW] & CY) ? pc + 2 : rel(pc + 2, code[pc + 1]);
    case 0x60: return sfr[ACC] ? pc + 2 : rel(pc + 2, code[pc + 1]);
    case 0x70: return sfr[ACC] ? rel(pc + 2, code[pc + 1]) : pc + 2;
    case 0x20: return rbit(s, code[pc + 1]) ? rel(pc + 3, code[pc + 2]) : pc + 3;
    case 0x30: return rbit(s, code[pc + 1]) ? pc + 3 : rel(pc + 3, code[pc + 2]);
    case 0x10:
        a = code[pc + 1];
        if (rbitl(s, a)) { wbit(s, a, 0); return rel(pc + 3, code[pc + 2]); }
        return pc + 3;
    case 0xB4: case 0xB5: {
        x = sfr[ACC];
        int y = op == 0xB4 ? code[pc + 1] : drd(s, code[pc + 1]), psw = sfr[PSW];
        sfr[PSW] = (uint8_t)(x < y ? (psw | CY) : (psw & 0x7F));
        return x != y ? rel(pc + 3, code[pc + 2]) : pc + 3;
    }
    case 0xD5:
        a = code[pc + 1]; v = (drdl(s, a) - 1) & 0xFF; dwr(s, a, v);
        return v ? rel(pc + 3, code[pc + 2]) : pc + 3;
    case 0xA5: return fault(s, 2, pc);
    }
    return fault(s, 2, pc);     /* not reached: every opcode is handled above */
}

/* ---- pins from outside (core.py's set_pin) ------------------------------------------------ */
void mcs51_set_pin(mcs51_t *s, int port, int bit, int level) {
    int mask = 1 << bit, old = s->external[port] & mask, nw = level ? mask : 0;
    if (old == nw) return;
    s->watching = 0;                     /* a loop watched under the old level proves nothing now */
    timers_sync(s, s->cycles);
    s->external[port] = (uint8_t)((s->external[port] & ~mask) | nw);
    if (port != 3) return;
    int pin = ((s->sfr[0xB0] & s->external[3]) >> bit) & 1;
    if (bit == 2 || bit == 3) {
        int x = bit - 2, it = x == 0 ? IT0 : IT1, ie = x == 0 ? IE0F : IE1F;
        s->gate_pins[x] = pin;
        timers_changed(s);
        if (s->sfr[TCON] & it) {
            if (!pin && old) s->sfr[TCON] |= ie;
        } else {
            s->sfr[TCON] = (uint8_t)((s->sfr[TCON] & ~ie) | (pin ? 0 : ie));
        }
        irq_changed(s, 0);
    } else if ((bit == 4 || bit == 5) && old && !nw) {
        count_edge(s, bit - 4);
        irq_changed(s, 0);
    }
}

/* ---- reset and the run loop --------------------------------------------------------------- */
void mcs51_reset(mcs51_t *s) {
    memset(s->sfr, 0, sizeof s->sfr);
    s->sfr[P0] = s->sfr[0x90] = s->sfr[0xA0] = s->sfr[0xB0] = 0xFF;
    s->sfr[SP] = 0x07;
    s->pc = 0; s->cycles = 0; s->rb = 0;
    s->tl[0] = s->tl[1] = s->th[0] = s->th[1] = 0;
    s->synced = 0; s->t1_overflows = 0; s->gate_pins[0] = s->gate_pins[1] = 1;
    timers_changed(s);
    s->ti_at = NEVER; s->busy_until = 0; s->frames = 0;
    s->nlevels = 0; s->irq_at = NEVER; s->attn = s->sent = 0;
    s->halted = 0; s->halt_pc = 0;
    s->n_out = s->n_tx = s->n_ev = 0;
    s->reads = 0; s->head = -1; s->length = -1; s->repeats = 0; s->watching = 0;
    s->skipped_cycles = s->skips = 0;
    memset(s->fails, 0, sizeof s->fails);
}

/* polling.py's "pure poll": the iteration since the watch began came back to the head after the
 * same number of cycles with the state as it found it, read no timer count and touched nothing
 * outside (no port or SBUF or MOVX write, no event, no interrupt bookkeeping). Until something it
 * can see changes, every further iteration does the same. */
static int pure_again(mcs51_t *s) {
    if (s->marks != s->watch_marks || (s->reads & 3)) return 0;
    sync_all(s);                         /* a TI or TF due by now is a change of state */
    s->sfr[PSW] = (uint8_t)((s->sfr[PSW] & 0xFE) | parity(s->sfr[ACC]));
    return !memcmp(s->ram, s->snap_ram, 256) && !memcmp(s->sfr, s->snap_sfr, 256);
}

/* The first cycle at which something a pure poll can see may change (polling.py's window): the
 * run's limit (the board's next event: a pin), the next interrupt check, TI, and the overflow of
 * a timer whose TF it reads while 0. */
static int64_t window(mcs51_t *s, int64_t limit) {
    int64_t end = limit < s->irq_at ? limit : s->irq_at;
    if (s->ti_at < end) end = s->ti_at;
    for (int x = 0; x < 2; x++) {
        int tf = x == 0 ? TF0 : TF1;
        if ((s->reads & 4) && !(s->sfr[TCON] & tf)) {
            int64_t t = next_overflow(s, x);
            if (t < end) end = t;
        }
    }
    return end;
}

/* After a backward jump to `npc` at cycle *cyc: watch the loop (its third time round with the
 * same period), then at the end of the watched iteration, if it was a pure poll, move the core
 * over the K whole iterations that end before the window closes: K * L cycles, the state as it is
 * (exactly what stepping them would leave). Returns 1 if nothing can ever end it (IDLE). */
static int backward(mcs51_t *s, int npc, int64_t *cyc, int64_t limit) {
    if (s->watching && npc == s->head && *cyc - s->head_cycle == s->length) {
        if (pure_again(s)) {
            int64_t end = window(s, limit);
            if (end >= NEVER) return 1;
            int64_t k = (end - 1 - *cyc) / s->length;
            if (k > 0) {
                *cyc += k * s->length;
                s->cycles = *cyc;
                s->skipped_cycles += k * s->length;
                s->skips++;
            }
            s->head_cycle = *cyc;
            s->fails[npc] = 0;
            return 0;                     /* still watching: the next iteration is the same */
        }
        if (s->fails[npc] < 255) s->fails[npc] = (s->reads & 3) ? 255 : s->fails[npc] + 1;
    }
    s->watching = 0;
    if (npc != s->head) {
        s->head = npc; s->head_cycle = *cyc; s->length = -1; s->repeats = 0;
        return 0;
    }
    int64_t length = *cyc - s->head_cycle;
    s->head_cycle = *cyc;
    if (length != s->length) { s->length = length; s->repeats = 0; return 0; }
    if (++s->repeats >= 2 && s->fails[npc] < 8) {
        sync_all(s);                     /* lazy flags (TI, TF) made current first */
        s->sfr[PSW] = (uint8_t)((s->sfr[PSW] & 0xFE) | parity(s->sfr[ACC]));
        memcpy(s->snap_ram, s->ram, 256);
        memcpy(s->snap_sfr, s->sfr, 256);
        s->reads = 0;
        s->watch_marks = s->marks;
        s->watching = 1;
    }
    return 0;
}

/* Execute instructions that end before cycle `limit` (core.py's run()). */
int mcs51_run(mcs51_t *s, int64_t limit) {
    if (s->halted) return R_FAULT;
    int64_t stop = s->cycles + CHUNK < limit ? s->cycles + CHUNK : limit;
    int pc = s->pc;
    int64_t cyc = s->cycles;
    for (;;) {
        if (cyc >= s->irq_at) {
            s->pc = pc; s->cycles = cyc; s->attn = 0;
            interrupts(s);
            pc = s->pc; cyc = s->cycles;
        }
        int op = s->code[pc], programmed = s->programmed[pc];
        int n = programmed ? s->cyc[op] : 1;
        if (cyc + n >= stop) {
            s->pc = pc; s->cycles = cyc;
            return stop == limit ? R_LIMIT : R_CHUNK;
        }
        cyc += n;
        s->cycles = cyc;
        s->pc = pc;
        int npc = programmed ? execute(s, pc, op) : fault(s, 1, pc);
        if (s->attn) {
            s->attn = 0;
            s->pc = npc;
            if (s->halted) { s->pc = pc; return R_FAULT; }
            if (s->n_out || s->stale_outputs || s->sent) { s->sent = 0; return R_OUTPUT; }
        }
        if (s->n_ev) { s->pc = npc; return R_EVENT; }
        if (npc <= pc && backward(s, npc, &cyc, limit)) {
            s->pc = npc;
            return R_IDLE;
        }
        pc = npc;
    }
}

/* One instruction, after serving a due interrupt (core.py's step()); its machine cycles. */
int mcs51_step(mcs51_t *s) {
    if (s->halted) return 0;
    int64_t start = s->cycles;
    if (s->cycles >= s->irq_at) { s->attn = 0; interrupts(s); }
    int pc = s->pc, op = s->code[pc];
    s->cycles += s->programmed[pc] ? s->cyc[op] : 1;
    int npc = s->programmed[pc] ? execute(s, pc, op) : fault(s, 1, pc);
    s->attn = s->sent = 0;
    if (!s->halted) s->pc = npc;
    return (int)(s->cycles - start);
}
