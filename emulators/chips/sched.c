/* What the chips in C share with the Python ones: wire/sched.py's Scheduler and an event queue
 * standing for the EventSink.
 *
 * The Scheduler: one-shot events in (time, insertion number) order, the numbers drawn from the
 * same counter as the Python Scheduler they replace (the wrapper hands it over), so a host that
 * keeps events of its own with a `next_seq` place (LocomotionHost's encoder marks) finds them in
 * the same order. A board has a handful of events pending at most (the HCTLs' samples and PWM
 * refreshes), so the queue is a small array searched linearly; a cancelled event is removed at
 * once (Python drops it when it comes up: the same order for all the others).
 *
 * Events (protocol reports) are not Python calls: each is queued with its time, a code, its
 * source and up to three integers; the wrapper turns them into the dicts the Python chips give,
 * in the same order (emulators/boards/locomotion_compiled.py).
 */
#include <stdint.h>
#include <string.h>

#define SCHED_MAX 16
#define EVENTS_MAX 1024
#define EVENTS_ROOM 64          /* what one bus cycle or one quantum's samples can report */

/* CDEF-BEGIN */
typedef struct {
    int64_t now;                 /* ns */
    int64_t next_seq;            /* the next event's insertion number */
    int32_t n;
    int64_t t[16];
    int64_t seq[16];
    int32_t what[16];            /* who is called: the board's dispatch decides */
} sched_t;

typedef struct {
    int32_t n;
    int32_t code[1024];
    int32_t src[1024];
    int64_t t[1024];
    int64_t a[1024];
    int64_t b[1024];
    int64_t c[1024];
} events_t;
/* CDEF-END */

/* Schedule `what` at t (now, if that has passed); returns its handle. */
static int64_t sched_at(sched_t *s, int64_t t, int32_t what)
{
    int64_t seq = s->next_seq++;
    int i = s->n++;
    s->t[i] = t > s->now ? t : s->now;
    s->seq[i] = seq;
    s->what[i] = what;
    return seq;
}

static void sched_cancel(sched_t *s, int64_t handle)
{
    for (int i = 0; i < s->n; i++) {
        if (s->seq[i] == handle) {
            s->n--;
            s->t[i] = s->t[s->n];
            s->seq[i] = s->seq[s->n];
            s->what[i] = s->what[s->n];
            return;
        }
    }
}

/* The next event in (time, insertion) order, or -1. */
static int sched_head(const sched_t *s)
{
    int best = -1;
    for (int i = 0; i < s->n; i++) {
        if (best < 0 || s->t[i] < s->t[best] || (s->t[i] == s->t[best] && s->seq[i] < s->seq[best]))
            best = i;
    }
    return best;
}

/* Take event i off the queue: now is its time; returns its `what`. */
static int32_t sched_pop(sched_t *s, int i)
{
    int32_t what = s->what[i];
    s->now = s->t[i];
    s->n--;
    s->t[i] = s->t[s->n];
    s->seq[i] = s->seq[s->n];
    s->what[i] = s->what[s->n];
    return what;
}

static void report(events_t *e, int64_t now, int32_t src, int32_t code, int64_t a, int64_t b, int64_t c)
{
    int i = e->n;
    if (i >= EVENTS_MAX)
        return;                 /* cannot happen: callers stop with EVENTS_ROOM to spare */
    e->n = i + 1;
    e->code[i] = code;
    e->src[i] = src;
    e->t[i] = now;
    e->a[i] = a;
    e->b[i] = b;
    e->c[i] = c;
}
