"""The reference study's numbers, and facts measured about its code."""

from __future__ import annotations

__all__ = ["STUDY_CODE_FACTS", "STUDY_CODE_PROVENANCE", "STUDY_RESULTS"]


STUDY_RESULTS: dict[str, dict[str, tuple[float, float]]] = {
    "single-7": {"integrator": (6.45, 0.9), "pfc": (3.31, 0.2), "eof": (1.75, 0.2)},
    "single-14": {"integrator": (12.84, 1.1), "pfc": (6.48, 0.46), "eof": (0.67, 0.11)},
    "maunakea": {"integrator": (36.84, 1.54), "pfc": (19.39, 2.37), "eof": (7.19, 0.30)},
}


"""The study's table "Estimation of Strehl improvements": WFE mean and std in nm over the
inner 7 m at lag 2 (see the conventions page, docs/conventions.rst). Its EOF is the global
EOF."""


STUDY_CODE_PROVENANCE = (
    "measured in an earlier session of this project (issue 12) by running the study's "
    "own code, julesfowler/powerseal branch messy_mess at commit 4055281, on our "
    "single-14 screens with our metric (mean per-frame residual RMS over the inner 7 m, "
    "piston removed, over the quasi-integrator's at lag 2); not re-measured by this run"
)


"""Where :data:`STUDY_CODE_FACTS` come from."""


STUDY_CODE_FACTS: tuple[str, ...] = (
    "The study's EOF takes phase in radians at 500 nm, so its `alpha = 1` is "
    "(500 / 2 pi)^2 = 6333 nm^2 in our units, not 1 nm^2. With that alpha, on its "
    "1788-pixel aperture and 60 000 training frames, `lf.EOF` agrees with its EOF per "
    "frame to 0.07 %: both give 0.0477x; `alpha = 1` nm^2 on our 1804 pixels gives 0.061x.",
    "The study's PFC ratio (about 0.50x) is a scoring offset, not a lag-2 result: the "
    "value it stores for frame j is computed after frame j+1 is measured and is scored "
    "against frame j, one frame from the future. Scored at a true lag of 2 its PFC is "
    "1.005x the quasi-integrator (no gain): its filter degenerates to copying the newest "
    "frame, because `P_v = 0` and the DC term's noise is set to the PSD maximum. Ours "
    "gives 0.041x on the same frames.",
    "Speed on the same sizes: the study's PFC takes 338 s to fit and 1375 s to predict "
    "10 000 frames (a per-mode Python Kalman loop), ours 17 s and 2.7 s; its EOF fit on "
    "60 000 frames takes 123 s, ours 64 s.",
)


"""Facts about the study's code, :data:`STUDY_CODE_PROVENANCE`; the battle report, the
README and the theory page quote them beside the study's column."""
