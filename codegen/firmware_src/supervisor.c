/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* Arming, fall cut-off and sensor-fault latches (derive/safety.py). A cut-off holds until
 * the part is reset; disarmed and cut off, both commands are zero. */
#include "supervisor.h"

#include <math.h>
#include <string.h>

#define INPUT_FAULT (BALANCE_STATUS_INPUT_NONFINITE | BALANCE_STATUS_INPUT_RANGE)
#define TIP_LEVEL (BALANCE_FALL_TIP_TAU_NM * (1.0f - 1.0e-6f)) /* as sim/loop/simulate.py */

static bool in_travel(float y)
{
    return (y >= BALANCE_FALL_Y_MIN_M) && (y <= BALANCE_FALL_Y_MAX_M);
}

typedef union {
    float value;
    uint32_t bits;
} float_bits_t;

static bool same_bits(float a, float b)
{
    float_bits_t x;
    float_bits_t y;
    x.value = a;
    y.value = b;
    return x.bits == y.bits;
}

static void zero_commands(balance_output_t *out, uint32_t status)
{
    out->u_c = 0.0f;
    out->y_ref = BALANCE_Y_EQ_M;
    out->v = 0.0f;
    out->tau = 0.0f;
    out->status = status;
}

void supervisor_init(supervisor_t *s)
{
    (void)memset(s, 0, sizeof *s);
    balance_init(&s->controller);
}

/* Disarmed: count valid samples inside the arming window; arm on the last of them. */
static uint32_t arming(supervisor_t *s, const balance_input_t *in, bool fresh)
{
    bool tilt_ok = fresh && (fabsf(in->theta) < BALANCE_ARM_THETA_RAD) && (isfinite(in->y_dot) != 0);
    bool cart_ok = fresh && in_travel(in->y);
    uint32_t status = BALANCE_STATUS_DISARMED;
    if (!tilt_ok) {
        status |= BALANCE_STATUS_ARM_WAIT_TILT;
    }
    if (!cart_ok) {
        status |= BALANCE_STATUS_ARM_WAIT_CART;
    }
    s->valid_run = (tilt_ok && cart_ok) ? (s->valid_run + 1u) : 0u;
    if (s->valid_run >= BALANCE_ARM_SAMPLES) {
        balance_init(&s->controller);
        s->armed = true;
        s->last_theta = in->theta;
        s->last_y = in->y;
        s->invalid_run = 0u;
        s->still_run = 0u;
        s->tip_run = 0u;
        status = 0u;
    }
    return status;
}

/* The fall and fault causes of one valid sample. */
static uint32_t sample_causes(supervisor_t *s, const balance_input_t *in)
{
    uint32_t causes = 0u;
    uint32_t since_valid = s->invalid_run + 1u;
    float allowed = BALANCE_ENCODER_JUMP_M * (float)since_valid;
    if (fabsf(in->theta) > BALANCE_FALL_THETA_RAD) {
        causes |= BALANCE_STATUS_FALL_TILT;
    }
    if (!in_travel(in->y)) {
        causes |= BALANCE_STATUS_FALL_CART;
    }
    if (fabsf(in->y - s->last_y) > allowed) {
        causes |= BALANCE_STATUS_FAULT_ENCODER_JUMP;
    }
    s->still_run = same_bits(in->theta, s->last_theta) ? (s->still_run + 1u) : 0u;
    if (s->still_run >= BALANCE_IMU_STUCK_SAMPLES) {
        causes |= BALANCE_STATUS_FAULT_IMU_STUCK;
    }
    s->last_theta = in->theta;
    s->last_y = in->y;
    return causes;
}

/* Armed: balance_step, then the fall and fault criteria on what it saw and commanded. */
static uint32_t armed_step(supervisor_t *s, const balance_input_t *in, bool fresh, balance_output_t *out)
{
    balance_input_t sample = *in;
    uint32_t causes = 0u;
    if (!fresh) {
        sample.theta = NAN; /* balance_step's input fault: zero commands, a bumpless restart */
    }
    balance_step(&s->controller, &sample, out);
    bool valid = fresh && ((out->status & INPUT_FAULT) == 0u);
    if (valid) {
        causes = sample_causes(s, in);
        s->invalid_run = 0u;
    } else {
        s->invalid_run++;
    }
    if (s->invalid_run >= BALANCE_SENSOR_LOSS_SAMPLES) {
        causes |= BALANCE_STATUS_FAULT_SENSOR;
    }
    s->tip_run = (fabsf(out->tau) >= TIP_LEVEL) ? (s->tip_run + 1u) : 0u;
    if (s->tip_run >= BALANCE_FALL_TIP_SAMPLES) {
        causes |= BALANCE_STATUS_FALL_TIP;
    }
    if ((isfinite(out->u_c) == 0) || (isfinite(out->tau) == 0)) {
        causes |= BALANCE_STATUS_FAULT_SENSOR; /* never reached: balance_step's outputs are finite */
    }
    return causes;
}

void supervisor_step(supervisor_t *s, const balance_input_t *in, bool fresh, balance_output_t *out)
{
    uint32_t lost = fresh ? 0u : BALANCE_STATUS_FRAME_LOST;
    if (s->latched != 0u) {
        zero_commands(out, s->latched | BALANCE_STATUS_CUT_OFF | lost);
    } else if (!s->armed) {
        uint32_t status = arming(s, in, fresh);
        if (status != 0u) {
            zero_commands(out, status | lost);
        }
    } else {
        /* armed below */
    }
    if ((s->latched == 0u) && s->armed) {
        uint32_t causes = armed_step(s, in, fresh, out);
        if (causes != 0u) {
            s->latched = causes;
            zero_commands(out, out->status | causes | BALANCE_STATUS_CUT_OFF | lost);
        } else {
            out->status |= lost;
        }
    }
}
