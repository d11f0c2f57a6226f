"""How the figures read: method colours from the table, readable y-limits, the reader's
names for envs and budgets, and medians on the evaluation grid."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgb

from tte.algorithms import methods
from tte.platform.report.data import RunData
from tte.platform.report.figures import (
    _band_of,
    budget_of,
    curves_of,
    panel_title,
    protocol_source,
)
from tte.platform.report.style import LineKey, budget_text, env_title, line_styles, view_limits

OURS, TD3 = "ours", "td3"


def test_every_method_keeps_its_table_colour_and_variants_get_another_dash():
    styles = line_styles([LineKey("Ours", OURS, "paper"), LineKey("TD3", TD3),
                          LineKey("Ours_M", OURS, "paper", expert_rank=1),
                          LineKey("Ours (linear)", OURS, "linear"),
                          LineKey("Ours [earlier]", OURS, "paper", earlier=True),
                          LineKey("Ours [separate]", OURS, "paper", ablated=True)])
    assert styles["Ours"].color == to_rgb(methods.METHODS[OURS].color)
    assert styles["TD3"].color == to_rgb(methods.METHODS[TD3].color)
    assert styles["Ours_M"].linestyle != styles["Ours"].linestyle
    assert styles["Ours_M"].color == styles["Ours"].color  # the other expert: dashed only
    assert styles["Ours [earlier]"].color != styles["Ours"].color  # a lighter shade of it
    assert styles["Ours [earlier]"].linestyle == styles["Ours"].linestyle
    other = styles["Ours [separate]"].color  # the ablation's critic: a darker shade of it
    assert other not in (styles["Ours"].color, styles["Ours [earlier]"].color)
    assert sum(other) < sum(styles["Ours"].color)
    assert line_styles([LineKey("TD3 alone", TD3)])["TD3 alone"] == styles["TD3"]  # every figure
    # a β schedule other than the method's own has its schedule's colour, in every figure
    assert styles["Ours (linear)"].color == to_rgb("tab:cyan")
    assert line_styles([LineKey("Ours (linear)", OURS, "linear")])["Ours (linear)"] == \
        styles["Ours (linear)"]
    assert all(s.linestyle != ":" for s in styles.values())  # dotted: the experts' lines


def test_a_crash_transient_is_clipped_but_a_full_range_is_kept():
    grid = np.arange(31)
    ours = np.r_[-72.0, -507.0, np.linspace(70, 260, 29)]
    td3 = np.r_[np.linspace(-150, -50, 20), np.linspace(-50, 150, 11)]
    lim = view_limits([ours, td3], [ours - 50, td3 - 100], [ours + 20, td3 + 90], [260.0])
    assert lim.clipped_below == -557.0 and -250 < lim.lo < -100 and lim.hi > 280
    cartpole = np.r_[9.0, 9.0, np.linspace(50, 500, len(grid) - 2)]
    keep = view_limits([cartpole], [cartpole - 1], [cartpole], [500.0])
    assert keep.clipped_below is None and keep.lo < 8 and keep.hi > 500


def test_titles_say_the_env_setting_and_the_budget():
    assert env_title("lunarlander-wind") == "LunarLander, wind 15 / turbulence 1.5"
    assert env_title("lunarlander-nowind") == "LunarLander, no wind"
    assert panel_title(("cartpole", "mpc_mismatched"), ("env", "expert")) == \
        "CartPole, moving constraints · mismatched MPC (model pole 0.3 m)"
    assert budget_text(3, 300_000, 10, 1_000_000) == "3 seeds × 300k steps (paper: 10 × 1M)"
    assert budget_text(10, 100_000, 10, 100_000) == "10 seeds × 100k steps"


def test_a_sweep_beyond_the_paper_names_its_full_protocol_not_the_papers():
    runs = [RunData({"seed": str(s), "steps": "100000"}, ((), ()), ((), ())) for s in (0, 1)]
    assert budget_of(runs, "ablation") == "2 seeds × 100k steps (protocol: 5 × 100k)"
    assert budget_of(runs, "cartpole") == "2 seeds × 100k steps (paper: 10 × 100k)"
    assert budget_of(runs, "no-such-sweep") == "2 seeds × 100k steps"
    assert [protocol_source(n) for n in ("ablation", "mismatch", "degrade", "cartpole", "beta")] \
        == ["protocol", "protocol", "protocol", "paper", "paper"]


def test_a_figure_whose_lines_hold_different_seed_counts_gives_their_range():
    def run(seed: int, method: str) -> RunData:
        return RunData({"seed": str(seed), "steps": "100000", "method": method},
                       ((), ()), ((), ()))

    ours, ours_o = [run(s, "ours") for s in range(7)], [run(s, "ours_o") for s in range(5)]
    lines = {"Ours": ours, "Ours_O": ours_o}
    assert budget_of(ours + ours_o, "cartpole", lines) == \
        "5–7 seeds × 100k steps (paper: 10 × 100k)"
    assert budget_of(ours + ours_o, "no-such-sweep", {"Ours": ours}) == "7 seeds × 100k steps"
    assert budget_text(10, 100_000, 10, 100_000, fewest=5) == \
        "5–10 seeds × 100k steps (paper: 10 × 100k)"


def test_a_trial_ending_a_step_past_its_budget_does_not_drop_the_median():
    def run(seed: int, last: int) -> RunData:
        return RunData({"seed": str(seed), "eval_interval": "5000"},
                       ([0, 5_000, 10_000, last], [0.0, 100.0, 200.0, 300.0]), ([], []))

    runs = [run(0, 15_000), run(1, 15_000), run(2, 15_001)]
    grid, med, lo, hi = _band_of(curves_of(runs, "eval", 5_000))
    assert grid.tolist() == [0, 5_000, 10_000, 15_000] and med[-1] == 300.0
    raw = _band_of([r.eval for r in runs])  # without the grid: one seed alone at 15,001
    assert raw[0][-1] == 15_001 and len(raw[0]) == 5


def test_a_line_of_longer_chunks_is_drawn_darker_only_beside_a_line_of_one_decision():
    from tte.platform.report.figures import style_keys

    def run(chunk: str) -> RunData:
        params = {"method": OURS, "expert": "mpc", "beta_schedule": "default",
                  "actor_critic": "skip", "sample_chunk": chunk}
        return RunData(params, ([0], [0.0]), ([0], [0.0]))

    keys = {k.label: k for k in style_keys({"Ours (1)": [run("1")], "Ours (8)": [run("8")]})}
    assert (keys["Ours (1)"].ablated, keys["Ours (8)"].ablated) == (False, True)
    (alone,) = style_keys({"Ours": [run("8")]})  # e.g. a smoke run: nothing to tell apart
    assert not alone.ablated
