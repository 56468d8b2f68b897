"""Every figure shhs draws renders in resvg (an SVG renderer of its own, strict about the
format) to a picture of the document's size that shows the panels' ink, and stays small
whatever the run's length. Text is rendered with DejaVu Sans where the machine has it,
which resvg does not pick for `sans-serif` by itself."""

import io
import subprocess

import numpy as np
import pytest

resvg_py = pytest.importorskip("resvg_py")
mpimg = pytest.importorskip("matplotlib.image")


def render(path):
    """The SVG at `path` as an RGBA array, and its declared width and height."""
    text = open(path, encoding="utf-8").read()
    head = text[: text.index(">")]
    size = [int(head.split(f'{k}="')[1].split('"')[0]) for k in ("width", "height")]
    png = bytes(resvg_py.svg_to_bytes(svg_string=text, background="#ffffff",
                                      sans_serif_family="DejaVu Sans"))
    return mpimg.imread(io.BytesIO(png)), size


def ink(image, rgb):
    """How many pixels are within 0.1 of the colour `rgb` (0–255 each)."""
    want = np.array(rgb) / 255.0
    return int((np.abs(image[..., :3] - want).max(axis=-1) < 0.1).sum())


BLUE, RED, GREEN = (0x1F, 0x5F, 0xA8), (0xC0, 0x39, 0x2B), (0x2E, 0x8B, 0x57)


def test_the_main_jobs_figure_renders_small_with_its_overlays(cli, tmp_path):
    svg = tmp_path / "shhs.svg"
    subprocess.run([cli, "simulate", "models/shhs.shhs", "--plot", str(svg)],
                   check=True, capture_output=True)
    # 52,000 steps of 19 outputs: decimated to the plot's width.
    assert svg.stat().st_size < 1_500_000, svg.stat().st_size
    image, (w, h) = render(svg)
    assert image.shape[:2] == (h, w)
    # The first series of every panel, the second of the overlays (v; P_out), the third
    # of the powers (P_regen) and Figure 9's bars all show.
    assert ink(image, BLUE) > 20_000 and ink(image, RED) > 500 and ink(image, GREEN) > 100
    text = svg.read_text()
    for label in ["v_ref, v [km/h]", "P_in, P_out, P_regen [kW]", "p_acc [MPa]",
                  "energy over the run (Figure 9) [MJ]", "q_acc [L/min]", "t [s]"]:
        assert label in text, label


def test_the_plots_unit_is_the_users_where_asked_and_checked(cli, tmp_path):
    svg = tmp_path / "rc.svg"
    subprocess.run([cli, "simulate", "models/shhs.shhs", "--t-end", "20s", "--plot", str(svg),
                    "--unit", "Pa=bar", "--unit", "v=m/s"], check=True, capture_output=True)
    text = svg.read_text()
    assert "p_acc [bar]" in text and "v_ref, v [m/s]" in text
    done = subprocess.run([cli, "simulate", "models/shhs.shhs", "--plot", str(svg),
                           "--unit", "p_acc=L"], capture_output=True, text=True)
    assert done.returncode == 2 and "`p_acc` is in Pa" in done.stderr, done.stderr
    done = subprocess.run([cli, "simulate", "models/shhs.shhs", "--unit", "p_acc=bar"],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "give --plot" in done.stderr, done.stderr


def test_compares_figure_renders_with_a_time_axis_per_cycle(cli, tmp_path):
    svg = tmp_path / "cmp.svg"
    subprocess.run([cli, "compare", "models/conventional.shhs", "models/phhs.shhs",
                    "--cycle", "udds", "--cycle", "hwfet", "--plot", str(svg)],
                   check=True, capture_output=True)
    image, (w, h) = render(svg)
    assert image.shape[:2] == (h, w)
    assert ink(image, BLUE) > 5_000 and ink(image, RED) > 5_000  # a colour per model
    text = svg.read_text()
    for label in ["output power over udds", "output power over hwfet", "P_out, Phhs [kW]",
                  "P_out, Conventional [kW]", "E_in [MJ]", "eta_EE [%]", "Conventional"]:
        assert label in text, label


def test_optimizes_figures_10_to_12_render_with_the_infeasible_iterates_marked(cli, tmp_path):
    svg = tmp_path / "opt.svg"
    # From R1 = 1 ohm the divider's first iterate breaks the current limit (2.5 A at
    # R1 = 3 ohm): it is marked.
    subprocess.run([cli, "optimize", "tests/models/divider.shhs", "--t-end", "1s", "--acc-mass", "0",
                    "--set", "R1=1", "--limit", "max(i) <= 2.5 A", "--var", "R1=0.5..10",
                    "--plot", str(svg)], check=True, capture_output=True)
    image, (w, h) = render(svg)
    assert image.shape[:2] == (h, w)
    text = svg.read_text()
    for label in ["Figure 10", "Figure 11", "Figure 12", "P_in before", "P_out after", "infeasible"]:
        assert label in text, label
    assert ink(image, (0xE0, 0x10, 0x10)) > 20  # the crosses
