"""Board files the twin must tell apart: the STM32F405 start filled in with the robot's own
values, and the classic wrong edits of it (each one or two lines), with what each does.
The tests and the report build them from the shipped start, so they follow its text."""

from __future__ import annotations

from pathlib import Path

from codegen.firmware import BOARD_START, FILL_IN

FILLED_IN = "filled in: the robot's wiring as the twin models it"

# name -> (what it is, [(text in the start, its replacement)])
WRONG_BOARDS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "tilt-negated": ("the IMU's tilt negated (IMU_SIGN -1)",
                     [("#define IMU_SIGN 1.0f", "#define IMU_SIGN -1.0f")]),
    "motor-reversed": ("the motor's direction pin reversed",
                       [("GPIO_BSRR(GPIOB_BASE) = (u_c < 0.0f) ? (1u << 5u) : (1u << (5u + 16u));",
                         "GPIO_BSRR(GPIOB_BASE) = (u_c < 0.0f) ? (1u << (5u + 16u)) : (1u << 5u);")]),
    "encoder-swapped": ("the encoder's channels swapped (TI1 inverted: the count runs backwards)",
                        [("    TIM_CCMR1(TIM2_BASE) = TIM_CCMR1_CC1S_TI1 | TIM_CCMR1_CC2S_TI2;\n",
                          "    TIM_CCMR1(TIM2_BASE) = TIM_CCMR1_CC1S_TI1 | TIM_CCMR1_CC2S_TI2;\n"
                          "    TIM_CCER(TIM2_BASE) = 0x2u; /* CC1P */\n")]),
    "counts-per-metre": ("the encoder's scale 2.5 times too small (20 um a count, not 50)",
                         [("#define ENCODER_M_PER_COUNT 0.00005f", "#define ENCODER_M_PER_COUNT 0.00002f")]),
}


def filled_in(text: str | None = None) -> str:
    """The start with every FILL IN mark done, its values kept: the robot the twin models."""
    return (text if text is not None else BOARD_START.read_text()).replace(FILL_IN, FILLED_IN)


def wrong_board(name: str) -> str:
    text = filled_in()
    for old, new in WRONG_BOARDS[name][1]:
        if text.count(old) != 1:
            raise ValueError(f"wrong board {name}: {old!r} is not once in {BOARD_START}")
        text = text.replace(old, new)
    return text


def write_board(folder: Path, name: str | None = None) -> Path:
    """A board file (the filled-in start, or a wrong one) in `folder`, alone there."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"hal_board_{name or 'filled'}.c"
    path.write_text(filled_in() if name is None else wrong_board(name))
    return path
