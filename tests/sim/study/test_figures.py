"""Figures: what each one draws (the sizes and panels a reader relies on)."""

from PIL import Image

from derive.params import load
from sim.loop.simulate import Setup, simulate
from sim.study.figures import animate, plot_run

from ...conftest import PARAMS, REPO


def _run(design: str, duration: float = 0.5):
    setup = Setup(params=load(PARAMS[0]), generated=REPO / "generated" / design / "scenario1",
                  duration=duration)
    return setup, simulate(setup)


def test_the_run_plot_has_a_panel_for_each_actuator_and_x1_only_where_it_differs(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for design, panels in (("ankle-assist", 4), ("paper", 5)):
        setup, result = _run(design)
        before = set(plt.get_fignums())
        path = plot_run(result, setup, tmp_path, design=design)
        assert path.exists() and set(plt.get_fignums()) == before
        with Image.open(path) as im:
            assert im.height > 850 + 100 * (panels - 4)


def test_the_animation_is_at_least_600_px_wide(tmp_path):
    setup, result = _run("ankle-assist", 0.2)
    with Image.open(animate(result, setup.params, tmp_path / "a.gif", "title")) as im:
        assert im.width >= 600 and im.n_frames > 2
