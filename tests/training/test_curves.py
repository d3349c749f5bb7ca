"""Learning curves read every point of a resumed run (two event files, overlapping steps), also
from logs whose resume marker counted iterations while the scalars count env steps."""

import time

import numpy as np
from matplotlib.colors import to_hex
from torch.utils.tensorboard import SummaryWriter

from interscene_training.curves import curve_figure, plot_runs, read_scalars


def test_a_resumed_run_keeps_its_early_points_and_the_later_write_wins(tmp_path):
    first = SummaryWriter(str(tmp_path / "tb"))
    for step in range(10):
        first.add_scalar("episode/length", float(step), step)
    first.close()
    time.sleep(1.1)  # a new event file (its name holds the second it was opened)
    # resumed from a checkpoint at step 8; its purge marker in another unit (iterations: 3), as
    # earlier trainers wrote it, made TensorBoard drop every earlier point from step 3 on
    resumed = SummaryWriter(str(tmp_path / "tb"), purge_step=3)
    for step in range(8, 13):
        resumed.add_scalar("episode/length", 100.0 + step, step)
    resumed.close()
    steps, values = read_scalars(tmp_path, ["episode/length", "not/logged"])["episode/length"]
    np.testing.assert_array_equal(steps, np.arange(13))
    np.testing.assert_array_equal(values, [0, 1, 2, 3, 4, 5, 6, 7, 108, 109, 110, 111, 112])
    assert plot_runs([(str(tmp_path), "run")], tmp_path / "curve.png", tags=("episode/length",)).stat().st_size > 0



def test_each_run_keeps_its_colour_in_panels_where_an_earlier_run_has_no_points(tmp_path):
    for name, tags in (("a", ("x",)), ("b", ("x", "y"))):
        writer = SummaryWriter(str(tmp_path / name / "tb"))
        for tag in tags:
            for step in range(3):
                writer.add_scalar(tag, float(step), step)
        writer.close()
    figure = curve_figure([(str(tmp_path / "a"), "a"), (str(tmp_path / "b"), "b")], tags=("x", "y"))
    panel_x, panel_y = figure.axes
    assert [to_hex(line.get_color()) for line in panel_x.lines] == [to_hex("C0"), to_hex("C1")]
    assert [to_hex(line.get_color()) for line in panel_y.lines] == [to_hex("C1")]  # b's, not C0
    assert [text.get_text() for text in panel_x.get_legend().get_texts()] == ["a", "b"]
