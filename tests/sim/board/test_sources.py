"""The flight image as a log source (sim/board/sources.py): its telemetry log, fitted."""

import pytest

from sim.board.sources import FLIGHT_IMAGE, SOURCES
from sim.ident import sources as model_sources
from sim.ident.identify import identify, warnings_of
from sim.ident.identify_study import SHOWCASE

from ..ident.test_sources import ACCURATE, TOLERANCE, _setup, plan  # noqa: F401 (a fixture)


def test_the_board_wing_adds_the_flight_image_to_the_model_sources():
    assert SOURCES == model_sources.SOURCES | {"flight-image": FLIGHT_IMAGE}


@pytest.mark.slow
@pytest.mark.toolchain
def test_the_fit_reads_the_flight_images_telemetry_log(plan):  # noqa: F811
    """The experiment run by the flight image under QEMU over its UART (`balance hil --io
    uart --plan --log`), its telemetry log as the board streams it, fitted: the controller
    and the excitation are the board's float32 C, the robot the simulator's robot B."""
    log, failed, truth = FLIGHT_IMAGE.log(_setup(), plan, dict(SHOWCASE["B"]), 7)
    assert not failed
    assert "board_status" in log
    fit = identify(_setup().params, log)
    errors = {k: fit.estimate[k] / truth[k] - 1 for k in ACCURATE}
    assert max(abs(e) for e in errors.values()) <= TOLERANCE, (errors, warnings_of(fit))
    assert fit.delay == truth["delay_steps"]
    assert all(fit.interval(k)[0] <= truth[k] <= fit.interval(k)[1] for k in ACCURATE), \
        [(k, fit.interval(k), truth[k]) for k in ACCURATE]
