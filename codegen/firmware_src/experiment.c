/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The experiment plan's excitation (experiment.h). */
#include "experiment.h"

#define PRBS_NONE 0u

typedef struct {
    float amplitude;
    uint16_t hold;   /* samples each register bit is held */
    uint16_t held;   /* samples of the current bit so far */
    uint16_t state;
    uint16_t mask;
    uint8_t bits;
    uint8_t tap;
    float value;
} prbs_t;

static balance_link_experiment_t plan_staged;
static bool plan_pending;
static bool running;
static bool this_tick; /* the last tick's commands carry the excitation */
static bool stopped;
static bool plan_refused;
static uint32_t ticks_left;
static prbs_t prbs_u_c;
static prbs_t prbs_tau;

static uint8_t tap_of(uint8_t bits)
{
    uint8_t tap = PRBS_NONE;
    if (bits == 9u) {
        tap = BALANCE_PRBS_TAP_9;
    } else if (bits == 10u) {
        tap = BALANCE_PRBS_TAP_10;
    } else if (bits == 11u) {
        tap = BALANCE_PRBS_TAP_11;
    } else {
        tap = PRBS_NONE;
    }
    return tap;
}

/* A comparison a NaN fails: inside [lo, hi] and so finite. */
static bool within(float x, float lo, float hi)
{
    return (x >= lo) && (x <= hi);
}

static bool signal_ok(float amplitude, uint16_t hold, uint8_t bits, float bound)
{
    return (tap_of(bits) != PRBS_NONE) && (hold > 0u) && within(amplitude, 0.0f, bound);
}

bool experiment_request(const balance_link_experiment_t *plan)
{
    const float huge = 1.0e30f;
    bool ok = signal_ok(plan->u_c_amplitude, plan->u_c_hold, plan->u_c_bits, BALANCE_F_MAX_N)
              && signal_ok(plan->tau_amplitude, plan->tau_hold, plan->tau_bits, BALANCE_TAU_MAX_NM)
              && within(plan->theta_bound, 0.0f, huge) && within(plan->y_low, -huge, huge)
              && within(plan->y_high, plan->y_low, huge);
    if (ok) {
        plan_staged = *plan;
        plan_pending = true;
    }
    plan_refused = !ok;
    return ok;
}

static void prbs_start(prbs_t *p, float amplitude, uint16_t hold, uint8_t bits, uint16_t seed)
{
    p->amplitude = amplitude;
    p->hold = hold;
    p->held = 0u;
    p->bits = bits;
    p->tap = tap_of(bits);
    uint32_t mask = (((uint32_t)1u) << bits) - (uint32_t)1u;
    p->mask = (uint16_t)mask;
    p->state = (uint16_t)(seed & p->mask);
    if (p->state == 0u) {
        p->state = 1u;
    }
    p->value = 0.0f;
}

/* x^bits + x^tap + 1, one new bit every `hold` samples: +amplitude for a 1, -amplitude for a 0. */
static float prbs_next(prbs_t *p)
{
    if (p->held == 0u) {
        uint32_t s = p->state;
        uint32_t bit = ((s >> ((uint32_t)p->bits - 1u)) ^ (s >> ((uint32_t)p->tap - 1u))) & 1u;
        p->state = (uint16_t)(((s << 1) | bit) & (uint32_t)p->mask);
        p->value = (bit != 0u) ? p->amplitude : -p->amplitude;
    }
    p->held++;
    if (p->held >= p->hold) {
        p->held = 0u;
    }
    return p->value;
}

static float clipped(float x, float bound)
{
    float out = x;
    if (x > bound) {
        out = bound;
    } else if (x < -bound) {
        out = -bound;
    } else {
        out = x;
    }
    return out;
}

static void start(void)
{
    prbs_start(&prbs_u_c, plan_staged.u_c_amplitude, plan_staged.u_c_hold, plan_staged.u_c_bits, plan_staged.u_c_seed);
    prbs_start(&prbs_tau, plan_staged.tau_amplitude, plan_staged.tau_hold, plan_staged.tau_bits, plan_staged.tau_seed);
    ticks_left = plan_staged.ticks;
    running = plan_staged.ticks > 0u;
    stopped = false;
    plan_pending = false;
}

void experiment_apply(const balance_input_t *in, balance_output_t *out)
{
    const uint32_t off = BALANCE_STATUS_DISARMED | BALANCE_STATUS_CUT_OFF;
    const uint32_t fault = BALANCE_STATUS_INPUT_NONFINITE | BALANCE_STATUS_INPUT_RANGE
                           | BALANCE_STATUS_STATE_RESET;
    bool armed = (out->status & off) == 0u;
    this_tick = false;
    if (plan_pending && armed) {
        start();
    }
    if (running) {
        bool inside = within((float)in->theta, -plan_staged.theta_bound, plan_staged.theta_bound)
                      && within((float)in->y, plan_staged.y_low, plan_staged.y_high);
        if (!armed || !inside) {
            running = false;
            stopped = true;
        } else {
            float du = prbs_next(&prbs_u_c);
            float dtau = prbs_next(&prbs_tau);
            if ((out->status & fault) == 0u) {
                out->u_c = (balance_real_t)clipped((float)out->u_c + du, BALANCE_F_MAX_N);
                out->tau = (balance_real_t)clipped((float)out->tau + dtau, BALANCE_TAU_MAX_NM);
            }
            this_tick = true;
            ticks_left--;
            running = ticks_left > 0u;
        }
    }
}

uint32_t experiment_status(void)
{
    uint32_t status = 0u;
    if (this_tick) {
        status |= BALANCE_BOARD_EXPERIMENT;
    }
    if (stopped) {
        status |= BALANCE_BOARD_EXPERIMENT_STOPPED;
    }
    if (plan_refused) {
        status |= BALANCE_BOARD_EXPERIMENT_REFUSED;
    }
    return status;
}
