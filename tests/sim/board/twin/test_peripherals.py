"""The twin's peripheral models against RM0090: the encoder interface, PWM, the clocks, the
USART and the watchdog."""

import numpy as np
import pytest

from sim.board.twin.devices import QUADRATURE, Encoder, Motor
from sim.board.twin.peripherals import Iwdg, Rcc, Timer, Usart


def _timer(bits: int = 32, top: int | None = None) -> Timer:
    t = Timer("TIM2", 0x40000000, clock=("APB1ENR", 0), bits=bits, clock_hz=lambda: 84_000_000)
    t.write(0x40000008, 4, 0x3)              # SMS = 3: encoder mode 3
    t.write(0x40000018, 4, 0x0101)           # CC1S = TI1, CC2S = TI2
    if top is not None:
        t.write(0x4000002C, 4, top)
    t.write(0x40000000, 4, 0x1)              # CEN
    return t


@pytest.mark.slow
def test_a_million_random_quadrature_edges_count_without_an_error():
    """Random walks of edges, reversing often, through 0 (the 32-bit counter wraps) and
    around a 16-bit counter's top: the count is the edges' sum, modulo ARR + 1."""
    rng = np.random.default_rng(35)
    for bits, top in ((32, 0xFFFFFFFF), (16, 999)):
        timer, walked = _timer(bits, top), _timer(bits, top)
        position = 0
        steps = np.where(rng.random(500_000) < 0.5, 1, -1)
        chunk: list[int] = []
        for step in steps:
            before, after = QUADRATURE[position % 4], QUADRATURE[(position + step) % 4]
            channel = 0 if before[0] != after[0] else 1
            timer.edge(channel)
            chunk.append(channel)
            position += int(step)
            assert timer.regs[0x24] == position % (top + 1)
            if len(chunk) == 1000:  # the twin's path: a tick's edges at once
                walked.walk(chunk)
                chunk = []
                assert walked.regs[0x24] == timer.regs[0x24] and walked.ti == timer.ti


def test_encoder_walks_one_edge_per_count_from_its_homing_position():
    edges = []
    enc = Encoder(5e-5, edges.append)
    enc.move_to(0.001)
    assert len(edges) == 20 and enc.count == 20
    enc.move_to(-0.0005)
    assert len(edges) == 50 and enc.count == -10


def test_a_channel_inverted_counts_backwards():
    timer = _timer()
    timer.write(0x40000020, 4, 0x2)          # CC1P: TI1 inverted
    enc = Encoder(1.0, timer.edge)
    enc.move_to(8.0)
    assert timer.regs[0x24] == (1 << 32) - 8


@pytest.mark.parametrize("mode, polarity, expected", [(6, 0, 0.25), (7, 0, 0.75), (6, 1, 0.75)])
def test_pwm_duty_is_ccr_over_arr_plus_one(mode, polarity, expected):
    t = Timer("TIM3", 0x40000400, clock=("APB1ENR", 1), bits=16, clock_hz=lambda: 84_000_000)
    t.write(0x4000042C, 4, 4199)             # 20 kHz at 84 MHz
    t.write(0x40000434, 4, 1050)
    t.write(0x40000418, 4, mode << 4)
    t.write(0x40000420, 4, 0x1 | (polarity << 1))
    t.write(0x40000400, 4, 0x1)
    assert t.duty() == pytest.approx(expected, abs=0.0)
    assert t.pwm_hz() == 20_000.0


def test_the_motor_pushes_toward_minus_y_while_its_direction_pin_is_high():
    m = Motor(20.0)
    assert m.force(0.5, dir_high=True) == -10.0 and m.force(0.5, dir_high=False) == 10.0


def _rcc(hse_hz: int | None) -> Rcc:
    return Rcc("RCC", 0x40023800, hse_hz=hse_hz, on_clock=lambda hz: None)


@pytest.mark.parametrize("hse_hz", [8_000_000, None])
def test_the_pll_gives_168_mhz_from_the_crystal_or_without_one_from_the_hsi(hse_hz):
    r = _rcc(hse_hz)
    assert r.sysclk_hz() == 16_000_000                  # out of reset: the HSI
    r.write(0x40023800, 4, 0x10001)                     # HSEON | HSION
    hse = bool(r.read(0x40023800, 4) & 0x20000)
    assert hse == (hse_hz is not None)
    source = 8 if hse else 16                           # PLLM: a 1 MHz VCO input
    r.write(0x40023804, 4, source | (336 << 6) | (7 << 24) | (0x400000 if hse else 0))
    r.write(0x40023800, 4, r.read(0x40023800, 4) | 0x01000000)
    assert r.read(0x40023800, 4) & 0x02000000            # PLLRDY
    r.write(0x40023808, 4, 0x1400 | 0x8000)             # APB1 / 4, APB2 / 2, still the HSI
    assert r.sysclk_hz() == 16_000_000
    r.write(0x40023808, 4, 0x1400 | 0x8000 | 0x2)       # SW = PLL
    assert r.read(0x40023808, 4) & 0xC == 0x8
    assert r.sysclk_hz() == 168_000_000
    assert (r.apb_hz(1), r.apb_hz(2), r.timer_hz(1)) == (42_000_000, 84_000_000, 84_000_000)


def test_a_pll_out_of_its_vco_range_never_locks():
    r = _rcc(8_000_000)
    r.write(0x40023804, 4, 8 | (500 << 6))              # N = 500: a 500 MHz VCO
    r.write(0x40023800, 4, 0x01000001)
    assert not r.read(0x40023800, 4) & 0x02000000


def test_usart_holds_one_byte_and_counts_the_rest_only_when_read():
    changed = []
    u = Usart("USART2", 0x40004400, clock=("APB1ENR", 17), irq=38, baud=115_200,
              pclk=lambda: 42_000_000, changed=lambda: changed.append(1))
    u.write(0x40004408, 4, round(42_000_000 / 115_200))
    u.write(0x4000440C, 4, 0x2000 | 0x8 | 0x4 | 0x20)
    u.receive(b"\x01\x02")
    assert u.line() and u.read(0x40004404, 4) == 1 and u.read(0x40004404, 4) == 2
    assert not u.line()
    u.write(0x40004404, 4, 0x55)
    assert u.take_sent() == b"\x55"
    u.write(0x40004408, 4, round(42_000_000 / 9600))   # another baud: the servo hears nothing
    u.write(0x40004404, 4, 0x55)
    assert u.take_sent() == b"" and u.wrong_baud == 1


def test_iwdg_times_out_after_rlr_plus_one_prescaled_lsi_periods():
    now = [1.0]
    w = Iwdg("IWDG", 0x40003000, lsi_hz=32_000.0, now=lambda: now[0])
    w.write(0x40003000, 4, 0x5555)
    w.write(0x40003004, 4, 0x3)
    w.write(0x40003008, 4, 50)
    w.write(0x40003000, 4, 0xCCCC)
    assert w.expires == pytest.approx(1.0 + 51 * 32 / 32_000.0)
    now[0] = 1.02
    w.write(0x40003000, 4, 0xAAAA)
    assert w.expires == pytest.approx(1.02 + 0.051)
    w.write(0x40003008, 4, 5)                # locked again: RLR keeps 50
    assert w.regs[0x08] == 50
