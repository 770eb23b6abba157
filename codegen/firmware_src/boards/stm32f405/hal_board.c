/* The board file for an STM32F405 on the UXA-90's actuator board: YOURS TO EDIT once
 * copied (`balance firmware --init-board FILE` writes it; nothing writes over your copy).
 * Register level, after RM0090 (rm0090.h); no heap, no DMA (QEMU models none), interrupt-
 * driven USARTs with ring buffers. The parts marked FILL IN depend on your wiring and your
 * robot, not on the part; `balance flash` refuses the file while any mark is left.
 *
 * - Clocks: HSE -> PLL -> 168 MHz SYSCLK, AHB 168, APB1 42, APB2 84 MHz, flash 5 wait
 *   states. Every wait is bounded: without a crystal the PLL runs from the HSI (still 168
 *   MHz); without a PLL the core stays on the 16 MHz HSI. Either is reported in the
 *   board status (hello and telemetry frames), and the tick and baud rates follow the
 *   clock the part really has.
 * - Link, USART1 (PA9 TX, PA10 RX) at BALANCE_LINK_BAUD: every tick a telemetry frame; a
 *   hello at start-up and on request; with a HIL request, taken only while disarmed,
 *   the sensors come from the host's sensor frames instead of the IMU and encoder. With
 *   the HIL request the board waits up to BALANCE_LINK_WAIT_TICKS for each frame (a real
 *   board on the bench); the lockstep request resets the part into a HIL whose tick clock
 *   stops while it waits for the host's sync (the emulated board: the same run whatever
 *   the host's speed). The IWDG does not stop: on a real part a host slower than
 *   BALANCE_WATCHDOG_MS resets the board out of lockstep, with both outputs off. The
 *   bounded wait (BALANCE_LINK_WAIT_TICKS, a tick for the servo's reply, the tick's work)
 *   stays inside it for every parameter file generate accepts (derive/safety.py).
 * - Ankle servo, USART2 (PA2 TX, PA3 RX) at 115,200 bps: one wCK position command a tick
 *   (wck.h); its 2-byte reply is read the next tick, and missing or bad replies are counted.
 * - IMU: an MPU-6000 on SPI1 (PA5-PA7, CS PA4), configured as the parameter file's [imu]
 *   says (BALANCE_IMU_* in balance_imu.h); the tilt and its rate from the generated
 *   complementary filter (balance_imu_step), the one the simulator runs.
 * - Cart encoder: TIM2 in encoder mode (PA0, PA1); cart motor: TIM3 CH1 PWM (PB4) with a
 *   direction pin (PB5).
 * - Live parameters: param_set and param_get frames on the link (params.h); a write is
 *   staged and swapped in at the next tick boundary.
 * - Experiment plans: the experiment frame on the link (experiment.h); the board status
 *   says whether a plan runs, was stopped or was refused.
 * - Deadman: while the main loop is stuck, the tick interrupt (main.c) calls
 *   hal_outputs_off every tick: zero duty, and the servo told once to stand where a zero
 *   torque puts it. The IWDG at BALANCE_WATCHDOG_MS is the backstop for a lost tick. */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "balance.h"
#include "balance_imu.h"
#include "balance_link.h"
#include "experiment.h"
#include "hal.h"
#include "link.h"
#include "params.h"
#include "rm0090.h"
#include "wck.h"

/* FILL IN: the board's crystal. */
#define HSE_HZ 8000000u
#define HSI_HZ 16000000u
#define SYSCLK_HZ 168000000u
#define PLL_INPUT_HZ 1000000u                  /* PLLM: the VCO input at 1 MHz */
#define PLLN 336u                              /* VCO 336 MHz */
#define PLLQ 7u                                /* 48 MHz for USB and SDIO */
#define READY_POLLS 100000u                    /* bound of every oscillator and PLL wait */
#define SERVO_BAUD 115200u
/* FILL IN: the ankle servo's ID and torque level, and the command count at theta = 0. */
#define SERVO_ID 0u
#define SERVO_TORQUE_LEVEL 0u
#define SERVO_CENTRE_COUNT 127u
#if BALANCE_ANKLE_POSITION
/* The parameter file's position servo ([hardware] servo_*): the generated driver commands it. */
#define SERVO_RESOLUTION_RAD BALANCE_SERVO_RESOLUTION_RAD
#else
/* FILL IN: a design for a torque-commanded ankle, on this board's wCK: the servo's stiffness
 * and resolution (params/hardware/wck-1413.toml; identify yours). A torque is commanded as a
 * position offset tau / stiffness from the tilt. Better: design with ankle_interface = position. */
#define SERVO_STIFFNESS_NM_PER_RAD 17.0f
#define SERVO_RESOLUTION_RAD 0.0185f
#endif
/* FILL IN: the cart encoder's scale and the count at B (after homing); the motor's force
 * at full duty, and the IMU's mounting (the axis theta turns about, and its sign). */
#define ENCODER_M_PER_COUNT 0.00005f               /* the parameter file's [hardware] encoder_resolution */
#define ENCODER_Y_AT_ZERO_M 0.0f
#define MOTOR_FORCE_AT_FULL_DUTY_N 20.0f
#define IMU_SIGN 1.0f
#define PWM_HZ 20000u
#define IMU_WHO_AM_I 0x68u
#define IMU_REG_WHO_AM_I 0x75u
#define IMU_REG_PWR_MGMT_1 0x6Bu
#define IMU_REG_USER_CTRL 0x6Au
#define IMU_REG_CONFIG 0x1Au
#define IMU_REG_GYRO_CONFIG 0x1Bu
#define IMU_REG_ACCEL_CONFIG 0x1Cu
#define IMU_REG_INT_STATUS 0x3Au                /* the SPI burst starts here, ACCEL_XOUT_H next */
#define IMU_DATA_RDY 0x01u                      /* INT_STATUS: a sample since the last read */
#define IMU_ACCEL_FS_SEL ((BALANCE_IMU_ACCEL_CONFIG >> 3) & 0x3u)  /* AFS_SEL: +-2 g << it */
/* A reading whose acceleration is further than this from 1 g is refused as corrupt: a bit
 * flipped in the high byte of accel Z on the bus (1 g at +-2 g) takes it near 0 g. The
 * robot's own accelerations at the mount stay inside it until well past a fall; a flip in
 * a low bit passes as noise (the MPU-6000 has no CRC). */
#define IMU_ACCEL_TOLERANCE_G 0.9f
#define SERVO_LOST_TICKS 2u                     /* replies missing in a row: the ankle is lost */
#define IMU_READ 0x80u
#define SPI_POLLS 10000u
#define RING_BYTES 256u
#define LSI_HZ 32000u                          /* nominal; 17-47 kHz over parts and temperature */
#define IWDG_PRESCALER_DIV32 0x3u

typedef struct {
    uint8_t data[RING_BYTES];
    volatile uint32_t head;                    /* written by the producer only */
    volatile uint32_t tail;                    /* written by the consumer only */
} ring_t;

static bool ring_put(ring_t *r, uint8_t byte)
{
    uint32_t next = (r->head + 1u) % RING_BYTES;
    bool room = next != r->tail;
    if (room) {
        r->data[r->head] = byte;
        r->head = next;
    }
    return room;
}

static bool ring_get(ring_t *r, uint8_t *byte)
{
    bool any = r->tail != r->head;
    if (any) {
        *byte = r->data[r->tail];
        r->tail = (r->tail + 1u) % RING_BYTES;
    }
    return any;
}

static void ring_clear(ring_t *r)
{
    r->tail = r->head;
}

typedef struct {
    uint32_t base;
    uint32_t irq;
    ring_t rx;
    ring_t tx;
    uint32_t overruns;                         /* bytes the USART lost (SR.ORE) */
} usart_t;

static usart_t link_port;   /* in .bss: the bases are set by hal_init */
static usart_t servo_port;
static uint32_t core_clock_hz = HSI_HZ;
static uint32_t board_status;

void USART1_IRQHandler(void);
void USART2_IRQHandler(void);

static void usart_irq(usart_t *u)
{
    uint32_t sr = USART_SR(u->base);
    if ((sr & (USART_SR_RXNE | USART_SR_ORE)) != 0u) {
        uint8_t byte = (uint8_t)(USART_DR(u->base) & 0xFFu); /* reading DR clears RXNE and ORE */
        if ((sr & USART_SR_ORE) != 0u) {
            u->overruns++;
        }
        (void)ring_put(&u->rx, byte);
    }
    bool sending = (USART_CR1(u->base) & USART_CR1_TXEIE) != 0u;
    while (sending && ((USART_SR(u->base) & USART_SR_TXE) != 0u)) {
        uint8_t byte;
        if (ring_get(&u->tx, &byte)) {
            USART_DR(u->base) = byte;
        } else {
            USART_CR1(u->base) &= ~USART_CR1_TXEIE;
            sending = false;
        }
    }
}

void USART1_IRQHandler(void) { usart_irq(&link_port); }
void USART2_IRQHandler(void) { usart_irq(&servo_port); }

/* Queue bytes for the interrupt to send; false (nothing queued) when they do not fit. The
 * interrupt is also set pending here, so the first byte leaves at once (and on QEMU, whose
 * USART raises no TXE interrupt, all of them: its TXE never clears). */
static bool usart_send(usart_t *u, const uint8_t *data, uint32_t n)
{
    uint32_t used = (u->tx.head + RING_BYTES - u->tx.tail) % RING_BYTES;
    bool fits = (used + n) < RING_BYTES;
    if (fits) {
        for (uint32_t i = 0u; i < n; i++) {
            (void)ring_put(&u->tx, data[i]);
        }
        USART_CR1(u->base) |= USART_CR1_TXEIE;
        NVIC_ISPR(u->irq / 32u) = 1u << (u->irq % 32u);
    }
    return fits;
}

static void usart_init(usart_t *u, uint32_t base, uint32_t pclk_hz, uint32_t baud, uint32_t irq)
{
    u->base = base;
    u->irq = irq;
    USART_CR1(u->base) = 0u;
    USART_BRR(u->base) = (pclk_hz + (baud / 2u)) / baud; /* oversampling by 16: mantissa.fraction */
    USART_CR1(u->base) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_IPR_BYTE(irq) = 0x40u;
    NVIC_ISER(irq / 32u) = 1u << (irq % 32u);
}

static bool wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    uint32_t polls = 0u;
    while (((*reg & mask) != value) && (polls < READY_POLLS)) {
        polls++;
    }
    return (*reg & mask) == value;
}

/* RM0090 6.2 and 7.2: HSE (or HSI) / M -> 1 MHz, x N -> 336 MHz, / 2 -> 168 MHz. */
static void clock_init(void)
{
    RCC_CR |= RCC_CR_HSION;
    RCC_APB1ENR |= RCC_APB1ENR_PWREN;
    PWR_CR |= PWR_CR_VOS;
    RCC_CR |= RCC_CR_HSEON;
    bool hse = wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY);
    uint32_t source_hz = hse ? HSE_HZ : HSI_HZ;
    if (!hse) {
        RCC_CR &= ~RCC_CR_HSEON;
        board_status |= BALANCE_BOARD_HSE_FAILED;
    }
    RCC_PLLCFGR = (source_hz / PLL_INPUT_HZ) | (PLLN << 6) | (0u << 16) | (PLLQ << 24)
                  | (hse ? RCC_PLLCFGR_PLLSRC_HSE : 0u);
    RCC_CR |= RCC_CR_PLLON;
    if (wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        FLASH_ACR = FLASH_ACR_LATENCY_5WS | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
        RCC_CFGR = RCC_CFGR_PPRE1_DIV4 | RCC_CFGR_PPRE2_DIV2;
        RCC_CFGR = (RCC_CFGR & ~RCC_CFGR_SW_MASK) | RCC_CFGR_SW_PLL;
        if (wait_set(&RCC_CFGR, RCC_CFGR_SWS_MASK, RCC_CFGR_SWS_PLL)) {
            core_clock_hz = SYSCLK_HZ;
        } else {
            RCC_CFGR = 0u;
            board_status |= BALANCE_BOARD_PLL_FAILED;
        }
    } else {
        RCC_CR &= ~RCC_CR_PLLON;
        board_status |= BALANCE_BOARD_PLL_FAILED;
    }
}

/* The bus clocks: APB1 = HCLK / 4 and APB2 = HCLK / 2 on the PLL, HCLK itself without it. */
static uint32_t bus_hz(uint32_t divider)
{
    uint32_t hz = core_clock_hz;
    if (core_clock_hz == SYSCLK_HZ) {
        hz = SYSCLK_HZ / divider;
    }
    return hz;
}

static uint32_t apb1_hz(void) { return bus_hz(4u); }
static uint32_t apb2_hz(void) { return bus_hz(2u); }

static void gpio_af(uint32_t base, uint32_t pin, uint32_t af)
{
    GPIO_MODER(base) = (GPIO_MODER(base) & ~(0x3u << (2u * pin))) | (GPIO_MODE_AF << (2u * pin));
    GPIO_OSPEEDR(base) |= 0x2u << (2u * pin);
    if (pin < 8u) {
        GPIO_AFRL(base) = (GPIO_AFRL(base) & ~(0xFu << (4u * pin))) | (af << (4u * pin));
    } else {
        GPIO_AFRH(base) = (GPIO_AFRH(base) & ~(0xFu << (4u * (pin - 8u)))) | (af << (4u * (pin - 8u)));
    }
}

static void gpio_output(uint32_t base, uint32_t pin, bool high)
{
    GPIO_BSRR(base) = high ? (1u << pin) : (1u << (pin + 16u));
    GPIO_MODER(base) = (GPIO_MODER(base) & ~(0x3u << (2u * pin))) | (GPIO_MODE_OUTPUT << (2u * pin));
}

/* FILL IN: the pin map (RM0090 and the STM32F405 datasheet's alternate functions). */
static void pins_init(void)
{
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN | RCC_AHB1ENR_GPIOBEN;
    gpio_af(GPIOA_BASE, 9u, 7u);   /* USART1 TX */
    gpio_af(GPIOA_BASE, 10u, 7u);  /* USART1 RX */
    gpio_af(GPIOA_BASE, 2u, 7u);   /* USART2 TX: servo bus */
    gpio_af(GPIOA_BASE, 3u, 7u);   /* USART2 RX */
    gpio_af(GPIOA_BASE, 0u, 1u);   /* TIM2 CH1: encoder A */
    gpio_af(GPIOA_BASE, 1u, 1u);   /* TIM2 CH2: encoder B */
    gpio_af(GPIOA_BASE, 5u, 5u);   /* SPI1 SCK */
    gpio_af(GPIOA_BASE, 6u, 5u);   /* SPI1 MISO */
    gpio_af(GPIOA_BASE, 7u, 5u);   /* SPI1 MOSI */
    gpio_output(GPIOA_BASE, 4u, true);  /* IMU chip select, idle high */
    gpio_af(GPIOB_BASE, 4u, 2u);   /* TIM3 CH1: cart motor PWM */
    gpio_output(GPIOB_BASE, 5u, false); /* cart motor direction */
}

/* --- the IMU (MPU-6000 on SPI1, mode 3) --- */
static bool imu_present;
static balance_imu_t imu_filter;
static float imu_rate;   /* rad/s, the gyro's rate of this tick (balance_input_t theta_dot) */

static bool spi_byte(uint8_t out, uint8_t *in)
{
    uint32_t polls = 0u;
    while (((SPI_SR(SPI1_BASE) & SPI_SR_TXE) == 0u) && (polls < SPI_POLLS)) {
        polls++;
    }
    SPI_DR(SPI1_BASE) = out;
    while (((SPI_SR(SPI1_BASE) & SPI_SR_RXNE) == 0u) && (polls < SPI_POLLS)) {
        polls++;
    }
    *in = (uint8_t)(SPI_DR(SPI1_BASE) & 0xFFu);
    return polls < SPI_POLLS;
}

static bool imu_transfer(uint8_t reg, uint8_t *data, uint32_t n)
{
    uint8_t ignored;
    GPIO_BSRR(GPIOA_BASE) = 1u << (4u + 16u);
    bool ok = spi_byte(reg, &ignored);
    for (uint32_t i = 0u; (i < n) && ok; i++) {
        ok = spi_byte(((reg & IMU_READ) != 0u) ? 0u : data[i], &data[i]);
    }
    GPIO_BSRR(GPIOA_BASE) = 1u << 4u;
    return ok;
}

static void imu_write(uint8_t reg, uint8_t value)
{
    uint8_t data = value;
    (void)imu_transfer(reg, &data, 1u);
}

static void imu_init(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_SPI1EN;
    SPI_CR1(SPI1_BASE) = SPI_CR1_MSTR | SPI_CR1_CPOL | SPI_CR1_CPHA | SPI_CR1_BR_DIV128
                         | SPI_CR1_SSM | SPI_CR1_SSI | SPI_CR1_SPE;
    imu_write(IMU_REG_PWR_MGMT_1, 0x03u);   /* clock from the gyro's Z PLL */
    imu_write(IMU_REG_USER_CTRL, 0x10u);    /* SPI only */
    imu_write(IMU_REG_CONFIG, BALANCE_IMU_CONFIG);              /* the DLPF */
    imu_write(IMU_REG_GYRO_CONFIG, BALANCE_IMU_GYRO_CONFIG);    /* gyro full scale */
    imu_write(IMU_REG_ACCEL_CONFIG, BALANCE_IMU_ACCEL_CONFIG);  /* accelerometer full scale */
    balance_imu_init(&imu_filter, IMU_SIGN);
    uint8_t who = 0u;
    imu_present = imu_transfer(IMU_REG_WHO_AM_I | IMU_READ, &who, 1u) && (who == IMU_WHO_AM_I);
}

static int16_t be16(const uint8_t *p)
{
    return (int16_t)(uint16_t)(((uint32_t)p[0] << 8) | (uint32_t)p[1]);
}

/* FILL IN with the mounting: theta turns about the IMU's X axis; gravity on Y and Z, and
 * IMU_SIGN makes the filter's tilt positive toward the cart's side. raw is the burst read
 * from ACCEL_XOUT_H (BALANCE_IMU_BURST_BYTES: accel X, Y, Z, temperature, gyro X, Y, Z, each
 * big-endian), from SPI1 or, in HIL, from the host's sensors_imu frame. False (the filter
 * not stepped) when the acceleration is not about 1 g: the reading is corrupt. */
static bool imu_filter_burst(const uint8_t *raw, float *theta)
{
    uint32_t per_g_shifted = 1u << IMU_ACCEL_FS_SEL;
    float counts_per_g = 16384.0f / (float)per_g_shifted;   /* the datasheet's LSB per g */
    float ay = (float)be16(&raw[2]) / counts_per_g;
    float az = (float)be16(&raw[4]) / counts_per_g;
    float norm2 = (ay * ay) + (az * az);
    float lo = 1.0f - IMU_ACCEL_TOLERANCE_G;
    float hi = 1.0f + IMU_ACCEL_TOLERANCE_G;
    bool plausible = (norm2 >= (lo * lo)) && (norm2 <= (hi * hi));
    if (plausible) {
        balance_imu_step(&imu_filter, be16(&raw[2]), be16(&raw[4]), be16(&raw[8]), theta, &imu_rate);
    }
    return plausible;
}

/* INT_STATUS and the burst in one transfer; false without a new sample (DATA_RDY clear: a
 * missed or a stuck sensor) or with a corrupt one. */
static bool imu_tilt(float *theta)
{
    uint8_t raw[1u + BALANCE_IMU_BURST_BYTES] = {0};
    bool ok = imu_present && imu_transfer(IMU_REG_INT_STATUS | IMU_READ, raw, sizeof raw);
    ok = ok && ((raw[0] & IMU_DATA_RDY) != 0u);
    return ok && imu_filter_burst(&raw[1], theta);
}

/* --- the cart: encoder and motor --- */
static float y_last;

static void encoder_init(void)
{
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN;
    TIM_SMCR(TIM2_BASE) = TIM_SMCR_SMS_ENCODER3;
    TIM_CCMR1(TIM2_BASE) = TIM_CCMR1_CC1S_TI1 | TIM_CCMR1_CC2S_TI2;
    TIM_ARR(TIM2_BASE) = 0xFFFFFFFFu;
    TIM_CNT(TIM2_BASE) = 0u;
    TIM_CR1(TIM2_BASE) = TIM_CR1_CEN;
}

static float encoder_y(void)
{
    return ENCODER_Y_AT_ZERO_M + ((float)(int32_t)TIM_CNT(TIM2_BASE) * ENCODER_M_PER_COUNT);
}

static void motor_init(void)
{
    RCC_APB1ENR |= RCC_APB1ENR_TIM3EN;
    TIM_PSC(TIM3_BASE) = 0u;
    TIM_ARR(TIM3_BASE) = (2u * apb1_hz() / PWM_HZ) - 1u; /* the APB1 timers run at 2 x PCLK1 */
    TIM_CCR1(TIM3_BASE) = 0u;
    TIM_CCMR1(TIM3_BASE) = TIM_CCMR1_OC1M_PWM1 | TIM_CCMR1_OC1PE;
    TIM_CCER(TIM3_BASE) = TIM_CCER_CC1E;
    TIM_EGR(TIM3_BASE) = TIM_EGR_UG;
    TIM_CR1(TIM3_BASE) = TIM_CR1_ARPE | TIM_CR1_CEN;
}

/* --- the link (USART1) --- */
static link_rx_t link_rx;
static uint16_t tx_seq;
static bool sensors_from_link;
static bool armed_once;
static bool have_sensor_seq;
static uint16_t sensor_seq;
static uint16_t frames_duplicate;
static uint16_t frames_lost;
static balance_link_sensors_t link_sensors;
static balance_link_sensors_imu_t link_sensors_imu;
static bool link_imu_burst;     /* this tick's frame was sensors_imu: the IMU path runs on it */
static bool lockstep;
static bool host_turn_over;     /* lockstep: the host's sync arrived */

/* The linker's last 8 bytes of RAM, which a system reset leaves as they were: the lockstep
 * request, across the reset it asks for. A word and its complement, so that power-up
 * contents do not pass for it. */
extern uint32_t _reset_words[2];
#define LOCKSTEP_WORD 0x4C4F434Bu

static void reset_into_lockstep(void)
{
    _reset_words[0] = LOCKSTEP_WORD;
    _reset_words[1] = ~LOCKSTEP_WORD;
    __asm volatile("dsb" ::: "memory");
    SCB_AIRCR = SCB_AIRCR_SYSRESETREQ;
    __asm volatile("dsb" ::: "memory");
    for (;;) {
    }
}

/* True once after a reset into lockstep: the words are cleared as they are read. */
static bool lockstep_requested(void)
{
    bool requested = (_reset_words[0] == LOCKSTEP_WORD) && (_reset_words[1] == ~LOCKSTEP_WORD);
    _reset_words[0] = 0u;
    _reset_words[1] = 0u;
    return requested;
}

static void link_send(uint8_t kind, const uint8_t *payload, uint32_t n)
{
    uint8_t encoded[BALANCE_LINK_MAX_ENCODED];
    uint32_t size = link_encode(kind, tx_seq, payload, n, encoded);
    if (usart_send(&link_port, encoded, size)) {
        tx_seq++;
    }
}

static void send_hello(void)
{
    balance_link_hello_t hello;
    uint8_t payload[BALANCE_LINK_HELLO_SIZE];
    hello.schema = BALANCE_LINK_SCHEMA;
    (void)memcpy(hello.build_id, balance_build_id(), BALANCE_BUILD_ID_BYTES);
    hello.core_clock_hz = core_clock_hz;
    hello.control_hz = BALANCE_CONTROL_HZ;
    hello.board_status = board_status | experiment_status();
    balance_link_pack_hello(&hello, payload);
    link_send(BALANCE_LINK_HELLO, payload, sizeof payload);
}

/* A sensor frame newer than the last one used is this tick's; an older or equal sequence
 * number is a duplicate; a jump past the next number counts the frames lost between. */
static bool accept_sensors(const link_frame_t *frame)
{
    uint16_t forward = (uint16_t)(frame->seq - sensor_seq);
    int16_t ahead = (int16_t)forward;
    bool fresh = (!have_sensor_seq) || (ahead > 0);
    if (fresh) {
        if (have_sensor_seq && (ahead > 1)) {
            uint16_t skipped = (uint16_t)(forward - 1u);
            frames_lost = (uint16_t)(frames_lost + skipped);
        }
        sensor_seq = frame->seq;
        have_sensor_seq = true;
        link_imu_burst = (frame->kind == BALANCE_LINK_SENSORS_IMU);
        if (link_imu_burst) {
            balance_link_unpack_sensors_imu(frame->payload, &link_sensors_imu);
        } else {
            balance_link_unpack_sensors(frame->payload, &link_sensors);
        }
    } else {
        frames_duplicate++;
    }
    return fresh;
}

static void handle_request(const link_frame_t *frame)
{
    balance_link_request_t request;
    balance_link_unpack_request(frame->payload, &request);
    if (request.what == BALANCE_LINK_REQUEST_HELLO) {
        send_hello();
    } else if (request.what == BALANCE_LINK_REQUEST_SYNC) {
        host_turn_over = true;
    } else if ((request.what == BALANCE_LINK_REQUEST_HIL) && !armed_once && !lockstep) {
        sensors_from_link = true;
        board_status |= BALANCE_BOARD_SENSORS_FROM_LINK;
        send_hello();
    } else if ((request.what == BALANCE_LINK_REQUEST_HIL_LOCKSTEP) && !armed_once && !lockstep) {
        reset_into_lockstep(); /* the boot hello answers it */
    } else {
        /* a request the board does not take (HIL once armed): the hello says so */
        send_hello();
    }
}

/* param_set and param_get: the answer is the parameter as it now stands. */
static void handle_param(const link_frame_t *frame)
{
    balance_link_param_value_t reply;
    uint8_t payload[BALANCE_LINK_PARAM_VALUE_SIZE];
    uint8_t result = BALANCE_PARAM_RESULT_READ;
    if (frame->kind == BALANCE_LINK_PARAM_SET) {
        balance_link_param_set_t set;
        balance_link_unpack_param_set(frame->payload, &set);
        result = params_write(set.index, set.value, set.table_crc);
        reply.index = set.index;
    } else {
        balance_link_param_get_t get;
        balance_link_unpack_param_get(frame->payload, &get);
        reply.index = get.index;
    }
    uint8_t read = params_read(reply.index, &reply.value, &reply.lo, &reply.hi);
    reply.result = (read == BALANCE_PARAM_RESULT_UNKNOWN) ? read : result;
    reply.table_crc = params_pending_crc();
    balance_link_pack_param_value(&reply, payload);
    link_send(BALANCE_LINK_PARAM_VALUE, payload, sizeof payload);
}

/* Every whole frame received so far; true when one was this tick's sensor frame. */
static bool link_poll(void)
{
    bool sensors = false;
    uint8_t byte;
    link_frame_t frame;
    while (ring_get(&link_port.rx, &byte)) {
        if (link_rx_push(&link_rx, byte, &frame)) {
            if (frame.kind == BALANCE_LINK_REQUEST) {
                handle_request(&frame);
            } else if ((frame.kind == BALANCE_LINK_PARAM_SET) || (frame.kind == BALANCE_LINK_PARAM_GET)) {
                handle_param(&frame);
            } else if (frame.kind == BALANCE_LINK_EXPERIMENT) {
                balance_link_experiment_t plan;
                balance_link_unpack_experiment(frame.payload, &plan);
                (void)experiment_request(&plan); /* refused: the board status says so */
            } else if (((frame.kind == BALANCE_LINK_SENSORS) || (frame.kind == BALANCE_LINK_SENSORS_IMU))
                       && sensors_from_link) {
                sensors = accept_sensors(&frame) || sensors;
            } else {
                link_rx.bad++;
            }
        }
    }
    return sensors;
}

/* HIL: wait for this tick's sensor frame, up to BALANCE_LINK_WAIT_TICKS of SysTick. */
static bool link_sensors_wait(void)
{
    uint32_t waited = 0u;
    bool got = link_poll();
    (void)SYST_CSR; /* reading clears COUNTFLAG: count the wraps from here */
    while (!got && (waited < BALANCE_LINK_WAIT_TICKS)) {
        if ((SYST_CSR & SYST_CSR_COUNTFLAG) != 0u) {
            waited++;
        }
        got = link_poll();
    }
    return got;
}

/* HIL lockstep: this tick's clock stops until the host ends its turn with the sync, after
 * the tick's sensor frame or in its place (a frame lost on the wire). The host has sent the
 * servo's reply before its turn on the link, so the reply is in by then too. */
static bool link_lockstep_wait(void)
{
    SYST_CSR &= ~SYST_CSR_ENABLE;
    host_turn_over = false;
    bool got = link_poll();
    while (!host_turn_over) {
        /* Sleep until a byte comes: with interrupts masked, a byte that lands between the
         * check and the WFI still wakes it (the interrupt is pending), and is taken at cpsie. */
        __asm volatile("cpsid i" ::: "memory");
        if (link_port.rx.head == link_port.rx.tail) {
            __asm volatile("wfi");
        }
        __asm volatile("cpsie i" ::: "memory");
        got = link_poll() || got;
    }
    SYST_CSR |= SYST_CSR_ENABLE;
    return got;
}

/* --- the ankle servo (USART2, wCK) --- */
static bool servo_commanded;
static uint16_t servo_missing;
static uint16_t servo_bad;
static uint32_t servo_silent_run;
static float theta_last;
static float servo_reading;      /* rad: the position in the servo's last valid reply */
static bool servo_held;          /* the deadman has told the servo to push nothing */
static bool servo_reading_valid;
static float servo_commanded_from; /* rad: the position the last command was an offset from */

/* The reply to the last tick's command: two bytes, a load and a position. */
static void servo_collect(void)
{
    uint8_t reply[WCK_REPLY_BYTES + 1u];
    uint32_t n = 0u;
    uint8_t byte;
    while (ring_get(&servo_port.rx, &byte)) {
        if (n < sizeof reply) {
            reply[n] = byte;
        }
        n++;
    }
    if (servo_commanded) {
        uint8_t load;
        uint8_t position;
        servo_reading_valid = false;
        if (n == 0u) {
            servo_missing++;
            servo_silent_run++;
        } else if ((n != WCK_REPLY_BYTES) || !wck_reply(reply, &load, &position)) {
            servo_bad++;
            servo_silent_run = 0u;
        } else {
            servo_silent_run = 0u;
            servo_reading = ((float)position - (float)SERVO_CENTRE_COUNT) * SERVO_RESOLUTION_RAD;
            servo_reading_valid = true;
        }
    }
    if (servo_silent_run >= BALANCE_SENSOR_LOSS_SAMPLES) {
        board_status |= BALANCE_BOARD_SERVO_SILENT;
    } else {
        board_status &= ~BALANCE_BOARD_SERVO_SILENT;
    }
}

/* In HIL the host answers in its own time: wait for the servo's reply within the tick's
 * sensor wait. On the robot it came long before (0.52 ms at 115,200 bps). */
static void servo_reply_wait(void)
{
    uint32_t waited = 0u;
    uint32_t n = (servo_port.rx.head + RING_BYTES - servo_port.rx.tail) % RING_BYTES;
    (void)SYST_CSR;
    while (servo_commanded && (n < WCK_REPLY_BYTES) && (waited < 1u)) {
        if ((SYST_CSR & SYST_CSR_COUNTFLAG) != 0u) {
            waited++;
        }
        n = (servo_port.rx.head + RING_BYTES - servo_port.rx.tail) % RING_BYTES;
    }
}

/* --- the HAL --- */
void hal_init(uint32_t control_hz)
{
    if ((RCC_CSR & RCC_CSR_IWDGRSTF) != 0u) {
        board_status |= BALANCE_BOARD_WATCHDOG_RESET;  /* said in every hello and telemetry frame */
    }
    RCC_CSR |= RCC_CSR_RMVF;
    lockstep = lockstep_requested();
    sensors_from_link = lockstep;
    if (lockstep) {
        board_status |= BALANCE_BOARD_SENSORS_FROM_LINK;
        board_status |= BALANCE_BOARD_LOCKSTEP;
    }
    clock_init();
    pins_init();
    RCC_APB2ENR |= RCC_APB2ENR_USART1EN;
    RCC_APB1ENR |= RCC_APB1ENR_USART2EN;
    link_rx_init(&link_rx);
    usart_init(&link_port, USART1_BASE, apb2_hz(), BALANCE_LINK_BAUD, USART1_IRQN);
    usart_init(&servo_port, USART2_BASE, apb1_hz(), SERVO_BAUD, USART2_IRQN);
    imu_init();
    encoder_init();
    motor_init();
    y_last = encoder_y();
    SYST_RVR = (core_clock_hz / control_hz) - 1u;
    SYST_CVR = 0u;
    SYST_CSR = SYST_CSR_ENABLE_TICKINT_CORE;
    uint32_t reload = (LSI_HZ / 32u) * BALANCE_WATCHDOG_MS / 1000u;
    IWDG_KR = IWDG_KR_UNLOCK;
    IWDG_PR = IWDG_PRESCALER_DIV32;
    IWDG_RLR = (reload > 0xFFFu) ? 0xFFFu : reload;
    IWDG_KR = IWDG_KR_START;
    send_hello();
}

bool hal_read_sensors(balance_input_t *in)
{
    bool fresh;
    if (sensors_from_link) {
        if (lockstep) {
            fresh = link_lockstep_wait();
        } else {
            fresh = link_sensors_wait();
            servo_reply_wait();
        }
        if (fresh && link_imu_burst) {
            float theta = 0.0f;
            fresh = imu_filter_burst(link_sensors_imu.imu, &theta);
            in->theta = theta;
            in->y = link_sensors_imu.y;
            in->y_dot = link_sensors_imu.y_dot;
            in->theta_dot = imu_rate;
        } else if (fresh) {
            in->theta = link_sensors.theta;
            in->y = link_sensors.y;
            in->y_dot = link_sensors.y_dot;
            in->theta_dot = link_sensors.theta_dot;
        } else {
            /* this tick's frame was lost: no sensor reading, the supervisor commands zero */
        }
    } else {
        (void)link_poll();
        float theta = 0.0f;
        fresh = imu_tilt(&theta);
        float y = encoder_y();
        in->theta = theta;
        in->y = y;
        in->y_dot = (y - y_last) / BALANCE_TS_S;
        in->theta_dot = imu_rate;
        y_last = y;
    }
    servo_collect();
    fresh = fresh && (servo_silent_run < SERVO_LOST_TICKS);
    if (fresh) {
        theta_last = in->theta;
    }
    return fresh;
}

void hal_motor_force_n(float u_c)
{
    float duty = fabsf(u_c) / MOTOR_FORCE_AT_FULL_DUTY_N;
    duty = (duty > 1.0f) ? 1.0f : duty;
    GPIO_BSRR(GPIOB_BASE) = (u_c < 0.0f) ? (1u << 5u) : (1u << (5u + 16u));
    uint32_t period = TIM_ARR(TIM3_BASE) + 1u;
    TIM_CCR1(TIM3_BASE) = (uint32_t)(duty * (float)period); /* duty = CCR1 / (ARR + 1) */
}

/* The servo holds a position: a torque is an offset from where the servo stands, so 0
 * commands its own position, where it pushes nothing. With a position design the generated
 * driver takes the servo's last reply (one tick old; the tilt until it has answered). */
void hal_ankle_torque_nm(float tau)
{
    uint8_t command[WCK_POSITION_COMMAND_BYTES];
#if BALANCE_ANKLE_POSITION
    servo_commanded_from = servo_reading_valid ? servo_reading : theta_last;
    float angle = balance_ankle_position(tau, servo_commanded_from);
#else
    servo_commanded_from = theta_last;
    float angle = theta_last + (tau / SERVO_STIFFNESS_NM_PER_RAD);
#endif
    wck_position_command(SERVO_ID, SERVO_TORQUE_LEVEL,
                         wck_position_count(angle, SERVO_RESOLUTION_RAD, SERVO_CENTRE_COUNT),
                         command);
    ring_clear(&servo_port.rx);
    servo_commanded = usart_send(&servo_port, command, sizeof command);
    servo_held = false;
}

/* The main loop is stuck, so the interrupt is the servo ring's only writer; a loop stuck
 * while queueing a command (the ring not empty) leaves that command to go out. */
void hal_outputs_off(void)
{
    TIM_CCR1(TIM3_BASE) = 0u;
    if (!servo_held && (servo_port.tx.head == servo_port.tx.tail)) {
        hal_ankle_torque_nm(0.0f);
        servo_held = true;
    }
}

void hal_watchdog_kick(void)
{
    IWDG_KR = IWDG_KR_RELOAD;
}

void hal_report(uint32_t status)
{
    if ((status & BALANCE_STATUS_DISARMED) == 0u) {
        armed_once = true;
    }
}

void hal_telemetry(balance_link_telemetry_t *t)
{
    uint8_t payload[BALANCE_LINK_TELEMETRY_SIZE];
    t->sensor_seq = sensor_seq;
    t->board_status = board_status | experiment_status();
    t->frames_bad = (uint16_t)link_rx.bad;
    t->frames_duplicate = frames_duplicate;
    t->frames_lost = frames_lost;
    t->servo_missing = servo_missing;
    t->servo_bad = servo_bad;
    t->servo_position = servo_commanded_from;
    balance_link_pack_telemetry(t, payload);
    link_send(BALANCE_LINK_TELEMETRY, payload, sizeof payload);
}
