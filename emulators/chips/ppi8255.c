/* Intel 8255A PPI, mode 0, in C: ppi8255.py statement for statement (that file is the reference
 * and says which datasheet facts are used; tests/test_locomotion_compiled.py holds the two equal).
 *
 * A port output change is handed to the board with ppi_output(board, ppi, port, value, mask) and
 * an input read asks it ppi_pins(board, ppi, port): the board file defines both (the nets are
 * its business, as `connect`/`read_pins` are in Python).
 */

/* CDEF-BEGIN */
typedef struct {
    int32_t index;               /* 0 ppi1, 1 ppi2: the source of its events */
    int32_t control;             /* the last mode-set word: it alone sets the directions */
    int32_t control_read_last;   /* policy: 1 "last" (a control read gives the word), 0 "float" */
    int32_t latch[3];            /* A, B, C */
    int32_t out_mask[3];         /* output bits per port, from `control` */
} ppi_t;
/* CDEF-END */

enum { PPI_A, PPI_B, PPI_C, PPI_CONTROL };
#define MODE_SET 0x80
#define UNSUPPORTED_MODES 0x64   /* group A mode bits 6-5, group B mode bit 2 */
#define PPI_FLOATING_BUS 0xFF

enum { EV_UNSUPPORTED_MODE = 1, EV_CONTROL_READ };

struct loco;
static void ppi_output(struct loco *b, ppi_t *p, int port, int value, int mask);
static int ppi_pins(struct loco *b, ppi_t *p, int port);
static void ppi_report(struct loco *b, ppi_t *p, int32_t code, int64_t a, int64_t c);

static void ppi_set_control(ppi_t *p, int word)
{
    p->control = word;
    p->out_mask[PPI_A] = word & 0x10 ? 0 : 0xFF;
    p->out_mask[PPI_B] = word & 0x02 ? 0 : 0xFF;
    p->out_mask[PPI_C] = (word & 0x08 ? 0 : 0xF0) | (word & 0x01 ? 0 : 0x0F);
}

static void ppi_emit(struct loco *b, ppi_t *p, int port)
{
    int mask = p->out_mask[port];
    ppi_output(b, p, port, p->latch[port] & mask, mask);
}

static void ppi_mode_set(struct loco *b, ppi_t *p, int value)
{
    if (value & UNSUPPORTED_MODES)
        ppi_report(b, p, EV_UNSUPPORTED_MODE, value, 0);
    ppi_set_control(p, value);
    /* Intel 8255A: every mode-set word clears all output latches, even with equal directions */
    p->latch[PPI_A] = p->latch[PPI_B] = p->latch[PPI_C] = 0;
    for (int port = PPI_A; port <= PPI_C; port++)
        ppi_emit(b, p, port);
}

static void ppi_bit_set_reset(struct loco *b, ppi_t *p, int value)
{
    int bit = 1 << ((value & 0x0E) >> 1);
    p->latch[PPI_C] = value & 1 ? p->latch[PPI_C] | bit : p->latch[PPI_C] & ~bit & 0xFF;
    if (p->out_mask[PPI_C] & bit)
        ppi_emit(b, p, PPI_C);
}

static void ppi_write(struct loco *b, ppi_t *p, int offset, int value)
{
    offset &= 3;
    if (offset == PPI_CONTROL) {
        if (value & MODE_SET)
            ppi_mode_set(b, p, value);
        else
            ppi_bit_set_reset(b, p, value);
        return;
    }
    /* the latch loads even when the port is an input; only output bits reach the pins */
    p->latch[offset] = value;
    int mask = p->out_mask[offset];
    if (mask)
        ppi_output(b, p, offset, value & mask, mask);
}

static int ppi_read(struct loco *b, ppi_t *p, int offset)
{
    offset &= 3;
    if (offset == PPI_CONTROL) {
        ppi_report(b, p, EV_CONTROL_READ, offset, p->control_read_last);
        return p->control_read_last ? p->control : PPI_FLOATING_BUS;
    }
    int mask = p->out_mask[offset];
    int pins = mask != 0xFF ? ppi_pins(b, p, offset) & 0xFF : 0;
    return (p->latch[offset] & mask) | (pins & ~mask & 0xFF);
}
