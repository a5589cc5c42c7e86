"""The paper's panels (``shared/EXPERIMENTS.md``), one :class:`~biodream.experiments.panels.Panel`
each: Fig 1C, 1D, 2A-E, 3B-D, Pong from pixels, 4A and 4B."""

from __future__ import annotations

from biodream.experiments.panels import (
    DREAM,
    DREAM_ONLY_PG,
    DREAMING_VS_NOT,
    NO_DREAM,
    Panel,
    curves_panel,
    inspection_panel,
)

_FIG4A_EQUAL = "no dreaming, 1 equal update"
_FIG4A_REGISTERED = ("dreaming", "planning n_fut=1", "planning n_fut=8")
"""Fig 4A's conditions contrasted with no dreaming in docs/results/fig4a/PROTOCOL.md."""

PAPER: tuple[Panel, ...] = (
    inspection_panel(
        "fig1c",
        "Fig 1C: one frame of the world as the network perceives it",
        "pong-ram",
        "perception",
        "-",
        games=1,
    ),
    inspection_panel(
        "fig1d",
        "Fig 1D: a frame drawn from the model's predicted world state in a dream",
        "pong-ram",
        "dream_frames",
        "dreams look like imperfect Pong",
        n_frames=1,
    ),
    inspection_panel(
        "fig2a",
        "Fig 2A: three consecutive frames reconstructed during a dream",
        "pong-ram",
        "dream_frames",
        "dreams look like imperfect Pong",
        n_frames=3,
    ),
    inspection_panel(
        "fig2b",
        "Fig 2B: spikes of agent and model in one dream; policy and predicted paddle y",
        "pong-ram",
        "raster",
        "the predicted paddle y follows the policy (goes up when p(UP) is high)",
        xi_index=2,
    ),
    curves_panel(
        "fig2c",
        "Fig 2C: Pong (RAM), with vs without dreaming",
        "pong-ram",
        "dreaming learns markedly faster: fewer interactions to a good reward",
        conditions=DREAMING_VS_NOT,
        plot="curves",
    ),
    curves_panel(
        "fig2d",
        "Fig 2D: policy gradient only during dreams (awake: only the model learns)",
        "pong-ram",
        "the agent still learns to win",
        conditions={"dreaming, no awake policy gradient": DREAM_ONLY_PG},
        plot="curves",
    ),
    curves_panel(
        "fig2e",
        "Fig 2E: as 2D, the model stops learning after 40 x 5000 interactions",
        "pong-ram",
        "the policy stops improving after the freeze",
        conditions={
            "dreaming, no awake policy gradient, model frozen": [
                *DREAM_ONLY_PG,
                "model.freeze_after=200000",
            ]
        },
        games=4000,
        plot="curves",
    ),
    inspection_panel(
        "fig3b",
        "Fig 3B: a real world variable and the n_fut-step predictions made along it",
        "pong-ram",
        "planning",
        "predictions track the real future",
    ),
    curves_panel(
        "fig3c",
        "Fig 3C: planning (n_fut = 1) vs no planning",
        "pong-ram",
        "planning learns faster",
        conditions={
            "no planning": [NO_DREAM, "phases.n_fut=0"],
            "planning n_fut=1": [NO_DREAM, "phases.n_fut=1"],
        },
        plot="curves",
    ),
    curves_panel(
        "fig3d",
        "Fig 3D: final reward vs planning horizon n_fut, dreaming as reference",
        "pong-ram",
        "planning and dreaming comparable",
        conditions={
            **{f"planning n_fut={n}": [NO_DREAM, f"phases.n_fut={n}"] for n in (1, 2, 4, 8)},
            "dreaming": [DREAM, "phases.n_fut=0"],
        },
        plot="final_vs_nfut",
    ),
    curves_panel(
        "pong-pixels",
        "Pong from pixels (random projection, D = 4), with vs without dreaming",
        "pong-pixels",
        "results comparable to Fig 2C",
        conditions=DREAMING_VS_NOT,
        plot="curves",
    ),
    curves_panel(
        "fig4a",
        "Fig 4A: Boxing from pixels (autoencoder, D = 36): none vs dreaming vs planning",
        "boxing-pixels",
        "dreaming improves reward and sample efficiency",
        conditions={
            "no dreaming": [NO_DREAM, "phases.n_fut=0"],
            "dreaming": [DREAM, "phases.n_fut=0"],
            "planning n_fut=1": [NO_DREAM, "phases.n_fut=1"],
            "planning n_fut=8": [NO_DREAM, "phases.n_fut=8"],
            _FIG4A_EQUAL: [NO_DREAM, "phases.n_fut=0", "phases.replay_updates=1"],
        },
        plot="curves",
        # the caption: "as a function of number of planning steps": the two ends of Fig
        # 3D's n_fut = 1, 2, 4, 8. Contrasts against no dreaming, pre-registered in
        # docs/results/fig4a/PROTOCOL.md (Holm over its three); the equal-updates
        # control (one extra update per game from the real game's evidence, as many as
        # one dream's) in a secondary, descriptive table
        extra={
            "control": [(c, "no dreaming") for c in _FIG4A_REGISTERED],
            "secondary": [("dreaming", _FIG4A_EQUAL), (_FIG4A_EQUAL, "no dreaming")],
            "first_game": 50,
        },
    ),
    inspection_panel(
        "fig4b",
        "Fig 4B: three real Boxing frames (top), three decoded from a dream (bottom)",
        "boxing-pixels",
        "dream_frames",
        "dreams resemble Boxing",
        n_frames=3,
        from_run=("fig4a", "dreaming"),  # drawn from its trained run where there is one
    ),
)
"""The paper's panels, in its order (``reproduce all`` runs these)."""
