"""Figures: what the colours mean, legends, axes, and labels that fit and do not overlap.

Each test inspects the Matplotlib objects after drawing (the renderer's extents), not a
picture: a label outside the figure is clipped in the saved PNG, and overlapping tick
labels are unreadable.
"""

from __future__ import annotations

import dataclasses

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import robotprint as rp  # noqa: E402
from robotprint import plots  # noqa: E402


@pytest.fixture(scope="module")
def runs(small):
    with_field = rp.simulate(small)
    return with_field, rp.simulate(small, field=False)


def _drawn_tick_labels(ax) -> set[int]:
    """ids of the tick labels of ticks inside the axes' view (the others are not drawn)."""
    drawn = set()
    axes = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])
    for axis in axes:
        low, high = sorted(axis.get_view_interval())
        tol = 1e-9 * max(abs(low), abs(high), 1e-300)
        for tick in axis.get_major_ticks() + axis.get_minor_ticks():
            if low - tol <= tick.get_loc() <= high + tol:
                drawn.update({id(tick.label1), id(tick.label2)})
    return drawn


def _texts_inside(fig) -> list[str]:
    """Texts (labels, titles, drawn tick labels, legend entries) that stick out of the
    figure, drawn as plots.save draws it (twice: the layout settles)."""
    fig.canvas.draw()
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    drawn, ticks = set(), set()
    for ax in fig.axes:
        drawn |= _drawn_tick_labels(ax)
        axes = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])
        for axis in axes:
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks.update({id(tick.label1), id(tick.label2)})
    outside = []
    for text in fig.findobj(matplotlib.text.Text):
        if not text.get_visible() or not text.get_text().strip():
            continue
        if id(text) in ticks and id(text) not in drawn:
            continue
        extent = text.get_window_extent(renderer)
        if (extent.x0 < box.x0 - 1 or extent.y0 < box.y0 - 1 or extent.x1 > box.x1 + 1
                or extent.y1 > box.y1 + 1):
            outside.append(text.get_text())
    return outside


def _overlapping_ticks(ax) -> list[tuple[str, str]]:
    ax.figure.canvas.draw()
    ax.figure.canvas.draw()
    renderer = ax.figure.canvas.get_renderer()
    drawn = _drawn_tick_labels(ax)
    pairs = []
    axes = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])
    for axis in axes:
        labels = [t for t in axis.get_ticklabels(which="both")
                  if t.get_visible() and t.get_text() and id(t) in drawn]
        boxes = [t.get_window_extent(renderer) for t in labels]
        for i in range(len(boxes) - 1):
            if boxes[i].overlaps(boxes[i + 1]):
                pairs.append((labels[i].get_text(), labels[i + 1].get_text()))
    return pairs


def _legend_labels(ax) -> list[str]:
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


def test_no_charged_pixels_in_the_legend_when_the_field_is_off(runs, small):
    with_field, without = runs
    on = plots.pattern(with_field).axes[0]
    off = plots.pattern(without).axes[0]
    assert any("charged pixels" in t for t in _legend_labels(on))
    assert not any("charged" in t for t in _legend_labels(off))
    assert "pixels (field off)" in _legend_labels(off)
    switched = plots.pattern(rp.simulate(small.with_overrides({"physics.electric": "off"})))
    assert not any("charged" in t for t in _legend_labels(switched.axes[0]))


def test_a_charge_table_is_drawn_by_charge_with_a_diverging_colour_bar(small):
    table = np.where(np.add.outer(np.arange(10), np.arange(10)) % 3 == 0, 4e-5, -8e-5)
    sc = small.replace(bed={"pixel_charge": table})
    fig = plots.pattern(rp.simulate(sc))
    pixels = [c for c in fig.axes[0].collections
              if "charge" in str(c.get_label()) and c.get_array() is not None]
    assert len(pixels) == 1
    values = np.asarray(pixels[0].get_array())
    np.testing.assert_array_equal(np.sort(np.unique(values)), [-8e-5, 4e-5])
    low, high = pixels[0].get_clim()
    assert low == -high == -8e-5  # centred at 0
    assert pixels[0].get_cmap().name == plots.CHARGE_CMAP
    assert any(ax.get_ylabel() == "pixel charge [C]" for ax in fig.axes)


def test_a_charge_table_of_zeros_or_of_one_charge_is_drawn(small):
    for table, labels in ((np.zeros((10, 10)), {"pixels off"}),
                          (np.where(np.eye(10) > 0, -8e-5, 0.0),
                           {"charged pixels (-8e-05 C each)", "pixels off"})):
        fig = plots.pattern(rp.simulate(small.replace(bed={"pixel_charge": table})))
        assert labels <= set(_legend_labels(fig.axes[0]))
        assert not any(ax.get_ylabel() == "pixel charge [C]" for ax in fig.axes)


def test_the_comparison_does_not_share_axes_and_each_panel_fits_its_pattern(runs):
    with_field, without = runs
    fig = plots.comparison(with_field, without)
    left, right = fig.axes[0], fig.axes[1]  # then their colour bars
    assert not left.get_shared_x_axes().joined(left, right)
    for ax, res in ((left, with_field), (right, without)):
        pos = res.landing_position[res.landed]
        width = np.ptp(pos[:, [0, 2]], axis=0).max()
        span = np.diff(ax.get_xlim())[0]
        assert width / span > 0.8, (width, span)  # the pattern fills its panel


def test_labels_fit_in_the_figures(runs, small):
    with_field, without = runs
    history = {"generation": np.arange(1, 6), "best": np.geomspace(1, 1e-3, 5),
               "mean_parents": np.geomspace(2, 2e-3, 5), "mean_population": np.full(5, 3.0)}
    from robotprint.tolerance import tolerance_study

    study = tolerance_study(small.with_overrides({"numerics.duration": 0.02}), samples=4)
    for fig in (plots.convergence(history, refined=1e-6), plots.pattern(with_field),
                plots.comparison(with_field, without), plots.toolpath(with_field),
                plots.tolerance(study),
                plots.landing_temperatures([with_field, without], ["a", "b"])):
        assert _texts_inside(fig) == []


def test_the_convergence_plot_shows_the_refined_cost():
    history = {"generation": np.arange(1, 6), "best": np.geomspace(1, 1e-3, 5),
               "mean_parents": np.geomspace(2, 2e-3, 5), "mean_population": np.full(5, 3.0)}
    ax = plots.convergence(history, refined=1e-7).axes[0]
    assert any(t.startswith("after refinement (Pi = 1e-07)") for t in _legend_labels(ax))
    ax = plots.convergence(history, refined=0.0).axes[0]
    assert any("after refinement (Pi = 0" in t for t in _legend_labels(ax))
    ax = plots.convergence(history).axes[0]
    assert not any("refinement" in t for t in _legend_labels(ax))


def _labelled_ticks(ax) -> list[int]:
    """Drawn tick labels per axis."""
    ax.figure.canvas.draw()
    drawn = _drawn_tick_labels(ax)
    axes = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])
    return [sum(1 for t in axis.get_ticklabels(which="both")
                if t.get_visible() and t.get_text() and id(t) in drawn) for axis in axes]


def test_no_crowded_or_overlapping_tick_labels(runs, small):
    """The 3D tool path had 9 labels on each 0.8 m axis; now at most 6, none overlapping."""
    with_field, _ = runs
    from robotprint.tolerance import tolerance_study

    study = tolerance_study(small.with_overrides({"numerics.duration": 0.1}), samples=12)
    for ax in [plots.toolpath(with_field).axes[0], *plots.tolerance(study).axes]:
        assert _overlapping_ticks(ax) == []
        assert max(_labelled_ticks(ax)) <= 6, _labelled_ticks(ax)


def test_legends_are_outside_the_pixels(runs):
    with_field, _ = runs
    for fig in (plots.pattern(with_field),
                plots.pattern_over_target(with_field.landing_position,
                                          with_field.landing_position, with_field.scenario)):
        ax = fig.axes[0]
        fig.canvas.draw()
        legend = ax.get_legend().get_window_extent(fig.canvas.get_renderer())
        assert not legend.overlaps(ax.get_window_extent(fig.canvas.get_renderer()))


def test_the_animation_has_a_temperature_colour_bar(runs, tmp_path, small):
    from robotprint.animate import animate

    sc = small.with_overrides({"numerics.duration": 0.01})
    result = rp.simulate(sc, record_interval=sc.end_time() / 20)
    labels = []
    import matplotlib.figure

    original = matplotlib.figure.Figure.colorbar

    def spy(self, mappable, **kwargs):
        bar = original(self, mappable, **kwargs)
        labels.append((mappable.get_cmap().name, mappable.norm.vmin, mappable.norm.vmax))
        return bar

    matplotlib.figure.Figure.colorbar = spy
    try:
        animate([result], tmp_path / "a.gif", frames=2, progress=False)
    finally:
        matplotlib.figure.Figure.colorbar = original
    assert labels == [("coolwarm", min(sc.bed.temperature, sc.air.temperature),
                       sc.droplet.initial_temperature)]


def test_a_run_where_nothing_lands_says_so_rather_than_zeros(small):
    cut = small.with_overrides({"numerics.settling_time": 0.005})  # no droplet reaches the bed
    runs = rp.simulate(cut), rp.simulate(cut, field=False)
    summary = runs[0].summary()
    assert summary["outcomes"] == {"not landed in time": cut.release_times().size}
    assert summary["mean_flight_time"] is None and summary["spread"] is None
    titles = [ax.get_title() for ax in plots.comparison(*runs).axes]
    assert all("none landed" in t for t in titles[:2])


def test_the_comparison_and_the_deposit_charge_titles_say_what_the_panels_are(small):
    runs = rp.simulate(small), rp.simulate(small, field=False)
    titles = [ax.get_title() for ax in plots.comparison(*runs).axes[:2]]
    assert titles[0].startswith("with the charged bed: ")
    assert titles[1].startswith("without the charged bed: ")
    fig = plots.comparison(*runs, ("with interactions", "without interactions"))
    assert _texts_inside(fig) == []
    titles = [ax.get_title() for ax in fig.axes[:2]]
    assert titles[0].startswith("with interactions: ") and "charged bed" not in titles[0]
    many = rp.simulate(small.with_overrides({"physics.deposition": "stack"}))
    d = many.deposits
    # the square drawn through the middle of the deposits (they lie at x = 0.29-0.30 m)
    half = float(np.median(np.abs(d.position[d.landed, 0])))
    many = dataclasses.replace(many, scenario=small.with_overrides({"bed.size": 2 * half}))
    inside = d.landed & np.all(np.abs(d.position[:, [0, 2]]) <= half, axis=1)
    assert 0 < inside.sum() < d.landed.sum()  # some deposits beside the square
    fig = plots.deposit_charge(many, name="a test")
    assert _texts_inside(fig) == []
    title = fig.axes[0].get_title()
    assert title == (f"a test: charge on the bed at the end\n{d.charge[d.landed].sum():.3g} C "
                     f"in all, {d.charge[inside].sum():.3g} C inside the pixel square")
